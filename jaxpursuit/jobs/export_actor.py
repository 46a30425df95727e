"""The export job: a run's actor (or a policy directory's) as an .npz that `jaxpursuit.agents.numpy_actor`
runs without JAX: the hidden layers and mean head (float32), the physical action bounds, and how to build
its observation (obs_mode, n_rays, the spec and constants of `agents.numpy_observation`), the safety
filter's constants, horizon and mode (`agents.numpy_shield`, shield/*); `seed` picks one
of a `seeds=K` run's actors."""

from __future__ import annotations

import io
from pathlib import Path

import jax
import numpy as np

from jaxpursuit.agents import networks, numpy_observation, numpy_shield
from jaxpursuit.agents.numpy_actor import FORMAT, NumpyPolicy
from jaxpursuit.env import PursuitEnv
from jaxpursuit.env.params import EnvParams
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
        **{"obs/spec": np.array(numpy_observation.SPEC)},
        **{f"obs/{k}": np.array(float(getattr(env_params, k)), np.float32) for k in numpy_observation.CONSTANTS},
        **{f"shield/{k}": np.array(float(getattr(env_params, k)), np.float32) for k in numpy_shield.CONSTANTS},
        **{"shield/horizon": np.array(loaded.setup.env.shield_horizon), "shield/mode": np.array(cfg.env.shield_mode)},
    )
    buf = io.BytesIO()
    np.savez(buf, **entries)
    return write_bytes_atomic(out, buf.getvalue())  # never a half-written file under the final name


def check_matches(policy: NumpyPolicy, env: PursuitEnv, params: EnvParams) -> None:
    """Refuse, in one line naming the first difference, an exported policy whose observation is not the one
    `env` with `params` builds (its mode, rays or one of the constants)."""
    want = {"obs_mode": env.obs_mode, "n_rays": str(env.n_rays)}
    for key, value in want.items():
        if policy.meta.get(key) != value:
            raise ValueError(f"{key}: the policy file was exported for {policy.meta.get(key)}, the env has {value}")
    if policy.obs_spec != numpy_observation.SPEC:
        raise ValueError(f"obs/spec: the policy file has {policy.obs_spec}, this version builds "
                         f"{numpy_observation.SPEC}")
    for k in numpy_observation.CONSTANTS:
        have = float(np.asarray(getattr(params, k)))
        if not np.isclose(policy.constants[k], have, rtol=1e-6, atol=0.0):
            raise ValueError(f"obs/{k}: the policy file was exported with {policy.constants[k]:g}, the env has "
                             f"{have:g}")
