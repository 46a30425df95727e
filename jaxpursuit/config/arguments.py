"""The `key=value` arguments of the small CLIs (evaluate, plotting, policy, export); training takes
OmegaConf overrides instead (`jaxpursuit.config`)."""

from __future__ import annotations

import sys
from collections.abc import Iterable, Sequence


def parse(argv: Sequence[str] | None, allowed: Iterable[str], usage: str, required: Sequence[str] = (),
          ints: Iterable[str] = ()) -> dict[str, str]:
    """`argv` (default: sys.argv[1:]) as {key: value}; an unknown key, a missing required one or a
    non-integer value of an `ints` key exits with the usage and the key."""
    allowed = set(allowed)
    out: dict[str, str] = {}
    for arg in sys.argv[1:] if argv is None else argv:
        key, sep, value = arg.partition("=")
        if not sep or key not in allowed:
            raise SystemExit(f"{usage}; bad argument {arg!r}")
        out[key] = value
    missing = [k for k in required if k not in out]
    if missing:
        raise SystemExit(f"{usage}; {' and '.join(missing)} {'is' if len(missing) == 1 else 'are'} required")
    for key in ints:
        if key in out and not out[key].lstrip("-").isdigit():
            raise SystemExit(f"{key}: a whole number, got {out[key]!r}")
    return out
