"""What the wrappers share: spaces from the env's limits, B's reward from its own side, and an env whose
B is a trained actor (self-play against a given policy)."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxpursuit.env import EnvParams, PursuitEnv, dynamics, observation, rewards, scene
from jaxpursuit.env import params as params_lib
from jaxpursuit.env.pursuit import EnvState

RENDER_FPS = 10  # 1 / dt of the default params


def env_and_params(env: PursuitEnv | None, params: EnvParams | None, stage: str | None = None,
                   b_given: bool = False) -> tuple[PursuitEnv, EnvParams]:
    """`env` (default: `PursuitEnv()`) and its validated `params` (default: the env's defaults), or
    curriculum stage `stage`'s (`stage_env`, which `b_given` is passed to) where one is named."""
    if stage is not None:
        if env is not None or params is not None:
            raise ValueError("give stage or env/params, not both")
        env, params = stage_env(stage, b_given)
    env = PursuitEnv() if env is None else env
    return env, env.validate(env.default_params if params is None else params)


@functools.cache
def jitted_reset_and_step(env: PursuitEnv) -> tuple[Any, Any]:
    """`env.reset` and `env.step_env` jitted once per env, shared by every wrapper of it (a
    SyncVectorEnv of N PursuitGymEnvs compiles once, not N times)."""
    return jax.jit(env.reset), jax.jit(env.step_env)


def box_bounds(env: PursuitEnv, params: EnvParams) -> tuple[np.ndarray, np.ndarray]:
    """One car's observation bounds (A's and B's are the same function of the state)."""
    return observation.bounds(env.obs_mode, env.n_rays, params)


def reward_b(env: PursuitEnv, state: EnvState, info: dict, params: EnvParams) -> jax.Array:
    """B's reward (25) from its own side: its attack index on A (I1_B), its obstacle index from its own
    front ray and speed, the same distance penalty, the collision penalty where B hit something and the
    capture reward from B's side."""
    car = state.car_b
    c, s = dynamics.heading_vector(car, params.l_r, params.l_f)
    front = scene.cast_lidar(car.x, car.y, c, s, 1, state.obstacles, params)[0]
    i2_b = rewards.obstacle_index(car.v, front, params.d0)
    capture_a, capture_b = (info[k].astype(jnp.float32) for k in ("capture_A", "capture_B"))
    return rewards.reward(info["I1_B"], i2_b, info["penalty"], info["collision_B"], params, info["I1_A"],
                          info["speed_B"], capture_b - capture_a).astype(jnp.float32)


def step_both(env: PursuitEnv, state: EnvState, action_a: jax.Array, action_b: jax.Array,
              params: EnvParams) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, jax.Array, dict]:
    """One step of both cars (B's action given, no reset): (A's obs, state, A's reward, B's reward (25)
    from its own side, done, info)."""
    obs_a, state, reward_a, done, info = env.step_env(None, state, action_a, params, action_b)
    return obs_a, state, reward_a, reward_b(env, state, info, params), done, info


def stage_env(stage: str, b_given: bool = False) -> tuple[PursuitEnv, EnvParams]:
    """The env and training params of curriculum stage `stage` with the default config. `b_given`: B's
    actions come from outside (two players), so a stage whose B is a trained policy is fine too."""
    from jaxpursuit import config  # the config layer only where a stage is asked for
    from jaxpursuit.experiment import factories
    from jaxpursuit.experiment.setup import Setup

    cfg = config.load(["stage=all"])  # a later stage alone would need the run it continues from
    stages = {s.name: s for s in Setup.create(cfg).stages}
    if stage not in stages:
        raise ValueError(f"stage must be one of {list(stages)}, got {stage!r}")
    params = stages[stage].env_params
    if b_given:  # B's own kind never acts; a scripted one keeps the params valid on the plain env
        params = params.replace(b_mix=jnp.asarray([1.0, 0.0, 0.0, 0.0], jnp.float32))
    if float(params.b_mix[params_lib.B_POLICY]) > 0:
        raise ValueError(f"stage: stage {stage}'s B is a trained policy; use PursuitGymnax.self_play(run) for it")
    # the stage's values on the plain env: the training env's league pool plays no part with a scripted B
    return factories.make_env(cfg.env), params.replace(b_pool=jnp.ones((1,), jnp.float32), opponent_params=None)


def policy_env(run: str | Path = "shipped", seed_index: int = 0) -> tuple[PursuitEnv, EnvParams, Any]:
    """The env and evaluation params of `run`'s last stage (a run or policy directory; "shipped" is the
    package's policy) with B driven by that run's final actor A, and the actor's parameters."""
    from jaxpursuit.runs import loading  # the run-directory layer only where a trained B is asked for

    loaded = loading.load_actor(loading.resolve(run))
    actor = jax.tree.map(lambda x: x[seed_index], loaded.actor)
    params = loaded.env_params.replace(opponent_params=actor, b_mix=jnp.array([0.0, 0.0, 0.0, 1.0], jnp.float32))
    return loaded.setup.env, loaded.setup.env.validate(params), actor


def host_info(info: dict) -> dict[str, Any]:
    """An info dict of scalars as Python numbers and bools."""
    return {k: np.asarray(v).item() for k, v in jax.device_get(info).items()}
