"""Batch renormalisation (Ioffe, 2017), the normalisation CrossQ's critics use.

In training mode a layer normalises with its batch's statistics, corrected toward the running ones:
x_hat = (x - mu_B) / sigma_B * r + d, with r = clip(sigma_B / sigma, 1/r_max, r_max) and
d = clip((mu_B - mu) / sigma, -d_max, d_max) held constant in the gradient (r = 1, d = 0, plain batch
norm, for the first `warmup` updates, while the running statistics are still poor). The running mean
and (biased) variance move toward the batch's by 1 - momentum per training call. In evaluation mode it
normalises with the running statistics alone. sigma = sqrt(var + epsilon) throughout.
"""

from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp


def renormalise(x: jax.Array, mean: jax.Array, var: jax.Array, steps: jax.Array, *, momentum: float,
                epsilon: float, r_max: float, d_max: float, warmup: int
                ) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Training mode over the leading axes of `x` (..., F): (x_hat, new running mean, new running var)."""
    axes = tuple(range(x.ndim - 1))
    mu = jnp.mean(x, axis=axes)
    var_b = jnp.mean(jnp.square(x - mu), axis=axes)
    sigma_b, sigma = jnp.sqrt(var_b + epsilon), jnp.sqrt(var + epsilon)
    warm = steps >= warmup
    r = jnp.where(warm, jnp.clip(sigma_b / sigma, 1.0 / r_max, r_max), 1.0)
    d = jnp.where(warm, jnp.clip((mu - mean) / sigma, -d_max, d_max), 0.0)
    r, d = jax.lax.stop_gradient(r), jax.lax.stop_gradient(d)
    x_hat = (x - mu) / sigma_b * r + d
    mu, var_b = jax.lax.stop_gradient(mu), jax.lax.stop_gradient(var_b)
    return x_hat, mean + (1.0 - momentum) * (mu - mean), var + (1.0 - momentum) * (var_b - var)


class BatchRenorm(nn.Module):
    """A batch-renormalisation layer with a learnt scale and bias; its running statistics and count of
    training calls live in the "batch_stats" collection (apply with mutable=["batch_stats"] to train)."""

    train: bool
    momentum: float = 0.99
    epsilon: float = 1e-3
    r_max: float = 3.0
    d_max: float = 5.0
    warmup: int = 10_000

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        features = x.shape[-1]
        mean = self.variable("batch_stats", "mean", jnp.zeros, (features,), jnp.float32)
        var = self.variable("batch_stats", "var", jnp.ones, (features,), jnp.float32)
        steps = self.variable("batch_stats", "steps", jnp.zeros, (), jnp.int32)
        scale = self.param("scale", nn.initializers.ones, (features,))
        bias = self.param("bias", nn.initializers.zeros, (features,))
        if self.train:
            x_hat, new_mean, new_var = renormalise(x, mean.value, var.value, steps.value, momentum=self.momentum,
                                                   epsilon=self.epsilon, r_max=self.r_max, d_max=self.d_max,
                                                   warmup=self.warmup)
            if not self.is_initializing():  # init must return the initial statistics, not one step's
                mean.value, var.value, steps.value = new_mean, new_var, steps.value + 1
        else:
            x_hat = (x - mean.value) / jnp.sqrt(var.value + self.epsilon)
        return x_hat * scale + bias
