"""The learning-curve CLI: runs' return per episode on one axis, like the paper's Figure 6
(`jaxpursuit.report.curves`).

    python -m jaxpursuit.plotting runs=runs/stageall-seed0,runs/stageall-baseline-seed0 out=figure6.png
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from jaxpursuit.config import arguments
from jaxpursuit.report.curves import learning_curves

USAGE = "usage: python -m jaxpursuit.plotting runs=RUN[,RUN...] out=FILE.png [labels=A,B] [x=episodes|env_steps]"


def main(argv: Sequence[str] | None = None) -> Path:
    args = arguments.parse(argv, ("runs", "out", "labels", "x"), USAGE, required=("runs", "out"), doc=__doc__)
    runs = [Path(r) for r in args["runs"].split(",")]
    for r in runs:
        if not (r / "metrics.jsonl").exists():
            raise SystemExit(f"runs: {r} has no metrics.jsonl (not a run directory)")
    labels = args["labels"].split(",") if "labels" in args else None
    if labels is not None and len(labels) != len(runs):
        raise SystemExit(f"labels: {len(labels)} labels for {len(runs)} runs")
    try:
        path = learning_curves(runs, Path(args["out"]), labels=labels, x=args.get("x", "episodes"))
    except ValueError as e:
        raise SystemExit(str(e)) from None
    print(path)
    return path


if __name__ == "__main__":
    main()
