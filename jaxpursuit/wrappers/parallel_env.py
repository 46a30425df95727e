"""`PursuitParallelEnv`: both cars as agents of a PettingZoo `ParallelEnv`."""

from __future__ import annotations

import functools

import jax
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from jaxpursuit.env import EnvParams, PursuitEnv
from jaxpursuit.wrappers import common

AGENTS = ("A", "B")


@functools.cache
def _compiled(env: PursuitEnv):
    """Jitted (reset, step) of both cars for `env`, once per env however many wrappers use it."""

    def reset(key, params):
        obs, state = env.reset(key, params)
        return (obs, env.observe_b(state, params)), state

    def step(state, action_a, action_b, params):
        obs, state, reward_a, reward_b, _, info = common.step_both(env, state, action_a, action_b, params)
        return (obs, env.observe_b(state, params)), state, (reward_a, reward_b), info

    return jax.jit(reset), jax.jit(step)


class PursuitParallelEnv(ParallelEnv):
    """Cars "A" and "B" act at once; each sees the world from its own side (`observe` / `observe_b`,
    the same function) and gets its own reward (25): I1 of its own attack on the other, its own obstacle
    index and collision penalty, the shared distance penalty. B's action replaces the scripted or policy
    B of `params`. The episode ends for both at once: terminated when either car collides, truncated
    at `env.max_steps`; the agents list is then empty until `reset`."""

    metadata = {"name": "jaxpursuit_v0", "render_modes": ["rgb_array"], "render_fps": common.RENDER_FPS,
                "is_parallelizable": True}

    def __init__(self, env: PursuitEnv | None = None, params: EnvParams | None = None,
                 render_mode: str | None = None, render_size: int = 400) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.env, self.params = common.env_and_params(env, params)
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self.render_mode, self.render_size = render_mode, render_size
        bounds = common.box_bounds(self.env, self.params)
        self._spaces = {a: (spaces.Box(*bounds, dtype=np.float32),
                            spaces.Box(-1.0, 1.0, (self.env.action_size,), dtype=np.float32)) for a in AGENTS}
        self._np_random, _ = seeding.np_random(None)
        self._state = None
        self._reset, self._step = _compiled(self.env)

    # PettingZoo asks for the very same space object at every call (so that seeding a space sticks).
    def observation_space(self, agent: str) -> spaces.Box:
        return self._spaces[agent][0]

    def action_space(self, agent: str) -> spaces.Box:
        return self._spaces[agent][1]

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        if seed is not None:
            self._np_random, _ = seeding.np_random(seed)
        key = jax.random.key(int(self._np_random.integers(2**31)))
        obs, self._state = self._reset(key, self.params)
        self.agents = list(AGENTS)
        return dict(zip(AGENTS, map(np.asarray, obs), strict=True)), {a: {} for a in AGENTS}

    def step(self, actions: dict) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise RuntimeError("the episode has ended: call reset() before step()")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"actions: no action for agent(s) {missing}")
        a, b = (np.asarray(actions[k], np.float32) for k in AGENTS)
        obs, self._state, rewards, info = self._step(self._state, a, b, self.params)
        obs, rewards, info = jax.device_get((obs, rewards, info))
        info = common.host_info(info)
        term, trunc = info.pop("terminated"), info.pop("truncated")
        self.agents = [] if term or trunc else list(AGENTS)
        out = (dict(zip(AGENTS, map(np.asarray, obs), strict=True)),
               dict(zip(AGENTS, map(float, rewards), strict=True)),
               dict.fromkeys(AGENTS, term), dict.fromkeys(AGENTS, trunc), {k: dict(info) for k in AGENTS})
        return out

    def render(self) -> np.ndarray | None:
        if self.render_mode is None or self._state is None:
            return None
        from jaxpursuit.report.render import rgb_array

        return rgb_array(self.env, self._state, self.params, self.render_size)

    def close(self) -> None:
        pass
