"""The `key=value` arguments of the small CLIs (evaluate, plotting, policy, export); training takes
OmegaConf overrides instead (`jaxpursuit.config`)."""

from __future__ import annotations

import sys
from collections.abc import Iterable, Sequence

HELP = ("--help", "-h")


def parse(argv: Sequence[str] | None, allowed: Iterable[str], usage: str, required: Sequence[str] = (),
          ints: Iterable[str] = (), doc: str | None = None) -> dict[str, str]:
    """`argv` (default: sys.argv[1:]) as {key: value}; an unknown key, a missing required one or a
    non-integer value of an `ints` key exits with the usage and the key. `--help` or `-h` prints the usage
    and `doc` (the CLI's module docstring) and exits 0."""
    allowed = set(allowed)
    args = list(sys.argv[1:] if argv is None else argv)
    if any(a in HELP for a in args):
        print(usage if doc is None else f"{usage}\n\n{doc.strip()}")
        raise SystemExit(0)
    out: dict[str, str] = {}
    for arg in args:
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
