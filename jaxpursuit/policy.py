"""The policy CLI: a run's trained actors as a small policy directory (`jaxpursuit.runs.policy_dir`) that
loads without the run's checkpoints or training.

    python -m jaxpursuit.policy run=runs/stageall-seed0 out=policies/stageall-seed0 [checkpoint=<step>] [command="..."]

`python -m jaxpursuit.evaluate run=policies/<name>` and `jaxpursuit.runs.loading.load_actor` take such a
directory wherever they take a run directory (without `checkpoint=`); `run=shipped` is the one shipped in
the package.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from jaxpursuit import config
from jaxpursuit.config import arguments
from jaxpursuit.runs import loading, policy_dir

USAGE = 'usage: python -m jaxpursuit.policy run=runs/<name> out=policies/<name> [checkpoint=<step>] [command="..."]'


def save(run_dir: Path, out: Path, step: int | None = None, command: str | None = None) -> Path:
    """Write the actors of `run_dir`'s checkpoint `step` (default: the latest) to the directory `out`,
    with the run's config and where they came from (run, checkpoint, command, the stage records)."""
    run_dir = Path(run_dir)
    loaded = loading.load_actor(run_dir, step)
    cfg = loaded.config
    summary = run_dir / "summary.json"
    stages = json.loads(summary.read_text())["stages"] if summary.exists() else None
    info = {"run": str(run_dir), "checkpoint": loaded.step, "command": command,
            "stages": None if stages is None else [{k: s[k] for k in ("name", "env_steps", "eval")} for s in stages]}
    return policy_dir.write(out, loaded.actor, loaded.opponent, config.to_yaml(cfg), info)


def main(argv: Sequence[str] | None = None) -> Path:
    args = arguments.parse(argv, ("run", "out", "checkpoint", "command"), USAGE, required=("run", "out"),
                     ints=("checkpoint",), doc=__doc__)
    try:
        out = save(Path(args["run"]), Path(args["out"]), int(args["checkpoint"]) if "checkpoint" in args else None,
                   args.get("command"))
    except (ValueError, config.ConfigError) as e:
        raise SystemExit(str(e)) from None
    size = sum(f.stat().st_size for f in out.iterdir())
    print(f"{out}: {size / 1e6:.2f} MB")
    return out


if __name__ == "__main__":
    main()
