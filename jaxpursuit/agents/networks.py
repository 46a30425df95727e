"""Actor and twin critic in flax, and the tanh-squashed Gaussian policy (SAC, eqs (13)-(19)).

The actor maps an observation to the mean and log-std of a diagonal Gaussian over pre-squash actions;
`policy_distribution` squashes it through tanh with distrax, whose log-prob includes the tanh
correction. `deterministic_apply(actor)` gives ``apply(params, obs) -> tanh(mean)``, the signature
`PursuitEnv(opponent_apply=...)` takes, so trained actor parameters become the self-play opponent
without conversion.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import distrax
import flax.linen as nn
import jax
import jax.numpy as jnp

from jaxpursuit.agents.batch_renorm import BatchRenorm

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0
# The actor's layers by name (an export reads them by these names, not by flax's automatic numbering).
ACTOR_TRUNK, ACTOR_MEAN, ACTOR_LOG_STD = "trunk", "mean", "log_std"


def hidden_names(n: int) -> list[str]:
    """The names of an MLP's `n` hidden layers, input side first."""
    return [f"hidden_{i}" for i in range(n)]


class MLP(nn.Module):
    hidden: Sequence[int]

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for width, name in zip(self.hidden, hidden_names(len(self.hidden)), strict=True):
            x = nn.relu(nn.Dense(width, name=name)(x))
        return x


class Actor(nn.Module):
    """obs -> (mean, log_std) of the pre-squash Gaussian; log_std squashed into [LOG_STD_MIN, LOG_STD_MAX]."""

    action_dim: int
    hidden: Sequence[int] = (256, 256)

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        h = MLP(self.hidden, name=ACTOR_TRUNK)(obs)
        mean = nn.Dense(self.action_dim, name=ACTOR_MEAN)(h)
        raw = nn.Dense(self.action_dim, name=ACTOR_LOG_STD)(h)
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (jnp.tanh(raw) + 1.0)
        return mean, log_std


class TwinCritic(nn.Module):
    """(obs, action) -> Q values of `n_critics` independent critics, shape (n_critics, ...)."""

    hidden: Sequence[int] = (256, 256)
    n_critics: int = 2

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        x = jnp.concatenate([obs, action], axis=-1)
        ensemble = nn.vmap(MLP, variable_axes={"params": 0}, split_rngs={"params": True}, in_axes=None,
                           out_axes=0, axis_size=self.n_critics)
        h = ensemble(self.hidden)(x)
        heads = nn.vmap(nn.Dense, variable_axes={"params": 0}, split_rngs={"params": True}, in_axes=0,
                        out_axes=0, axis_size=self.n_critics)
        return heads(1)(h)[..., 0]


class RenormCritic(nn.Module):
    """One CrossQ critic: batch renormalisation of the (obs, action) input and after each hidden layer's
    affine map, before its ReLU; `train` picks the batch statistics (training) or the running ones."""

    hidden: Sequence[int]
    train: bool
    renorm: dict = dataclasses.field(default_factory=dict)  # BatchRenorm's momentum, r_max, d_max, warmup

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        x = BatchRenorm(self.train, name="input_norm", **self.renorm)(x)
        for width, name in zip(self.hidden, hidden_names(len(self.hidden)), strict=True):
            x = nn.Dense(width, name=name)(x)
            x = nn.relu(BatchRenorm(self.train, name=f"{name}_norm", **self.renorm)(x))
        return nn.Dense(1, name="head")(x)[..., 0]


class RenormTwinCritic(nn.Module):
    """(obs, action) -> Q values (n_critics, ...) of independent `RenormCritic`s, each with its own
    parameters and statistics."""

    hidden: Sequence[int] = (256, 256)
    n_critics: int = 2
    renorm: dict = dataclasses.field(default_factory=dict)

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array, train: bool = False) -> jax.Array:
        x = jnp.concatenate([obs, action], axis=-1)
        ensemble = nn.vmap(RenormCritic, variable_axes={"params": 0, "batch_stats": 0},
                           split_rngs={"params": True}, in_axes=None, out_axes=0, axis_size=self.n_critics)
        return ensemble(tuple(self.hidden), train, dict(self.renorm), name="critics")(x)


def policy_distribution(mean: jax.Array, log_std: jax.Array) -> distrax.Distribution:
    """tanh(N(mean, exp(log_std))) over the last axis; log_prob includes the tanh Jacobian."""
    base = distrax.MultivariateNormalDiag(loc=mean, scale_diag=jnp.exp(log_std))
    return distrax.Transformed(base, distrax.Block(distrax.Tanh(), ndims=1))


def deterministic_apply(actor: Actor) -> Callable[[object, jax.Array], jax.Array]:
    """``apply(params, obs) -> tanh(mean)``: the evaluation policy and the self-play opponent's apply."""

    def apply(params, obs: jax.Array) -> jax.Array:
        mean, _ = actor.apply(params, obs)
        return jnp.tanh(mean)

    return apply
