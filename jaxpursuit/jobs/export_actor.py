"""The export job: a run's actor (or a policy directory's) as an .npz that `jaxpursuit.agents.numpy_actor`
runs without JAX: the hidden layers and mean head (float32), the physical action bounds, and how to build
its observation (obs_mode, n_rays); `seed` picks one of a `seeds=K` run's actors."""

from __future__ import annotations

import io
from pathlib import Path

import jax
import numpy as np

from jaxpursuit.agents import networks
from jaxpursuit.agents.numpy_actor import FORMAT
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
    cfg = loaded.config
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
