"""The JaxMARL env: a `MultiAgentEnv` whose steps equal `PursuitEnv`'s with B's action given, B's side
equal to A's in the mirrored state, dones that follow terminated or truncated, and JaxMARL's LogWrapper."""

import jax
import numpy as np
import pytest

pytest.importorskip("jaxmarl")  # the `marl` extra; dev installs it

from jaxmarl.environments import spaces  # noqa: E402
from jaxmarl.environments.multi_agent_env import MultiAgentEnv  # noqa: E402
from jaxmarl.wrappers.baselines import LogWrapper  # noqa: E402

from jaxpursuit.env import PursuitEnv  # noqa: E402
from jaxpursuit.wrappers.jaxmarl import ENV_ID, PursuitMARL, make  # noqa: E402
from tests.conftest import import_without  # noqa: E402

ENV = PursuitEnv(max_obstacles=4, n_rays=3, max_steps=25)
PARAMS = ENV.make_params(n_obstacles_min=2, n_obstacles_max=4)
N, STEPS = 8, 70


def mirrored(state):
    """The state seen from B: the cars and their hold counters swapped."""
    return ENV.refresh(state.replace(car_a=state.car_b, car_b=state.car_a, held_a=state.held_b,
                                     held_b=state.held_a), PARAMS)


def actions(t: int) -> dict:
    a, b = jax.random.uniform(jax.random.key(t), (2, N, 2), minval=-1.0, maxval=1.0)
    return {"A": a, "B": b}


def test_is_a_multi_agent_env_with_two_agents_and_spaces():
    env = make(ENV_ID, env=ENV, params=PARAMS)
    assert isinstance(env, MultiAgentEnv) and env.agents == ["A", "B"] and env.num_agents == 2
    for agent in env.agents:
        assert isinstance(env.observation_space(agent), spaces.Box)
        assert env.observation_space(agent).shape == (ENV.obs_size,) and env.action_space(agent).shape == (2,)
    obs, _ = env.reset(jax.random.key(0))
    assert set(obs) == {"A", "B"} and all(bool(env.observation_space(a).contains(obs[a])) for a in obs)
    assert isinstance(PursuitMARL(stage="VI").params.b_mix, jax.Array)  # a self-play stage: B's actions given
    with pytest.raises(ValueError, match="env_id"):
        make("MPE_simple_tag_v3")


def test_steps_equal_pursuit_env_with_b_given_and_b_sees_its_own_side():
    """Under JaxMARL's LogWrapper, jitted and vmapped: the steps of `PursuitEnv.step_transition` with B's
    action given; B's observation and reward those of A in the mirrored state; each car's returned
    episode return the sum of its rewards."""
    env = LogWrapper(PursuitMARL(ENV, PARAMS))
    obs, state = jax.vmap(env.reset)(jax.random.split(jax.random.key(1), N))
    ours = jax.jit(jax.vmap(env.step))

    def reference(key, state, a, b):
        """PursuitEnv's step with B's action given, and B's reward and obs from the mirrored state."""
        obs_a, next_state, reward_a, done, info, _ = ENV.step_transition(key, state, a, PARAMS, b)
        _, pre_reset, _, _, _ = ENV.step_env(None, state, a, PARAMS, b)
        reward_b = ENV.step_env(None, mirrored(state), b, PARAMS, a)[2]
        obs_b = ENV.observe(mirrored(next_state), PARAMS)
        return obs_a, obs_b, next_state, reward_a, reward_b, done, info

    theirs = jax.jit(jax.vmap(reference))
    ref_state, running, ended = state.env_state, np.zeros((N, 2)), 0
    for t in range(STEPS):
        keys = jax.random.split(jax.random.key(50 + t), N)
        act = actions(t)
        obs, state, rewards, dones, infos = ours(keys, state, act)
        obs_a, obs_b, ref_state, reward_a, reward_b, done, info = theirs(keys, ref_state, act["A"], act["B"])
        for x, y in zip(jax.tree.leaves(state.env_state), jax.tree.leaves(ref_state), strict=True):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(obs["A"], obs_a)
        np.testing.assert_array_equal(rewards["A"], reward_a)
        np.testing.assert_allclose(obs["B"], obs_b, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(rewards["B"], reward_b, rtol=1e-5, atol=1e-5)
        for k in ("A", "B", "__all__"):
            np.testing.assert_array_equal(dones[k], done)
        np.testing.assert_array_equal(dones["__all__"], infos["terminated"][:, 0] | infos["truncated"][:, 1])
        np.testing.assert_array_equal(infos["collision"], np.stack([info["collision_A"], info["collision_B"]], 1))
        running += np.stack([rewards["A"], rewards["B"]], 1)
        done = np.asarray(done)
        np.testing.assert_array_equal(infos["returned_episode"], np.stack([done, done], 1))
        for i in np.flatnonzero(done):
            np.testing.assert_allclose(infos["returned_episode_returns"][i], running[i], rtol=1e-4, atol=1e-3)
        running[done] = 0.0
        ended += int(done.sum())
    assert ended >= N


def test_reset_state_is_where_an_ended_episode_goes():
    env = PursuitMARL(ENV, PARAMS)
    _, start = env.reset(jax.random.key(2))
    step = jax.jit(env.step)
    _, state = env.reset(jax.random.key(3))
    for t in range(ENV.max_steps):
        act = {k: v[0] for k, v in actions(t).items()}
        obs, state, _, dones, _ = step(jax.random.key(t), state, act, start)
        if bool(dones["__all__"]):
            break
    assert bool(dones["__all__"])
    for x, y in zip(jax.tree.leaves(state), jax.tree.leaves(start), strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_allclose(obs["A"], ENV.observe(start, PARAMS), rtol=1e-6, atol=1e-6)  # jitted vs eager


def test_missing_jaxmarl_names_the_extra(monkeypatch):
    assert 'pip install -e ".[marl]"' in str(import_without(monkeypatch, "jaxpursuit.wrappers.jaxmarl", "jaxmarl"))
