"""A trained policy as a small directory that loads without the run's checkpoints or training:

    policies/<name>/config.yaml     the run's config (networks, env, curriculum: everything to rebuild it)
    policies/<name>/policy.msgpack  A's actor and the opponent actor B faced last (flax serialization),
                                    one entry per seed of the run
    policies/<name>/policy.json     where it came from: run, checkpoint, the command, the last eval record

    python -m jaxpursuit.policy run=runs/stageall-seed0 out=policies/stageall-seed0 [command="..."]

`jaxpursuit.evaluate run=policies/<name>` and `train.load_actor` accept such a directory wherever they
take a run directory (without `checkpoint=`); `run=shipped` is the one shipped in the package (`SHIPPED`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
from flax import serialization

from jaxpursuit import cli

POLICY_FILE, INFO_FILE = "policy.msgpack", "policy.json"
# The policy shipped with the package (`run=shipped` in jaxpursuit.evaluate); policy.json says how it was made.
SHIPPED = Path(__file__).parent / "policies" / "stageall-seed0"


def is_policy_dir(path: Path) -> bool:
    return (Path(path) / POLICY_FILE).exists()


def save(run_dir: Path, out: Path, step: int | None = None, command: str | None = None) -> Path:
    """Write the actors of `run_dir`'s checkpoint `step` (default: the latest) to the directory `out`."""
    from jaxpursuit import config, train

    run_dir, out = Path(run_dir), Path(out)
    if not (run_dir / "config.yaml").exists():
        raise ValueError(f"run: {run_dir} has no config.yaml (not a run directory)")
    cfg = config.load([], base=config.OmegaConf.load(run_dir / "config.yaml"))
    _, _, actor, opponent, step = train.load_actor(cfg, run_dir, step)
    out.mkdir(parents=True, exist_ok=True)
    data = serialization.to_bytes({"actor": jax.device_get(actor), "opponent": jax.device_get(opponent)})
    train.write_bytes_atomic(out / POLICY_FILE, data)
    train.write_text_atomic(out / "config.yaml", config.to_yaml(cfg))
    summary = run_dir / "summary.json"
    info = {"run": str(run_dir), "checkpoint": step, "command": command,
            "stages": [{"name": s["name"], "env_steps": s["env_steps"], "eval": s["eval"]}
                       for s in json.loads(summary.read_text())["stages"]] if summary.exists() else None}
    train.write_json_atomic(out / INFO_FILE, info)
    return out


def load(policy_dir: Path, template: dict[str, Any]) -> tuple[Any, Any, int]:
    """(actor, opponent, checkpoint) from `policy_dir`, restored into the shapes of `template`
    ({"actor": ..., "opponent": ...}); a mismatch names what differs."""
    policy_dir = Path(policy_dir)
    raw = serialization.msgpack_restore((policy_dir / POLICY_FILE).read_bytes())
    want, got = (jax.tree.map(lambda x: tuple(x.shape), t) for t in (template, raw))
    if jax.tree.structure(want) != jax.tree.structure(got) or want != got:
        raise ValueError(f"run: {policy_dir / POLICY_FILE} does not fit its config.yaml (networks, obs, seeds)")
    tree = serialization.from_state_dict(template, raw)
    info = json.loads((policy_dir / INFO_FILE).read_text()) if (policy_dir / INFO_FILE).exists() else {}
    return tree["actor"], tree["opponent"], int(info.get("checkpoint") or 0)


USAGE = 'usage: python -m jaxpursuit.policy run=runs/<name> out=policies/<name> [checkpoint=<step>] [command="..."]'


def main(argv: Sequence[str] | None = None) -> Path:
    args = cli.parse(argv, ("run", "out", "checkpoint", "command"), USAGE, required=("run", "out"),
                     ints=("checkpoint",))
    try:
        out = save(Path(args["run"]), Path(args["out"]), int(args["checkpoint"]) if "checkpoint" in args else None,
                   args.get("command"))
    except ValueError as e:
        raise SystemExit(str(e)) from None
    size = sum(f.stat().st_size for f in out.iterdir())
    print(f"{out}: {size / 1e6:.2f} MB")
    return out


if __name__ == "__main__":
    main()
