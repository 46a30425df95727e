"""`PursuitVectorEnv`: N `PursuitEnv`s stepped as one jitted batch, as a `gymnasium.vector.VectorEnv`."""

from __future__ import annotations

import functools
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from jaxpursuit.env import EnvParams, PursuitEnv
from jaxpursuit.wrappers import common

MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)


@functools.cache
def _compiled(env: PursuitEnv):
    """Jitted batched (reset, same-step step, next-step step) for `env`, once per env."""
    keys = jax.vmap(jax.random.key)
    vstep = jax.vmap(env.step_transition, in_axes=(0, 0, 0, None))
    vstep_env = jax.vmap(env.step_env, in_axes=(0, 0, 0, None))
    vreplace = jax.vmap(env.auto_reset, in_axes=(0, 0, 0, 0, None))

    def reset(seeds, params):
        return jax.vmap(env.reset, in_axes=(0, None))(keys(seeds), params)

    def same_step(seeds, state, actions, params):
        return vstep(keys(seeds), state, actions, params)

    def next_step(seeds, state, actions, params, autoreset):
        k = keys(seeds)
        obs, new, reward, done, info = vstep_env(k, state, actions, params)
        # The envs that ended last step start their next episode instead of stepping.
        obs, new = vreplace(jnp.asarray(autoreset), k, new, obs, params)
        return obs, new, reward, info

    return jax.jit(reset), jax.jit(same_step), jax.jit(next_step)


class PursuitVectorEnv(gym.vector.VectorEnv):
    """`num_envs` copies of car A's env (`PursuitGymEnv`) in one jitted `vmap`.

    Auto-reset follows Gymnasium's documented modes: ``NEXT_STEP`` (the default) returns an ended
    episode's last observation and resets that env on the following `step`, ignoring its action there
    (reward 0, not terminated, not truncated, empty info); ``SAME_STEP`` resets within the step, returns
    the new episode's first observation and puts the last one in ``info["final_obs"]`` and its info in
    ``info["final_info"]``. Each env draws its episodes from its own generator seeded ``seed + i``, exactly
    as `gymnasium.vector.SyncVectorEnv` over `PursuitGymEnv`s does, so the two give the same numbers.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": common.RENDER_FPS, "autoreset_mode": MODES[0]}

    def __init__(self, num_envs: int, env: PursuitEnv | None = None, params: EnvParams | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, render_mode: str | None = None,
                 render_size: int = 400) -> None:
        if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        mode = AutoresetMode(autoreset_mode) if isinstance(autoreset_mode, str) else autoreset_mode
        if mode not in MODES:
            raise ValueError(f"autoreset_mode must be one of {[m.value for m in MODES]}, got {autoreset_mode!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.env, self.params = common.env_and_params(env, params)
        self.num_envs = num_envs
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.render_mode, self.render_size = render_mode, render_size
        self.single_observation_space = spaces.Box(*common.box_bounds(self.env, self.params), dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (self.env.action_size,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._rngs: list[np.random.Generator] = []
        self._next_seeds = np.zeros(num_envs, np.int64)  # each env's next episode, drawn from its generator
        self._state = None
        self._autoreset = np.zeros(num_envs, bool)
        self._reset, self._same_step, self._next_step = _compiled(self.env)

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict | None = None) -> tuple[np.ndarray, dict]:
        seeds = [None] * self.num_envs if seed is None else seed
        seeds = [seeds + i for i in range(self.num_envs)] if isinstance(seeds, int) else list(seeds)
        if len(seeds) != self.num_envs:
            raise ValueError(f"seed: a list of seeds needs num_envs={self.num_envs} entries, got {len(seeds)}")
        if seed is not None or not self._rngs:
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        first = np.array([rng.integers(2**31) for rng in self._rngs], np.int64)
        obs, self._state = self._reset(first, self.params)
        self._next_seeds = np.array([rng.integers(2**31) for rng in self._rngs], np.int64)
        self._autoreset[:] = False
        return np.asarray(obs), {}

    def _redraw(self, envs: np.ndarray) -> None:
        for i in np.flatnonzero(envs):
            self._next_seeds[i] = self._rngs[i].integers(2**31)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        if self._state is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        actions = np.asarray(actions, np.float32).reshape(self.action_space.shape)
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            obs, self._state, reward, done, info, final_obs = self._same_step(self._next_seeds, self._state, actions,
                                                                              self.params)
            obs, reward, info, final_obs = jax.device_get((obs, reward, info, final_obs))
            done = np.asarray(done)
            term, trunc = np.asarray(info["terminated"]), np.asarray(info["truncated"])
            # An env that reset within the step reports its old episode's info under final_info only.
            infos = self._infos(info, ~done)
            if np.any(done):
                infos.update(self._finals(final_obs, info, done))
                self._redraw(done)
        else:
            restart = self._autoreset.copy()
            obs, self._state, reward, info = self._next_step(self._next_seeds, self._state, actions, self.params,
                                                             restart)
            obs, reward, info = jax.device_get((obs, reward, info))
            stepped = ~restart
            term, trunc = np.asarray(info["terminated"]) & stepped, np.asarray(info["truncated"]) & stepped
            infos = self._infos(info, stepped)
            reward = np.where(restart, 0.0, reward)
            self._redraw(restart)
            self._autoreset = term | trunc
        return np.asarray(obs), np.asarray(reward, np.float64), term, trunc, infos

    def _infos(self, info: dict, have: np.ndarray) -> dict:
        """Gymnasium's vector info layout: each key (but the terminated / truncated flags, returned apart)
        an (N,) array, zero where an env does not have it, beside an "_key" mask of the envs that do."""
        out = {}
        for k, v in info.items():
            if k in ("terminated", "truncated"):
                continue
            v = np.asarray(v)
            out[k] = np.where(have, v, 0).astype(bool if v.dtype == bool else np.float64)
            out[f"_{k}"] = have.copy()
        return out

    def _finals(self, final_obs: np.ndarray, info: dict, done: np.ndarray) -> dict[str, Any]:
        last = np.full(self.num_envs, None, dtype=object)
        for i in np.flatnonzero(done):
            last[i] = np.asarray(final_obs[i])
        final_info = self._infos(info, done)
        return {"final_obs": last, "_final_obs": done.copy(), "final_info": final_info, "_final_info": done.copy()}

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None or self._state is None:
            return None
        from jaxpursuit.report.render import rgb_array

        state = jax.device_get(self._state)
        return tuple(rgb_array(self.env, jax.tree.map(lambda x, i=i: x[i], state), self.params, self.render_size)
                     for i in range(self.num_envs))
