"""`PursuitGymnax`: car A's side of `PursuitEnv` as a gymnax `Environment` (the optional ``gymnax`` extra).

    import gymnax, jaxpursuit.wrappers.gymnax
    env, params = gymnax.make("Pursuit-v0")                 # gymnax >= 1.0, which has a registry
    env, params = jaxpursuit.wrappers.gymnax.make("Pursuit-v0", stage="I")   # any gymnax version

B plays as the params' opponent mix says, as in `PursuitEnv`. The API follows the installed gymnax:
before 1.0 `step` returns ``(obs, state, reward, done, info)`` with done = terminated or truncated (the
convention of PureJaxRL, rejax and JaxMARL's baselines); from 1.0 on it returns ``(obs, state, reward,
terminated, truncated, info)`` with ``info["final_observation"]``, and `step_env` keeps the time limit
out of `terminated`, as gymnax 1.0 asks.
"""

from __future__ import annotations

import dataclasses
from functools import partial
from importlib import metadata
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

try:
    import gymnax
    from gymnax.environments import environment, spaces
except ImportError as e:
    raise ModuleNotFoundError(f'jaxpursuit.wrappers.gymnax needs gymnax: pip install -e ".[gymnax]" ({e})',
                              name="gymnax") from e

from jaxpursuit.env import EnvParams, PursuitEnv
from jaxpursuit.env.pursuit import EnvState
from jaxpursuit.wrappers import common

ENV_ID = "Pursuit-v0"
GYMNAX_VERSION = metadata.version("gymnax")
# gymnax 1.0 split `done` into terminated and truncated; earlier versions return one `done`.
SPLIT_DONE = int(GYMNAX_VERSION.split(".")[0]) >= 1


@struct.dataclass
class PursuitGymnaxParams(EnvParams):
    """`EnvParams` with gymnax's `max_steps_in_episode`: the episode length M of the env, which is a
    static option of `PursuitEnv` (its `max_steps`); rejax's evaluation reads it."""

    max_steps_in_episode: int = struct.field(pytree_node=False, default=500)


class PursuitGymnax(environment.Environment):
    """Car A pursues car B among obstacles; B is driven by `params.b_mix` (straight, circle, random
    maneuvers, or the env's opponent actor).

    Observations are `PursuitEnv`'s (egocentric by default), a `spaces.Box` from the observation
    bounds; actions are (acceleration, steering) in [-1, 1]^2. `step` auto-resets as `PursuitEnv.step`
    does, drawing new episodes only for the envs that ended (under vmap), instead of gymnax's reset at
    every step. `info` holds `PursuitEnv.step_env`'s entries (I1, I2, distance, collisions, captures,
    terminated, truncated).

    Args:
        env: the simulator (static shapes and modes); default `PursuitEnv()`.
        params: the default params; default the env's, or those of `stage`.
        stage: a curriculum stage (configs/curriculum.yaml) whose env and training params to use, e.g.
            "I"; its B must be scripted (for a trained B see `PursuitGymnax.self_play`).
    """

    def __init__(self, env: PursuitEnv | None = None, params: EnvParams | None = None,
                 stage: str | None = None) -> None:
        super().__init__()
        self.env, params = common.env_and_params(env, params, stage)
        self._params = with_max_steps(params, self.env.max_steps)
        low, high = common.box_bounds(self.env, params)
        self._obs_space = spaces.Box(jnp.asarray(low), jnp.asarray(high), low.shape, jnp.float32)
        self._action_space = spaces.Box(-1.0, 1.0, (self.env.action_size,), jnp.float32)

    @classmethod
    def self_play(cls, run: str | Path = "shipped", seed_index: int = 0) -> PursuitGymnax:
        """A against B driven by `run`'s final actor (a run or policy directory), in that run's last scene."""
        env, params, _ = common.policy_env(run, seed_index)
        return cls(env, params)

    @property
    def default_params(self) -> PursuitGymnaxParams:
        return self._params

    @property
    def name(self) -> str:
        return ENV_ID

    @property
    def num_actions(self) -> int:
        return self.env.action_size

    def observation_space(self, params: EnvParams) -> spaces.Box:
        return self._obs_space

    def action_space(self, params: EnvParams | None = None) -> spaces.Box:
        return self._action_space

    def reset_env(self, key: jax.Array, params: EnvParams) -> tuple[jax.Array, EnvState]:
        return self.env.reset(key, params)

    def step_env(self, key: jax.Array, state: EnvState, action: jax.Array,
                 params: EnvParams) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, dict]:
        obs, state, reward, done, info = self.env.step_env(key, state, action, params)
        return obs, state, reward, info["terminated"] if SPLIT_DONE else done, info

    def get_obs(self, state: EnvState, params: EnvParams | None = None, key: jax.Array | None = None) -> jax.Array:
        return self.env.observe(state, self.default_params if params is None else params)

    @partial(jax.jit, static_argnames=("self",))
    def step(self, key: jax.Array, state: EnvState, action: jax.Array, params: EnvParams | None = None) -> tuple:
        params = self.default_params if params is None else params
        obs, state, reward, done, info, final_obs = self.env.step_transition(key, state, action, params)
        if not SPLIT_DONE:
            return obs, state, reward, done, info
        info = {**info, "final_observation": final_obs}
        return obs, state, reward, info["terminated"], info["truncated"], info


def with_max_steps(params: EnvParams, max_steps: int) -> PursuitGymnaxParams:
    """`params` as `PursuitGymnaxParams` for an env of episode length `max_steps`; ValueError where
    `params` already says another length."""
    if isinstance(params, PursuitGymnaxParams):
        if params.max_steps_in_episode != max_steps:
            raise ValueError(f"PursuitGymnaxParams.max_steps_in_episode is the env's max_steps={max_steps}, "
                             f"got {params.max_steps_in_episode} (set PursuitEnv(max_steps=...) instead)")
        return params
    values = {f.name: getattr(params, f.name) for f in dataclasses.fields(params)}
    return PursuitGymnaxParams(**values, max_steps_in_episode=max_steps)


def make(env_id: str = ENV_ID, **kwargs: Any) -> tuple[PursuitGymnax, PursuitGymnaxParams]:
    """(env, default params), as `gymnax.make` returns them, with any gymnax version."""
    if env_id != ENV_ID:
        raise ValueError(f"env_id: jaxpursuit's gymnax env is {ENV_ID!r}, got {env_id!r}")
    env = PursuitGymnax(**kwargs)
    return env, env.default_params


# gymnax 1.0 added a registry; earlier versions know only their own envs (use `make` above).
if hasattr(gymnax, "register") and ENV_ID not in gymnax.registered_envs:
    gymnax.register(ENV_ID, PursuitGymnax)
