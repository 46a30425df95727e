"""Soft Actor-Critic as pure functions of an `SACState` pytree (the paper's section III.A, eqs (13)-(21)).

Twin critics with Polyak-averaged targets, a tanh-Gaussian actor and an automatically tuned
temperature alpha. With `target_policy=True` a Polyak-averaged copy of the actor (Algorithm 1 lines 2
and 20) draws a' for the target; off by default, as in the usual SAC, where a' comes from the actor.
The Bellman target bootstraps through truncation and never through termination:
y = r + gamma (1 - terminated) (min_i Q'_i(s', a') - alpha log pi(a'|s')), a' ~ pi(.|s').
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from jaxpursuit.agents import networks


def _injected(x: Any) -> bool:
    """Whether `x` is the state of `optax.inject_hyperparams` (it holds the step size)."""
    return hasattr(x, "hyperparams")


def _is_count(v: Any) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool) and v >= 1


# The one definition of SAC's hyperparameter bounds, in config's wording, for every caller (SAC, SACHyper,
# make_train, config.validate's sac.* keys): name -> (holds, wording).
# gamma < 1 keeps the soft Q of eq (13) a finite discounted sum; tau = 0 would freeze the target critics.
HYPER_BOUNDS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "gamma": (lambda v: 0 <= v < 1, "must lie in [0, 1)"),
    "tau": (lambda v: 0 < v <= 1, "must lie in (0, 1]"),
    "lr": (lambda v: v > 0, "must be > 0"),
    "init_alpha": (lambda v: v > 0, "must be > 0"),
    "grad_clip": (lambda v: v is None or v > 0, "must be > 0 or null"),
    "batch_size": (_is_count, "must be >= 1"),
    "hidden": (lambda v: len(v) >= 1 and all(_is_count(h) for h in v), "must be a non-empty list of positive widths"),
    # constrained SAC (agents/constrained_sac.py): a share of episodes, and steps of its multiplier
    "cost_budget": (lambda v: v is None or 0 <= v <= 1, "must lie in [0, 1] (a share of episodes) or be null"),
    "lagrange_lr": (lambda v: v >= 0, "must be >= 0"),
    "init_lagrange": (lambda v: v >= 0, "must be >= 0"),
}


def check_hyper(**values: Any) -> None:
    """Refuse any of `values` (keys of HYPER_BOUNDS) out of its bounds: ValueError "sac.<name> <bound>
    (got <value>)", config's wording. A NaN, or a value of the wrong type (a string), is out of bounds too."""
    for name, value in values.items():
        if name not in HYPER_BOUNDS:
            raise ValueError(f"unknown SAC hyperparameter {name!r}; known: {sorted(HYPER_BOUNDS)}")
        holds, what = HYPER_BOUNDS[name]
        try:
            ok = bool(holds(value))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            shown = list(value) if name == "hidden" and isinstance(value, Sequence) else value
            raise ValueError(f"sac.{name} {what} (got {shown!r})")


@struct.dataclass
class SACHyper:
    """Traced hyperparameters: a stage may change them without recompiling."""

    gamma: jax.Array
    tau: jax.Array
    target_entropy: jax.Array
    cost_budget: jax.Array  # constrained SAC's collision budget per episode (agents/constrained_sac.py); unused by SAC
    lagrange_lr: jax.Array  # its multiplier's step per crash beyond the budget; unused by SAC

    @classmethod
    def create(cls, gamma: float = 0.99, tau: float = 0.005, target_entropy: float = -2.0, cost_budget: float = 0.0,
               lagrange_lr: float = 0.0) -> SACHyper:
        check_hyper(gamma=gamma, tau=tau, cost_budget=cost_budget, lagrange_lr=lagrange_lr)
        return cls(gamma=jnp.float32(gamma), tau=jnp.float32(tau), target_entropy=jnp.float32(target_entropy),
                   cost_budget=jnp.float32(cost_budget), lagrange_lr=jnp.float32(lagrange_lr))


@struct.dataclass
class SACState:
    actor_params: Any
    critic_params: Any
    target_critic_params: Any
    target_actor_params: Any  # None unless SAC(target_policy=True)
    log_alpha: jax.Array
    actor_opt: Any
    critic_opt: Any
    alpha_opt: Any
    updates: jax.Array  # int32 gradient steps taken
    # constrained SAC's (agents/constrained_sac.py); None for SAC, so its checkpoints hold no such entries
    cost_critic_params: Any = None
    target_cost_critic_params: Any = None
    cost_critic_opt: Any = None
    lagrange: Any = None  # float32 multiplier lambda >= 0 of the collision budget


class SAC:
    """Static parts of the agent (network shapes, optimisers); the numbers live in `SACState`/`SACHyper`."""

    # What `update` reports (the fused loop averages each over a chunk's updates): constrained SAC's to extend.
    update_metrics: tuple[str, ...] = ("critic_loss", "q_mean", "actor_loss", "entropy", "alpha_loss", "alpha")

    def transition_extras(self, collision_a: jax.Array) -> dict[str, jax.Array]:
        """Fields a replay transition carries beside (obs, action, reward, next_obs, terminated), from A's
        collision flag of its step: none here (constrained SAC's cost critic adds its cost)."""
        del collision_a
        return {}

    def __init__(self, obs_size: int, action_dim: int, hidden: Sequence[int] = (256, 256), lr: float = 1e-3,
                 grad_clip: float | None = None, init_alpha: float = 1.0, target_policy: bool = False) -> None:
        check_hyper(hidden=hidden, lr=lr, grad_clip=grad_clip, init_alpha=init_alpha)
        self.obs_size, self.action_dim = obs_size, action_dim
        self.actor = networks.Actor(action_dim=action_dim, hidden=tuple(hidden))
        self.critic = networks.TwinCritic(hidden=tuple(hidden))
        chain = [] if grad_clip is None else [optax.clip_by_global_norm(grad_clip)]
        # the step size lives in the optimiser state (a traced value), so that runs side by side in one
        # program may each have their own (`with_lr`, sweep.sac.lr)
        self.opt = optax.chain(*chain, optax.inject_hyperparams(optax.adam)(learning_rate=lr))
        self.init_alpha = init_alpha
        self.target_policy = target_policy
        self.deterministic_action = networks.deterministic_apply(self.actor)  # (actor_params, obs) -> tanh(mean)

    def init(self, key: jax.Array) -> SACState:
        k_a, k_c = jax.random.split(key)
        obs, act = jnp.zeros((1, self.obs_size)), jnp.zeros((1, self.action_dim))
        return self.initial_state(self.actor.init(k_a, obs), self.critic.init(k_c, obs, act))

    def initial_state(self, actor_params: Any, critic_params: Any) -> SACState:
        """The state of freshly initialised networks: targets equal to them, fresh optimisers, alpha at
        init_alpha, no updates."""
        log_alpha = jnp.log(jnp.float32(self.init_alpha))
        return SACState(actor_params=actor_params, critic_params=critic_params, target_critic_params=critic_params,
                        target_actor_params=actor_params if self.target_policy else None,
                        log_alpha=log_alpha, actor_opt=self.opt.init(actor_params),
                        critic_opt=self.opt.init(critic_params), alpha_opt=self.opt.init(log_alpha),
                        updates=jnp.zeros((), jnp.int32))

    @staticmethod
    def with_lr(state: SACState, lr: jax.Array) -> SACState:
        """`state` with Adam step size `lr` in all its optimisers (a cost critic's too): a scalar, or one
        value per entry of a leading (seed) axis of a stacked state."""
        def set_lr(s):
            if not _injected(s):
                return s
            old = s.hyperparams["learning_rate"]
            return s._replace(hyperparams={**s.hyperparams,
                                           "learning_rate": jnp.asarray(lr, old.dtype).reshape(old.shape)})

        def opt(o):
            return jax.tree.map(set_lr, o, is_leaf=_injected)

        return state.replace(actor_opt=opt(state.actor_opt), critic_opt=opt(state.critic_opt),
                             alpha_opt=opt(state.alpha_opt), cost_critic_opt=opt(state.cost_critic_opt))

    @staticmethod
    def lr(state: SACState) -> jax.Array:
        """The Adam step size of `state` (one per seed of a stacked state)."""
        return next(s for s in jax.tree.leaves(state.critic_opt, is_leaf=_injected) if _injected(s)
                    ).hyperparams["learning_rate"]

    # ------------------------------------------------------------------ acting
    def sample_action(self, actor_params, obs: jax.Array, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        """a ~ pi(.|obs) in [-1, 1]^A and its log-prob (with the tanh correction)."""
        return networks.policy_distribution(*self.actor.apply(actor_params, obs)).sample_and_log_prob(seed=key)

    # ------------------------------------------------------------------ losses
    def critic_loss(self, critic_params, state: SACState, batch: dict, key: jax.Array, hyper: SACHyper):
        """0.5 sum_i mean (Q_i(s, a) - y)^2, eqs (13)-(15), with the soft target y above."""
        next_actor = state.target_actor_params if self.target_policy else state.actor_params
        next_a, next_logp = self.sample_action(next_actor, batch["next_obs"], key)
        q_next = jnp.min(self.critic.apply(state.target_critic_params, batch["next_obs"], next_a), axis=0)
        alpha = jnp.exp(state.log_alpha)
        target = batch["reward"] + hyper.gamma * (1.0 - batch["terminated"]) * (q_next - alpha * next_logp)
        q = self.critic.apply(critic_params, batch["obs"], batch["action"])
        loss = 0.5 * jnp.sum(jnp.mean((q - jax.lax.stop_gradient(target)) ** 2, axis=-1))
        return loss, {"critic_loss": loss, "q_mean": jnp.mean(q)}

    def actor_loss(self, actor_params, state: SACState, batch: dict, key: jax.Array):
        """mean(alpha log pi(a|s) - min_i Q_i(s, a)), a ~ pi reparameterised, eqs (16)-(19)."""
        a, logp = self.sample_action(actor_params, batch["obs"], key)
        q = jnp.min(self.critic.apply(state.critic_params, batch["obs"], a), axis=0)
        alpha = jnp.exp(state.log_alpha)
        loss = jnp.mean(alpha * logp - q)
        return loss, {"actor_loss": loss, "entropy": -jnp.mean(logp), "logp": logp}

    @staticmethod
    def alpha_loss(log_alpha: jax.Array, logp: jax.Array, target_entropy: jax.Array) -> jax.Array:
        """-log(alpha) mean(log pi + target entropy), eqs (20)-(21)."""
        return -log_alpha * jnp.mean(jax.lax.stop_gradient(logp) + target_entropy)

    def record_episodes(self, state: SACState, finished: jax.Array, crashes: jax.Array, hyper: SACHyper,
                        learning: jax.Array) -> SACState:
        """What the episodes that ended in one env step tell the agent: nothing, for SAC (constrained
        SAC's multiplier reads their crashes)."""
        return state

    # ------------------------------------------------------------------ update
    def update(self, state: SACState, batch: dict, key: jax.Array, hyper: SACHyper) -> tuple[SACState, dict]:
        """One gradient step of critics, actor and temperature, then the Polyak target update."""
        k_c, k_a = jax.random.split(key)
        (_, c_info), c_grad = jax.value_and_grad(self.critic_loss, has_aux=True)(
            state.critic_params, state, batch, k_c, hyper)
        c_upd, critic_opt = self.opt.update(c_grad, state.critic_opt, state.critic_params)
        critic_params = optax.apply_updates(state.critic_params, c_upd)
        state = state.replace(critic_params=critic_params, critic_opt=critic_opt)

        (_, a_info), a_grad = jax.value_and_grad(self.actor_loss, has_aux=True)(state.actor_params, state, batch, k_a)
        a_upd, actor_opt = self.opt.update(a_grad, state.actor_opt, state.actor_params)
        actor_params = optax.apply_updates(state.actor_params, a_upd)

        logp = a_info.pop("logp")
        al_loss, al_grad = jax.value_and_grad(self.alpha_loss)(state.log_alpha, logp, hyper.target_entropy)
        al_upd, alpha_opt = self.opt.update(al_grad, state.alpha_opt, state.log_alpha)
        log_alpha = optax.apply_updates(state.log_alpha, al_upd)

        target = optax.incremental_update(critic_params, state.target_critic_params, hyper.tau)
        target_actor = state.target_actor_params
        if self.target_policy:
            target_actor = optax.incremental_update(actor_params, target_actor, hyper.tau)
        state = state.replace(actor_params=actor_params, actor_opt=actor_opt, log_alpha=log_alpha,
                              alpha_opt=alpha_opt, target_critic_params=target, target_actor_params=target_actor,
                              updates=state.updates + 1)
        return state, {**c_info, **a_info, "alpha_loss": al_loss, "alpha": jnp.exp(log_alpha)}
