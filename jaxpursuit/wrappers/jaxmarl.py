"""`PursuitMARL`: both cars as the agents "A" and "B" of a JaxMARL `MultiAgentEnv` (the optional ``marl`` extra).

    from jaxpursuit.wrappers.jaxmarl import make
    env = make("jaxpursuit_v0")                  # or PursuitMARL(env, params), PursuitMARL(stage="II")
    obs, state = env.reset(key)                  # {"A": (obs_size,), "B": (obs_size,)}
    obs, state, rewards, dones, infos = env.step(key, state, {"A": a, "B": b})

JaxMARL's own `make` knows only its built-in envs, so this module has its own under the same id as
`PursuitParallelEnv` (PettingZoo).
"""

from __future__ import annotations

from functools import partial
from typing import Any

import jax
import jax.numpy as jnp

try:
    from jaxmarl.environments import spaces
    from jaxmarl.environments.multi_agent_env import MultiAgentEnv
except ImportError as e:
    raise ModuleNotFoundError(f'jaxpursuit.wrappers.jaxmarl needs jaxmarl: pip install -e ".[marl]" ({e})',
                              name="jaxmarl") from e

from jaxpursuit.env import EnvParams, PursuitEnv
from jaxpursuit.env.pursuit import EnvState
from jaxpursuit.wrappers import common

ENV_ID = "jaxpursuit_v0"
AGENTS = ("A", "B")
# info entries from both sides, stacked in agent order (A's, B's), as JaxMARL's LogWrapper stacks its own
PAIRED = {"I1": ("I1_A", "I1_B"), "collision": ("collision_A", "collision_B"), "capture": ("capture_A", "capture_B"),
          "in_sector": ("in_sector_A", "in_sector_B"), "speed": ("speed_A", "speed_B")}
SHARED = ("distance", "penalty", "terminated", "truncated")  # the same for both, repeated per agent


class PursuitMARL(MultiAgentEnv):
    """Cars "A" and "B" act at once; B's action replaces the params' scripted or policy B. Each agent
    observes from its own side (`PursuitEnv.observe` for A, `observe_b` for B: the same function) and
    gets its own reward (25): its attack index on the other, its own obstacle index and collision
    penalty, the shared distance penalty, the capture reward from its side.

    `dones` has "A", "B" and "__all__", all equal: the episode ends for both at once, on a collision of
    either car or a capture (terminated) or at `env.max_steps` (truncated); `infos["terminated"]` and
    `infos["truncated"]` tell which. `step` auto-resets like `PursuitEnv.step` (a fresh episode only
    for the envs that ended). Every info entry has one value per agent, in the order of `agents`.
    The params are fixed per instance, as in JaxMARL's envs (a new `PursuitMARL` for other values).
    """

    def __init__(self, env: PursuitEnv | None = None, params: EnvParams | None = None,
                 stage: str | None = None) -> None:
        super().__init__(num_agents=len(AGENTS))
        self.env, self.params = common.env_and_params(env, params, stage, b_given=True)
        self.agents = list(AGENTS)
        low, high = common.box_bounds(self.env, self.params)
        self.observation_spaces = {a: spaces.Box(jnp.asarray(low), jnp.asarray(high), low.shape, jnp.float32)
                                   for a in AGENTS}
        self.action_spaces = {a: spaces.Box(-1.0, 1.0, (self.env.action_size,), jnp.float32) for a in AGENTS}

    @property
    def name(self) -> str:
        return ENV_ID

    @property
    def agent_classes(self) -> dict[str, list[str]]:
        return {"A": ["A"], "B": ["B"]}

    def get_obs(self, state: EnvState) -> dict[str, jax.Array]:
        return {"A": self.env.observe(state, self.params), "B": self.env.observe_b(state, self.params)}

    @partial(jax.jit, static_argnums=(0,))
    def reset(self, key: jax.Array) -> tuple[dict[str, jax.Array], EnvState]:
        _, state = self.env.reset(key, self.params)
        return self.get_obs(state), state

    def step_env(self, key: jax.Array, state: EnvState, actions: dict[str, jax.Array]) -> tuple:
        obs_a, state, rewards, dones, infos = self.transition(state, actions)
        return {"A": obs_a, "B": self.env.observe_b(state, self.params)}, state, rewards, dones, infos

    def transition(self, state: EnvState, actions: dict[str, jax.Array]) -> tuple:
        """`step_env` with A's observation alone (B's is taken once, after any reset)."""
        obs_a, state, reward_a, reward_b, done, info = common.step_both(self.env, state, actions["A"], actions["B"],
                                                                        self.params)
        return obs_a, state, {"A": reward_a, "B": reward_b}, dict.fromkeys((*AGENTS, "__all__"), done), per_agent(info)

    @partial(jax.jit, static_argnums=(0,))
    def step(self, key: jax.Array, state: EnvState, actions: dict[str, jax.Array],
             reset_state: EnvState | None = None) -> tuple:
        """`step_env`, then where the episode ended a fresh one (from `key`, or `reset_state` if given):
        obs and state are the new episode's; rewards, dones and infos belong to the step that ended it."""
        obs_a, next_state, rewards, dones, infos = self.transition(state, actions)
        done = dones["__all__"]
        if reset_state is None:
            obs_a, next_state = self.env.auto_reset(done, key, next_state, obs_a, self.params)
        else:
            next_state = jax.tree.map(lambda r, s: jnp.where(done, r, s), reset_state, next_state)
            obs_a = self.env.observe(next_state, self.params)
        return {"A": obs_a, "B": self.env.observe_b(next_state, self.params)}, next_state, rewards, dones, infos


def per_agent(info: dict[str, jax.Array]) -> dict[str, jax.Array]:
    """`PursuitEnv.step_env`'s info as entries of shape (2,): (A's, B's)."""
    out = {k: jnp.stack([info[a], info[b]]) for k, (a, b) in PAIRED.items()}
    out.update({k: jnp.stack([info[k], info[k]]) for k in SHARED})
    return out


def make(env_id: str = ENV_ID, **kwargs: Any) -> PursuitMARL:
    """The two-player env, as `jaxmarl.make` would return it."""
    if env_id != ENV_ID:
        raise ValueError(f"env_id: jaxpursuit's JaxMARL env is {ENV_ID!r}, got {env_id!r}")
    return PursuitMARL(**kwargs)
