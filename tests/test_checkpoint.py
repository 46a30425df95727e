"""Checkpointer: a runner state round-trips exactly (networks, optimisers, buffer, RNG keys), actions after
restore are identical, and only complete checkpoints count."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpursuit.agents.sac import SAC, SACHyper
from jaxpursuit.checkpoint import Checkpointer
from jaxpursuit.env import PursuitEnv
from jaxpursuit.loop import make_train


@pytest.fixture(scope="module")
def setup():
    env = PursuitEnv(max_obstacles=2, max_steps=20)
    agent = SAC(env.obs_size, env.action_size, hidden=(16, 16), target_policy=True)
    init, chunk = make_train(env, agent, num_envs=4, buffer_size=256, batch_size=16, learning_starts=16,
                             iters_per_chunk=8)
    params = env.make_params(n_obstacles_max=2)
    runner = jax.jit(init)(jax.random.key(0), params)
    runner, _ = jax.jit(chunk)(runner, params, SACHyper.create(), jnp.int32(1))
    return env, agent, init, params, runner


def leaves_equal(a, b) -> bool:
    def raw(x):
        return jax.random.key_data(x) if jnp.issubdtype(x.dtype, jax.dtypes.prng_key) else x

    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    same = (x.dtype == y.dtype and np.array_equal(np.asarray(raw(x)), np.asarray(raw(y)))
            for x, y in zip(la, lb, strict=True))
    return jax.tree.structure(a) == jax.tree.structure(b) and all(same)


def test_round_trip_is_exact_and_actions_identical(setup, tmp_path):
    env, agent, init, params, runner = setup
    assert int(runner.agent.updates) > 0 and int(runner.buffer.size) == 32
    ckpt = Checkpointer(tmp_path / "ck")
    ckpt.save(5, runner, {"chunk": 5, "stages": [{"name": "I"}]})
    restored, meta = ckpt.restore(jax.eval_shape(init, jax.random.key(0), params))
    assert meta == {"chunk": 5, "stages": [{"name": "I"}]}
    assert leaves_equal(restored, runner)
    assert jnp.issubdtype(restored.key.dtype, jax.dtypes.prng_key)
    obs = runner.obs
    np.testing.assert_array_equal(agent.deterministic_action(restored.agent.actor_params, obs),
                                  agent.deterministic_action(runner.agent.actor_params, obs))
    k = jax.random.key(9)
    np.testing.assert_array_equal(agent.sample_action(restored.agent.actor_params, obs, k)[0],
                                  agent.sample_action(runner.agent.actor_params, obs, k)[0])
    ckpt.close()


def test_latest_and_keep(setup, tmp_path):
    _, _, init, params, runner = setup
    ckpt = Checkpointer(tmp_path / "ck", keep=2)
    assert ckpt.latest_step() is None
    with pytest.raises(FileNotFoundError):
        ckpt.restore(runner)
    small = runner.replace(buffer=None)  # a checkpoint without the buffer
    for step in (1, 2, 3):
        ckpt.save(step, small, {"chunk": step})
    assert ckpt.latest_step() == 3
    assert sorted(int(p.name) for p in (tmp_path / "ck").iterdir() if p.name.isdigit()) == [2, 3]
    # A directory left by a save that never finished is not a checkpoint.
    (tmp_path / "ck" / "4.orbax-checkpoint-tmp-123").mkdir()
    assert Checkpointer(tmp_path / "ck").latest_step() == 3
    restored, meta = Checkpointer(tmp_path / "ck").restore(small, 2)
    assert meta["chunk"] == 2 and restored.buffer is None and leaves_equal(restored.agent, runner.agent)
