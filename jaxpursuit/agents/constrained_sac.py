"""Constrained SAC: A's collisions per episode held to a budget by a learned Lagrange multiplier and a cost
critic beside the reward's (SAC-Lagrangian, as in Safety Gym's baselines and Ha et al. 2020).

The problem is max E[soft return (13)] subject to E[collisions per episode] <= d (`SACHyper.cost_budget`),
solved by its Lagrangian:
* the cost c is 1 on the step A collides (which ends the episode), else 0; a cost critic learns its
  discounted sum, y_c = c + gamma (1 - terminated) [Q_c'(s', a')]+, a' ~ pi(.|s'), with a Polyak target
  as the reward critics' (eqs (13)-(15) without the entropy term);
* the actor minimises mean(alpha log pi(a|s) - min_i Q_i(s, a) + lambda [Q_c(s, a)]+), eqs (16)-(19) plus
  the multiplier's term. [x]+ = max(x, 0): a discounted sum of costs >= 0 is never negative, and without
  the clip the actor, paid lambda per unit of Q_c, steers to where the critic errs below zero (unclipped,
  the mean Q_c fell to -0.34 within stage I while A crashed in 21% of its training episodes there:
  docs/results/levers-iv/constrained-unclipped/metrics.jsonl);
* lambda >= 0 is the dual variable: after every env step it moves by `lagrange_lr` per crash beyond the
  budget among the episodes that step ended, lambda <- max(0, lambda + lr (crashes - d episodes)), so it
  grows while more than a share d of the episodes end in a crash and falls back once fewer do. The
  constraint is read from the episodes the envs finish, exactly, not estimated by the cost critic; it
  moves only once the updates have started (the warm-up's random actions are not the policy's).
The reward keeps its own collision penalty: lambda is the price added to it until the budget holds.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import optax

from jaxpursuit.agents import networks
from jaxpursuit.agents.sac import SAC, SACHyper, SACState, check_hyper


class ConstrainedSAC(SAC):
    """`SAC` with a cost critic of the same widths and the multiplier `SACState.lagrange`, starting at
    `init_lagrange`."""

    update_metrics = (*SAC.update_metrics, "cost_critic_loss", "cost_q_mean")

    def transition_extras(self, collision_a: jax.Array) -> dict[str, jax.Array]:
        """The cost critic's cost: A's collision, which ends the episode."""
        return {"cost": collision_a.astype(jnp.float32)}

    def __init__(self, obs_size: int, action_dim: int, hidden: Sequence[int] = (256, 256), lr: float = 1e-3,
                 grad_clip: float | None = None, init_alpha: float = 1.0, target_policy: bool = False,
                 init_lagrange: float = 0.0) -> None:
        super().__init__(obs_size, action_dim, hidden=hidden, lr=lr, grad_clip=grad_clip, init_alpha=init_alpha,
                         target_policy=target_policy)
        check_hyper(init_lagrange=init_lagrange)
        self.cost_critic = networks.TwinCritic(hidden=tuple(hidden), n_critics=1)
        self.init_lagrange = init_lagrange

    def init(self, key: jax.Array) -> SACState:
        k_sac, k_cost = jax.random.split(key)
        state = super().init(k_sac)
        cost_params = self.cost_critic.init(k_cost, jnp.zeros((1, self.obs_size)), jnp.zeros((1, self.action_dim)))
        return state.replace(cost_critic_params=cost_params, target_cost_critic_params=cost_params,
                             cost_critic_opt=self.opt.init(cost_params), lagrange=jnp.float32(self.init_lagrange))

    def cost_q(self, params, obs: jax.Array, action: jax.Array) -> jax.Array:
        """Q_c(s, a): the discounted expected collisions from (s, a) on, as the critic regresses it (it
        may err below zero; its readers clip it)."""
        return self.cost_critic.apply(params, obs, action)[0]

    def cost_critic_loss(self, params, state: SACState, batch: dict, key: jax.Array, hyper: SACHyper):
        """0.5 mean (Q_c(s, a) - y_c)^2, with y_c = c + gamma (1 - terminated) [Q_c'(s', a')]+, a' ~ pi."""
        next_a, _ = self.sample_action(state.actor_params, batch["next_obs"], key)
        q_next = jnp.maximum(self.cost_q(state.target_cost_critic_params, batch["next_obs"], next_a), 0.0)
        target = batch["cost"] + hyper.gamma * (1.0 - batch["terminated"]) * q_next
        q = self.cost_q(params, batch["obs"], batch["action"])
        loss = 0.5 * jnp.mean((q - jax.lax.stop_gradient(target)) ** 2)
        return loss, {"cost_critic_loss": loss, "cost_q_mean": jnp.mean(q)}

    def actor_loss(self, actor_params, state: SACState, batch: dict, key: jax.Array):
        """mean(alpha log pi(a|s) - min_i Q_i(s, a) + lambda [Q_c(s, a)]+), a ~ pi reparameterised."""
        a, logp = self.sample_action(actor_params, batch["obs"], key)
        q = jnp.min(self.critic.apply(state.critic_params, batch["obs"], a), axis=0)
        q_cost = jnp.maximum(self.cost_q(state.cost_critic_params, batch["obs"], a), 0.0)
        loss = jnp.mean(jnp.exp(state.log_alpha) * logp - q + state.lagrange * q_cost)
        return loss, {"actor_loss": loss, "entropy": -jnp.mean(logp), "logp": logp}

    def update(self, state: SACState, batch: dict, key: jax.Array, hyper: SACHyper) -> tuple[SACState, dict]:
        """SAC's step (its actor loss with the multiplier's term), then one step of the cost critic and its
        Polyak target."""
        k_sac, k_cost = jax.random.split(key)
        state, info = super().update(state, batch, k_sac, hyper)
        (_, c_info), grad = jax.value_and_grad(self.cost_critic_loss, has_aux=True)(
            state.cost_critic_params, state, batch, k_cost, hyper)
        upd, opt = self.opt.update(grad, state.cost_critic_opt, state.cost_critic_params)
        params = optax.apply_updates(state.cost_critic_params, upd)
        target = optax.incremental_update(params, state.target_cost_critic_params, hyper.tau)
        state = state.replace(cost_critic_params=params, target_cost_critic_params=target, cost_critic_opt=opt)
        return state, {**info, **c_info}

    def record_episodes(self, state: SACState, finished: jax.Array, crashes: jax.Array, hyper: SACHyper,
                        learning: jax.Array) -> SACState:
        """lambda <- max(0, lambda + lagrange_lr (crashes - cost_budget finished)) where `learning`."""
        step = hyper.lagrange_lr * (crashes.astype(jnp.float32) - hyper.cost_budget * finished.astype(jnp.float32))
        lagrange = jnp.maximum(state.lagrange + jnp.where(learning, step, 0.0), 0.0)
        return state.replace(lagrange=lagrange)
