"""Ring buffer: wrap-around, sampling only filled rows and uniformly, compile once, errors."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpursuit.agents import replay


def example():
    return {"obs": jnp.zeros(3), "action": jnp.zeros(2), "done": jnp.zeros((), bool)}


def batch(start, n):
    ids = jnp.arange(start, start + n, dtype=jnp.float32)
    return {"obs": jnp.stack([ids] * 3, 1), "action": jnp.stack([ids, -ids], 1), "done": ids % 2 == 0}


def test_add_wraps_around_overwriting_the_oldest():
    buf = replay.init(example(), capacity=10)
    traces = []

    def counted(buf, batch):
        traces.append(1)
        return replay.add(buf, batch)

    add = jax.jit(counted)
    buf = add(buf, batch(0, 4))
    assert int(buf.pos) == 4 and int(buf.size) == 4
    buf = add(buf, batch(4, 4))
    buf = add(buf, batch(8, 4))  # rows 8, 9, then 0, 1
    assert int(buf.pos) == 2 and int(buf.size) == 10
    np.testing.assert_array_equal(np.asarray(buf.data["obs"][:, 0]), [10, 11, 2, 3, 4, 5, 6, 7, 8, 9])
    np.testing.assert_array_equal(np.asarray(buf.data["action"][:, 1]), -np.asarray(buf.data["obs"][:, 0]))
    np.testing.assert_array_equal(np.asarray(buf.data["done"]), np.asarray(buf.data["obs"][:, 0]) % 2 == 0)
    assert len(traces) == 1  # the moving write position is traced: one program for every add


def test_sample_draws_only_filled_rows_uniformly():
    buf = replay.add(replay.init(example(), capacity=100), batch(0, 7))
    got = np.asarray(jax.jit(replay.sample, static_argnums=2)(buf, jax.random.key(0), 7000)["obs"][:, 0])
    assert set(np.unique(got)) == set(range(7))
    freq = np.bincount(got.astype(int), minlength=7) / got.size
    assert np.all(np.abs(freq - 1 / 7) < 0.02)


def test_rows_stay_aligned_across_fields():
    buf = replay.add(replay.init(example(), capacity=16), batch(0, 16))
    s = replay.sample(buf, jax.random.key(1), 64)
    np.testing.assert_array_equal(np.asarray(s["action"][:, 0]), np.asarray(s["obs"][:, 2]))
    np.testing.assert_array_equal(np.asarray(s["done"]), np.asarray(s["obs"][:, 0]) % 2 == 0)


def test_bad_sizes_are_refused():
    with pytest.raises(ValueError, match="capacity"):
        replay.init(example(), capacity=0)
    with pytest.raises(ValueError, match="capacity"):
        replay.add(replay.init(example(), capacity=4), batch(0, 5))
