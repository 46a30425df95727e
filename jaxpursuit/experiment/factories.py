"""What the config's sections build: the env (static options) and its params (traced values) from the env
section, the learner and SAC's traced hyperparameters from the sac and crossq sections. Each error names
its config key."""

from __future__ import annotations

from typing import Any

from jaxpursuit.agents.constrained_sac import ConstrainedSAC
from jaxpursuit.agents.crossq import CrossQ
from jaxpursuit.agents.sac import SAC, SACHyper
from jaxpursuit.config import env_param_values, static_env_options
from jaxpursuit.config.errors import env_error
from jaxpursuit.config.schema import CrossQConfig, EnvConfig, SACConfig
from jaxpursuit.env import PursuitEnv
from jaxpursuit.env.params import EnvParams


def make_env(env_cfg: EnvConfig, opponent: tuple[Any, Any] | None = None, pool_size: int = 1) -> PursuitEnv:
    """The env of the env section; `opponent` = (apply, params template) of the policy opponent, if any (a pool of
    `pool_size` members: the league's)."""
    return make_env_from_options(static_env_options(env_cfg), opponent, pool_size)


def make_env_from_options(options: dict[str, Any], opponent: tuple[Any, Any] | None = None,
                     pool_size: int = 1) -> PursuitEnv:
    """`make_env` of the env section's static options (`config.static_env_options`)."""
    apply, template = opponent if opponent is not None else (None, None)
    try:
        return PursuitEnv(**options, opponent_apply=apply, opponent_params=template, pool_size=pool_size)
    except ValueError as e:
        raise env_error(e) from None


def make_env_params(env_cfg: EnvConfig, env: PursuitEnv, **overrides: Any) -> EnvParams:
    """The env section's values with `overrides` (e.g. a stage's), validated."""
    try:
        return env.make_params(**{**env_param_values(env_cfg), **overrides})
    except ValueError as e:
        raise env_error(e) from None


def make_agent(agent: str, s: SACConfig, q: CrossQConfig, env: PursuitEnv) -> SAC:
    """The learner `agent` names (a CrossQ is a SAC: the same actor, interface and state); SAC with a
    sac.cost_budget is constrained SAC."""
    if agent == "crossq":
        return CrossQ(env.obs_size, env.action_size, hidden=tuple(s.hidden), lr=s.lr, grad_clip=s.grad_clip,
                      init_alpha=s.init_alpha,
                      critic_hidden=None if q.critic_hidden is None else tuple(q.critic_hidden),
                      policy_delay=q.policy_delay, adam_b1=q.adam_b1,
                      renorm={"momentum": q.momentum, "r_max": q.r_max, "d_max": q.d_max, "warmup": q.warmup})
    if s.cost_budget is not None:
        return ConstrainedSAC(env.obs_size, env.action_size, hidden=tuple(s.hidden), lr=s.lr, grad_clip=s.grad_clip,
                              init_alpha=s.init_alpha, target_policy=s.target_policy, init_lagrange=s.init_lagrange)
    return SAC(env.obs_size, env.action_size, hidden=tuple(s.hidden), lr=s.lr, grad_clip=s.grad_clip,
               init_alpha=s.init_alpha, target_policy=s.target_policy)


def make_hyper(s: SACConfig, env: PursuitEnv, stage_target_entropy: float | None = None) -> SACHyper:
    """SAC's traced values; the target entropy is the stage's, else sac.target_entropy, else -|A|."""
    target_entropy = stage_target_entropy if stage_target_entropy is not None else s.target_entropy
    if target_entropy is None:
        target_entropy = -float(env.action_size)
    return SACHyper.create(gamma=s.gamma, tau=s.tau, target_entropy=target_entropy,
                           cost_budget=0.0 if s.cost_budget is None else s.cost_budget, lagrange_lr=s.lagrange_lr)
