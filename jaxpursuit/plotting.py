"""The learning-curve CLI: runs' return per episode on one axis, like the paper's Figure 6
(`jaxpursuit.report.curves`).

    python -m jaxpursuit.plotting runs=runs/stageall-seed0,runs/stageall-baseline-seed0 out=figure6.png
    python -m jaxpursuit.plotting runs=P0,P1,P2,B0,B1,B2 seeds=3 labels=progressive,non-progressive out=fig.png

With `seeds=K`, each K runs in a row are the seeds of one curve: their mean against env steps, with a
band from the lowest seed to the highest (`jaxpursuit.report.curves.seed_curves`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from jaxpursuit.config import arguments
from jaxpursuit.report.curves import learning_curves, seed_curves

USAGE = ("usage: python -m jaxpursuit.plotting runs=RUN[,RUN...] out=FILE.png [labels=A,B] [x=episodes|env_steps] "
         "[seeds=K]")


def main(argv: Sequence[str] | None = None) -> Path:
    args = arguments.parse(argv, ("runs", "out", "labels", "x", "seeds"), USAGE, required=("runs", "out"),
                           ints=("seeds",), doc=__doc__)
    runs = [Path(r) for r in args["runs"].split(",")]
    for r in runs:
        if not (r / "metrics.jsonl").exists():
            raise SystemExit(f"runs: {r} has no metrics.jsonl (not a run directory)")
    labels = args["labels"].split(",") if "labels" in args else None
    k = int(args.get("seeds", 1))
    if k < 1 or len(runs) % k:
        raise SystemExit(f"seeds: {len(runs)} runs do not split into curves of {k} seeds each")
    curves = len(runs) // k
    if k > 1 and args.get("x", "env_steps") != "env_steps":
        raise SystemExit("x: curves over seeds are drawn against env steps (x=env_steps)")
    if labels is not None and len(labels) != curves:
        raise SystemExit(f"labels: {len(labels)} labels for {curves} curves")
    try:
        if k > 1:
            groups = [runs[i * k:(i + 1) * k] for i in range(curves)]
            path = seed_curves(groups, Path(args["out"]), labels or [g[0].name for g in groups])
        else:
            path = learning_curves(runs, Path(args["out"]), labels=labels, x=args.get("x", "episodes"))
    except ValueError as e:
        raise SystemExit(str(e)) from None
    print(path)
    return path


if __name__ == "__main__":
    main()
