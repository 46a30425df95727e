"""Export a run's actor (or a policy directory's) to an .npz that `jaxpursuit.numpy_policy` runs without JAX.

    python -m jaxpursuit.export run=runs/stageall-seed0 out=policy.npz [checkpoint=<step>] [seed=<i>]
    python -m jaxpursuit.export run=shipped out=policy.npz

The file holds the actor's hidden layers and mean head (float32), the physical action bounds, and
how to build its observation (obs_mode, n_rays); `seed` picks one of a `seeds=K` run's actors.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import jax
import numpy as np

from jaxpursuit import cli, config
from jaxpursuit.agents import networks
from jaxpursuit.numpy_policy import FORMAT
from jaxpursuit.runs import loading
from jaxpursuit.runs.atomic import write_bytes_atomic


def arrays(actor_params: dict) -> dict[str, np.ndarray]:
    """The npz entries of one actor's flax parameters, by the layers' names in `agents.networks.Actor`."""
    p = jax.device_get(actor_params)["params"]
    trunk = p[networks.ACTOR_TRUNK]
    out = {"n_hidden": np.array(len(trunk))}
    for i, name in enumerate(networks.hidden_names(len(trunk))):
        out[f"hidden_{i}/kernel"] = np.asarray(trunk[name]["kernel"], np.float32)
        out[f"hidden_{i}/bias"] = np.asarray(trunk[name]["bias"], np.float32)
    out["mean/kernel"] = np.asarray(p[networks.ACTOR_MEAN]["kernel"], np.float32)
    out["mean/bias"] = np.asarray(p[networks.ACTOR_MEAN]["bias"], np.float32)
    return out


def export(run: Path | str, out: Path, step: int | None = None, seed: int = 0) -> Path:
    run = loading.resolve(run)
    loaded = loading.load_actor(run, step)
    cfg = loaded.setup.cfg
    env_params, actor, step = loaded.env_params, loaded.actor, loaded.step
    seeds = jax.tree.leaves(actor)[0].shape[0]
    if not 0 <= seed < seeds:
        raise ValueError(f"seed: {run} has {seeds} seed(s) (0..{seeds - 1}), got {seed}")
    entries = arrays(jax.tree.map(lambda x: x[seed], actor))
    entries.update(
        format=np.array(FORMAT),
        action_low=np.array([float(env_params.a_min), float(env_params.delta_min)], np.float32),
        action_high=np.array([float(env_params.a_max), float(env_params.delta_max)], np.float32),
        **{f"meta/{k}": np.array(str(v)) for k, v in {"obs_mode": cfg.env.obs_mode, "n_rays": cfg.env.n_rays,
                                                      "run": run, "checkpoint": step, "seed": cfg.seed + seed}.items()},
    )
    buf = io.BytesIO()
    np.savez(buf, **entries)
    return write_bytes_atomic(out, buf.getvalue())  # never a half-written file under the final name


USAGE = "usage: python -m jaxpursuit.export run=runs/<name>|shipped out=policy.npz [checkpoint=<step>] [seed=<i>]"


def main(argv: Sequence[str] | None = None) -> Path:
    args = cli.parse(argv, ("run", "out", "checkpoint", "seed"), USAGE, required=("run", "out"),
                     ints=("checkpoint", "seed"))
    try:
        path = export(Path(args["run"]), Path(args["out"]), int(args["checkpoint"]) if "checkpoint" in args else None,
                      int(args.get("seed", 0)))
    except (ValueError, config.ConfigError) as e:
        raise SystemExit(str(e)) from None
    print(f"{path}: {path.stat().st_size / 1e6:.2f} MB")
    return path


if __name__ == "__main__":
    main()
