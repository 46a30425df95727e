"""Shared by the benchmarks: the machine's description and an atomic rewrite of one bench/README.md section."""

from __future__ import annotations

import os
import platform
import re
import statistics
from pathlib import Path

import jax
import numpy as np

from jaxpursuit.runs.atomic import write_text_atomic

README = Path(__file__).with_name("README.md")


def machine() -> dict:
    return {"jax": jax.__version__, "backend": jax.default_backend(), "devices": len(jax.devices()),
            "cpu_count": os.cpu_count(), "platform": platform.platform(), "numpy": np.__version__}


def spread(samples: list[float]) -> dict:
    """The median of repeated measurements with their min and max."""
    return {"median": statistics.median(samples), "min": min(samples), "max": max(samples)}


def write_section(name: str, markdown: str) -> None:
    """Replace the text between `<!-- name:begin -->` and `<!-- name:end -->` (appended if absent)."""
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    text = README.read_text() if README.exists() else "# Benchmarks\n"
    block = f"{begin}\n{markdown}\n{end}"
    if begin in text:
        text = re.sub(re.escape(begin) + ".*?" + re.escape(end), lambda _: block, text, flags=re.S)
    else:
        text = text.rstrip("\n") + f"\n\n## {name}\n\n{block}\n"
    write_text_atomic(README, text)  # a killed run leaves the old table, never half of one
