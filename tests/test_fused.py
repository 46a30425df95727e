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
from tests.conftest import pool_env

FIXED = LeagueParams.create()  # B as b_mix says


def test_train_chunk_runs_learns_nothing_nan_and_compiles_once():
    plain = PursuitEnv(max_obstacles=2, max_steps=20)
    agent = SAC(plain.obs_size, plain.action_size, hidden=(16, 16))
    env = pool_env(plain, agent)
    init, train_chunk = make_train(env, agent, num_envs=8, buffer_size=512, batch_size=32, learning_starts=64,
                                   iters_per_chunk=10)
    traces = []

    def counted(*args):
        traces.append(1)
        return train_chunk(*args)

    chunk = jax.jit(counted)
    p1 = env.make_params(n_obstacles_max=2)
    runner = jax.jit(init)(jax.random.key(0), p1)
    hyper = SACHyper.create()
    runner, m = chunk(runner, p1, FIXED, hyper, jnp.int32(1))
    assert int(runner.env_steps) == 80 and int(runner.buffer.size) == 80
    assert int(m["updates"]) == 3  # one per iteration that reached learning_starts = 64: at 64, 72 and 80 steps
    p2 = env.make_params(n_obstacles_min=2, n_obstacles_max=2, obstacle_size_min=2.0, obstacle_size_max=5.0,
                         b_mix=(0.0, 0.0, 1.0, 0.0))
    runner, m = chunk(runner, p2, FIXED, SACHyper.create(target_entropy=-1.0), jnp.int32(2))
    assert int(m["updates"]) == 20 and int(runner.agent.updates) == 23
    assert all(np.all(np.isfinite(np.asarray(v))) for v in m.values())
    assert int(m["episodes"]) >= 8  # max_steps = 20 over 10 iterations: every env finished at least once
    assert 0.0 <= float(m["time_ratio_A"]) <= 1.0 and 0.0 <= float(m["episode_ratio_A"]) <= 1.0
    assert 1.0 <= float(m["mean_length"]) <= 20.0
    assert len(traces) == 1


# ---------------------------------------------------------------- NaN watchdog
@pytest.fixture(scope="module")
def watched():
    """A loop whose chunks never update (learning_starts out of reach), so a NaN put into the agent stays
    where it was put, and a buffer large enough to keep every transition of a chunk."""
    plain = PursuitEnv(max_obstacles=2, max_steps=20)
    agent = SAC(plain.obs_size, plain.action_size, hidden=(8,), target_policy=True)
    env = pool_env(plain, agent)
    init, train_chunk = make_train(env, agent, num_envs=4, buffer_size=64, batch_size=8, learning_starts=10**6,
                                   iters_per_chunk=6)
    params = env.make_params(n_obstacles_max=2)
    return env, jax.jit(init)(jax.random.key(0), params), jax.jit(train_chunk), params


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


def test_watchdog_counts_a_nan_in_target_networks_and_adam_moments(watched):
    _, runner, chunk, params = watched
    _, m = chunk(runner, params, FIXED, SACHyper.create(), jnp.int32(1))
    assert int(m["nonfinite_params"]) == 0 and int(m["nonfinite_obs"]) == 0 and int(m["updates"]) == 0
    agent, n_target = poison_first(runner.agent, "target_critic_params")
    agent, n_actor = poison_first(agent, "target_actor_params")
    agent, n_mu = poison_first(agent, ".mu")  # Adam's first moments, of all three optimisers
    agent, n_nu = poison_first(agent, ".nu")
    assert n_target and n_actor and n_mu >= 3 and n_nu >= 3
    new, m = chunk(runner.replace(agent=agent), params, FIXED, SACHyper.create(), jnp.int32(1))
    assert int(m["updates"]) == 0 and m["nonfinite_params"].dtype == jnp.int32
    assert int(m["nonfinite_params"]) == n_target + n_actor + n_mu + n_nu
    assert nonfinite((new.agent.actor_params, new.agent.critic_params, new.agent.log_alpha)) == 0


def test_watchdog_counts_a_nan_observation_gone_by_the_chunk_end(watched):
    """Env 0's car B at NaN two steps before the time limit: its observations and rewards are NaN for three
    transitions, then the truncation resets it, so the chunk ends with finite observations; the buffer
    keeps the NaN transitions, and the count is every non-finite entry the buffer received."""
    env, runner, chunk, params = watched
    s = runner.env_state
    s = s.replace(car_b=s.car_b.replace(x=s.car_b.x.at[0].set(jnp.nan)), time=s.time.at[0].set(env.max_steps - 3))
    new, m = chunk(runner.replace(env_state=s), params, FIXED, SACHyper.create(), jnp.int32(1))
    assert nonfinite(new.obs) == 0  # gone by the end of the chunk
    rows = {k: v[: int(new.buffer.size)] for k, v in new.buffer.data.items() if k != "terminated"}
    in_buffer = nonfinite(rows)
    assert int(new.buffer.size) == 24 and in_buffer > 0
    assert not np.isfinite(np.asarray(rows["reward"][:12])).all()
    assert int(m["nonfinite_obs"]) == in_buffer and m["nonfinite_obs"].dtype == jnp.int32
