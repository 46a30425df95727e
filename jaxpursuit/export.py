"""Export a run's actor (or a policy directory's) to an .npz that `jaxpursuit.agents.numpy_actor` runs without JAX.

    python -m jaxpursuit.export run=runs/stageall-seed0 out=policy.npz [checkpoint=<step>] [seed=<i>]
    python -m jaxpursuit.export run=shipped out=policy.npz

The file holds the actor's hidden layers and mean head (float32), the physical action bounds, and
how to build its observation (obs_mode, n_rays); `seed` picks one of a `seeds=K` run's actors.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from jaxpursuit import config
from jaxpursuit.config import arguments
from jaxpursuit.jobs.export_actor import export

USAGE = "usage: python -m jaxpursuit.export run=runs/<name>|shipped out=policy.npz [checkpoint=<step>] [seed=<i>]"


def main(argv: Sequence[str] | None = None) -> Path:
    args = arguments.parse(argv, ("run", "out", "checkpoint", "seed"), USAGE, required=("run", "out"),
                           ints=("checkpoint", "seed"), doc=__doc__)
    try:
        path = export(Path(args["run"]), Path(args["out"]), int(args["checkpoint"]) if "checkpoint" in args else None,
                      int(args.get("seed", 0)))
    except (ValueError, config.ConfigError) as e:
        raise SystemExit(str(e)) from None
    print(f"{path}: {path.stat().st_size / 1e6:.2f} MB")
    return path


if __name__ == "__main__":
    main()
