"""The fused loop: counters, buffer filling, finite metrics, one compilation across stages and replay ratios,
and the NaN watchdog's counts."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpursuit.agents.sac import SAC, SACHyper
from jaxpursuit.env import PursuitEnv
from jaxpursuit.loop.fused import make_train
from jaxpursuit.loop.league import LeagueParams
from tests.conftest import backend_compilations, pool_env

FIXED = LeagueParams.create()  # B as b_mix says


@pytest.fixture(scope="module")
def loop():
    """One small loop for every test here (one compilation): (env, a fresh runner, the jitted chunk, params).
    Its updates begin at learning_starts; a chunk called with 0 updates per iteration never updates, so a
    NaN put into the agent stays where it was put, and the buffer keeps every transition of a chunk."""
    plain = PursuitEnv(max_obstacles=2, max_steps=20)
    agent = SAC(plain.obs_size, plain.action_size, hidden=(16, 16), target_policy=True)
    env = pool_env(plain, agent)
    init, train_chunk = make_train(env, agent, num_envs=8, buffer_size=512, batch_size=32, learning_starts=64,
                                   iters_per_chunk=10)
    params = env.make_params(n_obstacles_max=2)
    return env, jax.jit(init)(jax.random.key(0), params), jax.jit(train_chunk), params


def test_train_chunk_runs_learns_nothing_nan_and_compiles_once(loop):
    env, runner, chunk, p1 = loop
    hyper = SACHyper.create()
    with backend_compilations() as first:
        runner, m = chunk(runner, p1, FIXED, hyper, jnp.int32(1))
    assert first.count("jit(train_chunk)") <= 1  # none where an earlier test of this process compiled it
    assert int(runner.env_steps) == 80 and int(runner.buffer.size) == 80
    assert int(m["updates"]) == 3  # one per iteration that reached learning_starts = 64: at 64, 72 and 80 steps
    p2 = env.make_params(n_obstacles_min=2, n_obstacles_max=2, obstacle_size_min=2.0, obstacle_size_max=5.0,
                         b_mix=(0.0, 0.0, 1.0, 0.0))
    with backend_compilations() as again:  # other env values, SAC values and replay ratio: nothing compiles
        runner, m = chunk(runner, p2, FIXED, SACHyper.create(target_entropy=-1.0), jnp.int32(2))
    assert again == []
    assert int(m["updates"]) == 20 and int(runner.agent.updates) == 23
    assert all(np.all(np.isfinite(np.asarray(v))) for v in m.values())
    assert int(m["episodes"]) >= 8  # max_steps = 20 over 10 iterations: every env finished at least once
    assert 0.0 <= float(m["time_ratio_A"]) <= 1.0 and 0.0 <= float(m["episode_ratio_A"]) <= 1.0
    assert 1.0 <= float(m["mean_length"]) <= 20.0


# ---------------------------------------------------------------- NaN watchdog
NO_UPDATES = jnp.int32(0)


def nonfinite(tree) -> int:
    return sum(int(np.sum(~np.isfinite(np.asarray(x)))) for x in jax.tree.leaves(tree))


def poison_first(tree, where):
    """`tree` with a NaN in the first entry of every leaf whose path names `where`; (tree, how many)."""
    hits = []

    def put(path, x):
        if where in jax.tree_util.keystr(path) and jnp.issubdtype(x.dtype, jnp.inexact):
            hits.append(path)
            return x.reshape(-1).at[0].set(jnp.nan).reshape(x.shape)
        return x

    return jax.tree_util.tree_map_with_path(put, tree), len(hits)


def test_watchdog_counts_a_nan_in_target_networks_and_adam_moments(loop):
    _, runner, chunk, params = loop
    _, m = chunk(runner, params, FIXED, SACHyper.create(), NO_UPDATES)
    assert int(m["nonfinite_params"]) == 0 and int(m["nonfinite_obs"]) == 0 and int(m["updates"]) == 0
    agent, n_target = poison_first(runner.agent, "target_critic_params")
    agent, n_actor = poison_first(agent, "target_actor_params")
    agent, n_mu = poison_first(agent, ".mu")  # Adam's first moments, of all three optimisers
    agent, n_nu = poison_first(agent, ".nu")
    assert n_target and n_actor and n_mu >= 3 and n_nu >= 3
    new, m = chunk(runner.replace(agent=agent), params, FIXED, SACHyper.create(), NO_UPDATES)
    assert int(m["updates"]) == 0 and m["nonfinite_params"].dtype == jnp.int32
    assert int(m["nonfinite_params"]) == n_target + n_actor + n_mu + n_nu
    assert nonfinite((new.agent.actor_params, new.agent.critic_params, new.agent.log_alpha)) == 0


def test_watchdog_counts_a_nan_observation_gone_by_the_chunk_end(loop):
    """Env 0's car B at NaN two steps before the time limit: its observations and rewards are NaN for three
    transitions, then the truncation resets it, so the chunk ends with finite observations; the buffer
    keeps the NaN transitions, and the count is every non-finite entry the buffer received."""
    env, runner, chunk, params = loop
    s = runner.env_state
    s = s.replace(car_b=s.car_b.replace(x=s.car_b.x.at[0].set(jnp.nan)), time=s.time.at[0].set(env.max_steps - 3))
    new, m = chunk(runner.replace(env_state=s), params, FIXED, SACHyper.create(), NO_UPDATES)
    assert nonfinite(new.obs) == 0  # gone by the end of the chunk
    rows = {k: v[: int(new.buffer.size)] for k, v in new.buffer.data.items() if k != "terminated"}
    in_buffer = nonfinite(rows)
    assert int(new.buffer.size) == 80 and in_buffer > 0
    assert not np.isfinite(np.asarray(rows["reward"][:3 * 8])).all()  # env 0's of the first 3 steps (8 envs)
    assert int(m["nonfinite_obs"]) == in_buffer and m["nonfinite_obs"].dtype == jnp.int32
