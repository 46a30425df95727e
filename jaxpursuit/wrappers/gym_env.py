"""`PursuitGymEnv`: one `PursuitEnv` as a `gymnasium.Env` for car A."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import jax
import numpy as np
from gymnasium import spaces

from jaxpursuit.env import EnvParams, PursuitEnv
from jaxpursuit.wrappers import common


class PursuitGymEnv(gym.Env):
    """Car A's side of the confrontation. B plays as `params.b_mix` says (scripted kinds, or the
    env's opponent actor); `PursuitGymEnv.self_play(run)` makes B a trained policy.

    Observations and actions are the env's own: a Box from `observation.bounds` and actions in
    [-1, 1]^2 (acceleration, steering). `reset(seed=)` seeds the episode sequence; each episode's
    JAX key comes from `self.np_random`. The episode ends as `step_env` says: `terminated` on a
    collision of either car, `truncated` at `env.max_steps`. `info` holds the step's I1, I2, distance
    and collision flags (`PursuitEnv.step_env`).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": common.RENDER_FPS}

    def __init__(self, env: PursuitEnv | None = None, params: EnvParams | None = None,
                 render_mode: str | None = None, render_size: int = 400) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.env, self.params = common.env_and_params(env, params)
        self.observation_space = spaces.Box(*common.box_bounds(self.env, self.params), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (self.env.action_size,), dtype=np.float32)
        self.render_mode, self.render_size = render_mode, render_size
        self._reset, self._step = common.jitted_reset_and_step(self.env)
        self._unused_key = jax.random.key(0)  # step_env keeps gymnax's key argument and ignores it
        self._state = None

    @classmethod
    def self_play(cls, run: str | Path = "shipped", seed_index: int = 0, **kwargs: Any) -> PursuitGymEnv:
        """A against B driven by `run`'s final actor, in that run's last-stage scene."""
        env, params, _ = common.policy_env(run, seed_index)
        return cls(env, params, **kwargs)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        key = jax.random.key(int(self.np_random.integers(2**31)))
        obs, self._state = self._reset(key, self.params)
        return np.asarray(obs), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._state is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        action = np.asarray(action, np.float32)
        obs, self._state, reward, _, info = self._step(self._unused_key, self._state, action, self.params)
        obs, reward, info = jax.device_get((obs, reward, info))
        info = common.host_info(info)
        return np.asarray(obs), float(reward), info.pop("terminated"), info.pop("truncated"), info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None or self._state is None:
            return None
        from jaxpursuit.report.render import rgb_array

        return rgb_array(self.env, self._state, self.params, self.render_size)


ENV_ID = "jaxpursuit/Pursuit-v0"  # gymnasium.make(ENV_ID, env=..., params=..., render_mode=...); registered by
#                                   `import jaxpursuit` (jaxpursuit.GYMNASIUM_ID), which any import of this runs
