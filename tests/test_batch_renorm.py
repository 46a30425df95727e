"""Batch renormalisation: its statistics and corrections on hand values, r and d constant in the gradient,
and the layer's running statistics in training and evaluation mode."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpursuit.agents.batch_renorm import BatchRenorm, renormalise

X = jnp.array([[1.0, 2.0], [3.0, 6.0]])  # feature 0: mean 2, var 1; feature 1: mean 4, var 4
HAND = {"momentum": 0.9, "epsilon": 0.0, "r_max": 1.5, "d_max": 1.0}


def test_corrections_and_running_statistics_on_hand_values():
    x_hat, mean, var = renormalise(X, jnp.zeros(2), jnp.ones(2), jnp.int32(5), warmup=5, **HAND)
    # feature 0: sigma_B = sigma = 1, r = 1, d = clip(2, -1, 1) = 1; feature 1: sigma_B = 2, r = clip(2) = 1.5,
    # d = clip(4) = 1: x_hat = (x - mu_B) / sigma_B * r + d
    np.testing.assert_allclose(np.asarray(x_hat), [[0.0, -0.5], [2.0, 2.5]], atol=1e-6)
    np.testing.assert_allclose(np.asarray(mean), [0.2, 0.4], atol=1e-6)  # 0 + (1 - 0.9) * mu_B
    np.testing.assert_allclose(np.asarray(var), [1.0, 1.3], atol=1e-6)  # 1 + (1 - 0.9) * (var_B - 1)


def test_before_warmup_it_is_plain_batch_norm():
    x_hat, mean, var = renormalise(X, jnp.zeros(2), jnp.ones(2), jnp.int32(4), warmup=5, **HAND)
    np.testing.assert_allclose(np.asarray(x_hat), [[-1.0, -1.0], [1.0, 1.0]], atol=1e-6)
    np.testing.assert_allclose(np.asarray(mean), [0.2, 0.4], atol=1e-6)  # the statistics move all the same
    np.testing.assert_allclose(np.asarray(var), [1.0, 1.3], atol=1e-6)


def test_r_and_d_are_constants_in_the_gradient():
    w = jnp.array([[0.3, -1.0], [2.0, 0.5]])

    def loss(x, steps):
        return jnp.sum(w * renormalise(x, jnp.zeros(2), jnp.ones(2), steps, warmup=5, **HAND)[0])

    plain, renormed = jax.grad(loss)(X, jnp.int32(0)), jax.grad(loss)(X, jnp.int32(5))
    # x_hat = BN(x) r + d with r, d held: the gradient is batch norm's scaled by r per feature
    np.testing.assert_allclose(np.asarray(renormed), np.asarray(plain) * np.array([1.0, 1.5]), atol=1e-6)


def test_layer_trains_its_statistics_and_evaluates_with_them():
    train, evaluate = BatchRenorm(True, momentum=0.9, warmup=0), BatchRenorm(False, momentum=0.9, warmup=0)
    variables = train.init(jax.random.key(0), X)
    stats = variables["batch_stats"]
    np.testing.assert_array_equal(stats["mean"], [0.0, 0.0])
    np.testing.assert_array_equal(stats["var"], [1.0, 1.0])
    assert int(stats["steps"]) == 0
    _, updated = train.apply(variables, X, mutable=["batch_stats"])
    new = updated["batch_stats"]
    np.testing.assert_allclose(np.asarray(new["mean"]), [0.2, 0.4], atol=1e-6)
    np.testing.assert_allclose(np.asarray(new["var"]), [1.0, 1.3], atol=1e-6)
    assert int(new["steps"]) == 1
    y = evaluate.apply({"params": variables["params"], "batch_stats": new}, X)
    want = (np.asarray(X) - [0.2, 0.4]) / np.sqrt(np.array([1.0, 1.3]) + 1e-3)  # scale 1, bias 0 at init
    np.testing.assert_allclose(np.asarray(y), want, rtol=1e-6)


@pytest.mark.parametrize("bad", [{"r_max": 0.5}, {"d_max": -1.0}])
def test_out_of_range_bounds_are_refused_by_the_config(bad):
    from jaxpursuit import config

    key, value = next(iter(bad.items()))
    with pytest.raises(config.ConfigError, match=f"crossq.{key}"):
        config.load([f"crossq.{key}={value}"])
