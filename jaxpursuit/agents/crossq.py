"""CrossQ (Bhatt, Palenicek et al., ICLR 2024): SAC with batch-renormalised critics and no target networks.

The same actor, temperature and losses as `SAC` (eqs (13)-(21)), with three changes:
* the critics normalise every layer with batch renormalisation (`batch_renorm`);
* there are no target critics: the soft target uses the critics themselves,
  y = r + gamma (1 - terminated) (min_i Q_i(s', a') - alpha log pi(a'|s')), a' ~ pi(.|s'), held
  constant in the gradient;
* (s, a) and (s', a') go through the critics as one joint batch in training mode, so that both are
  normalised with the same statistics (the point of the method: a target computed apart would see the
  other distribution of a' and skew the normalisation).
The actor's loss reads the critics in evaluation mode (running statistics). The actor and temperature
update once every `policy_delay` critic updates. `SACState.critic_params` holds the critics' flax
variables, {"params", "batch_stats"}; `target_critic_params` is None.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import optax

from jaxpursuit.agents import networks
from jaxpursuit.agents.sac import SAC, SACHyper, SACState


class CrossQ(SAC):
    """`SAC`'s interface (init, sample_action, deterministic_action, update, with_lr); `critic_hidden`
    defaults to the actor's widths, `renorm` holds BatchRenorm's momentum, r_max, d_max and warmup, and
    Adam's b1 is `adam_b1` (the method's 0.5) for all three optimisers."""

    def __init__(self, obs_size: int, action_dim: int, hidden: Sequence[int] = (256, 256), lr: float = 1e-3,
                 grad_clip: float | None = None, init_alpha: float = 1.0, critic_hidden: Sequence[int] | None = None,
                 policy_delay: int = 3, adam_b1: float = 0.5, renorm: dict | None = None) -> None:
        super().__init__(obs_size, action_dim, hidden=hidden, lr=lr, grad_clip=grad_clip, init_alpha=init_alpha)
        if not isinstance(policy_delay, int) or isinstance(policy_delay, bool) or policy_delay < 1:
            raise ValueError(f"crossq.policy_delay must be an int >= 1 (got {policy_delay!r})")
        if not 0.0 <= adam_b1 < 1.0:
            raise ValueError(f"crossq.adam_b1 must lie in [0, 1) (got {adam_b1!r})")
        self.critic = networks.RenormTwinCritic(hidden=tuple(critic_hidden or hidden), renorm=dict(renorm or {}))
        chain = [] if grad_clip is None else [optax.clip_by_global_norm(grad_clip)]
        self.opt = optax.chain(*chain, optax.inject_hyperparams(optax.adam)(learning_rate=lr, b1=adam_b1))
        self.policy_delay = policy_delay

    def initial_state(self, actor_params, critic_params) -> SACState:
        """SAC's, without target critics, and the critics' optimiser over their parameters alone (their
        batch statistics are not learnt by gradient)."""
        state = super().initial_state(actor_params, critic_params)
        return state.replace(target_critic_params=None, critic_opt=self.opt.init(critic_params["params"]))

    def critic_loss(self, params, state: SACState, batch: dict, key: jax.Array, hyper: SACHyper):
        """0.5 sum_i mean (Q_i(s, a) - y)^2 with y from the same joint training-mode pass; the aux holds
        the pass's new batch statistics."""
        next_a, next_logp = self.sample_action(state.actor_params, batch["next_obs"], key)
        obs = jnp.concatenate([batch["obs"], batch["next_obs"]])
        act = jnp.concatenate([batch["action"], next_a])
        variables = {"params": params, "batch_stats": state.critic_params["batch_stats"]}
        q_all, updated = self.critic.apply(variables, obs, act, train=True, mutable=["batch_stats"])
        n = batch["obs"].shape[0]
        q, q_next = q_all[:, :n], jnp.min(q_all[:, n:], axis=0)
        alpha = jnp.exp(state.log_alpha)
        target = batch["reward"] + hyper.gamma * (1.0 - batch["terminated"]) * (q_next - alpha * next_logp)
        loss = 0.5 * jnp.sum(jnp.mean((q - jax.lax.stop_gradient(target)) ** 2, axis=-1))
        return loss, ({"critic_loss": loss, "q_mean": jnp.mean(q)}, updated["batch_stats"])

    def update(self, state: SACState, batch: dict, key: jax.Array, hyper: SACHyper) -> tuple[SACState, dict]:
        """One critic step; the actor and temperature step where `updates` is a multiple of policy_delay
        (their reported losses are those of this batch either way). No target update: hyper.tau is unused."""
        k_c, k_a = jax.random.split(key)
        (_, (c_info, stats)), c_grad = jax.value_and_grad(self.critic_loss, has_aux=True)(
            state.critic_params["params"], state, batch, k_c, hyper)
        c_upd, critic_opt = self.opt.update(c_grad, state.critic_opt, state.critic_params["params"])
        critic = {"params": optax.apply_updates(state.critic_params["params"], c_upd), "batch_stats": stats}
        state = state.replace(critic_params=critic, critic_opt=critic_opt)

        def policy_step(s: SACState) -> tuple[SACState, dict]:
            (_, info), a_grad = jax.value_and_grad(self.actor_loss, has_aux=True)(s.actor_params, s, batch, k_a)
            logp = info.pop("logp")
            al_loss, al_grad = jax.value_and_grad(self.alpha_loss)(s.log_alpha, logp, hyper.target_entropy)
            a_upd, actor_opt = self.opt.update(a_grad, s.actor_opt, s.actor_params)
            al_upd, alpha_opt = self.opt.update(al_grad, s.alpha_opt, s.log_alpha)
            s = s.replace(actor_params=optax.apply_updates(s.actor_params, a_upd), actor_opt=actor_opt,
                          log_alpha=optax.apply_updates(s.log_alpha, al_upd), alpha_opt=alpha_opt)
            return s, {**info, "alpha_loss": al_loss}

        def no_step(s: SACState) -> tuple[SACState, dict]:  # the same figures, forward only
            _, info = self.actor_loss(s.actor_params, s, batch, k_a)
            logp = info.pop("logp")
            return s, {**info, "alpha_loss": self.alpha_loss(s.log_alpha, logp, hyper.target_entropy)}

        if self.policy_delay == 1:
            state, a_info = policy_step(state)
        else:
            state, a_info = jax.lax.cond(state.updates % self.policy_delay == 0, policy_step, no_step, state)
        state = state.replace(updates=state.updates + 1)
        return state, {**c_info, **a_info, "alpha": jnp.exp(state.log_alpha)}
