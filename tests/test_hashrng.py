import jax
import jax.numpy as jnp
import numpy as np

from jaxpursuit.env import hashrng


def test_uniforms_in_unit_interval_and_deterministic():
    u = np.asarray(hashrng.uniforms(jax.random.key(3), 100_000))
    assert u.dtype == np.float32 and u.min() >= 0.0 and u.max() < 1.0
    np.testing.assert_array_equal(u, np.asarray(hashrng.uniforms(jax.random.key(3), 100_000)))
    # Uniform: every decile holds close to a tenth (binomial sd ~ 0.001).
    counts = np.histogram(u, bins=10, range=(0, 1))[0] / u.size
    assert np.all(np.abs(counts - 0.1) < 0.005)
    # Neighbouring numbers are uncorrelated.
    assert abs(np.corrcoef(u[:-1], u[1:])[0, 1]) < 0.01


def test_distinct_keys_give_unrelated_streams():
    keys = jax.random.split(jax.random.key(0), 64)
    u = np.asarray(jax.vmap(lambda k: hashrng.uniforms(k, 32))(keys))
    assert len({row.tobytes() for row in u}) == 64
    assert abs(np.corrcoef(u[0], u[1])[0, 1]) < 0.6
    # Each position across keys is uniform too.
    col = np.asarray(jax.vmap(lambda k: hashrng.uniforms(k, 1))(jax.random.split(jax.random.key(1), 20_000)))[:, 0]
    assert abs(col.mean() - 0.5) < 0.01


def test_raw_and_typed_keys_and_split():
    raw = jax.random.PRNGKey(5)
    typed = jax.random.wrap_key_data(raw)
    np.testing.assert_array_equal(np.asarray(hashrng.uniforms(raw, 8)), np.asarray(hashrng.uniforms(typed, 8)))
    ks = hashrng.split(typed, 16)
    assert jnp.issubdtype(ks.dtype, jax.dtypes.prng_key) and ks.shape == (16,)
    data = np.asarray(jax.random.key_data(ks))
    assert len({tuple(r) for r in data}) == 16
    assert hashrng.split(raw, 4).shape == (4, 2)
