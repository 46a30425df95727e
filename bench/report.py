"""Shared by the benchmarks: the machine's description, where a benchmark writes, and an atomic rewrite of
one bench/README.md section.

A benchmark prints its figures and writes its files under runs/bench/ (of the working directory); only
`--update-readme` writes what the repository holds: bench/results/, bench/plots/ and its section of
bench/README.md. (`--no-readme`, the old way to keep them, is the default now and still accepted.)"""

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
COMMITTED = Path(__file__).parent  # bench/: README.md, results/, plots/
UPDATE = "--update-readme"


def add_update_flag(ap) -> None:
    """The flag that writes the committed results, and the old `--no-readme` (the default now)."""
    ap.add_argument(UPDATE, action="store_true", help="write bench/results/, bench/plots/ and this benchmark's "
                    "section of bench/README.md (the committed results); without it, files go under runs/bench/")
    ap.add_argument("--no-readme", action="store_true", help="the default now; kept for older commands")


def home(update: bool, folder: str) -> Path:
    """Where a benchmark's `folder` ("results" or "plots") goes: bench/<folder>/ with --update-readme, else
    runs/bench/<folder>/ (created)."""
    path = (COMMITTED if update else Path("runs") / "bench") / folder
    path.mkdir(parents=True, exist_ok=True)
    return path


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
