"""The fused loop: counters, buffer filling, finite metrics, one compilation across stages and replay ratios."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxpursuit.agents.sac import SAC, SACHyper
from jaxpursuit.env import PursuitEnv
from jaxpursuit.loop import make_train


def test_train_chunk_runs_learns_nothing_nan_and_compiles_once():
    env = PursuitEnv(max_obstacles=2, max_steps=20)
    agent = SAC(env.obs_size, env.action_size, hidden=(16, 16))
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
    runner, m = chunk(runner, p1, hyper, jnp.int32(1))
    assert int(runner.env_steps) == 80 and int(runner.buffer.size) == 80
    assert int(m["updates"]) == 3  # one per iteration that reached learning_starts = 64: at 64, 72 and 80 steps
    p2 = env.make_params(n_obstacles_min=2, n_obstacles_max=2, obstacle_size_min=2.0, obstacle_size_max=5.0,
                         b_mix=(0.0, 0.0, 1.0, 0.0))
    runner, m = chunk(runner, p2, SACHyper.create(target_entropy=-1.0), jnp.int32(2))
    assert int(m["updates"]) == 20 and int(runner.agent.updates) == 23
    assert all(np.isfinite(float(v)) for v in m.values())
    assert int(m["episodes"]) >= 8  # max_steps = 20 over 10 iterations: every env finished at least once
    assert 0.0 <= float(m["time_ratio_A"]) <= 1.0 and 0.0 <= float(m["episode_ratio_A"]) <= 1.0
    assert 1.0 <= float(m["mean_length"]) <= 20.0
    assert len(traces) == 1
