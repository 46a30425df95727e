"""The fused training loop: env steps and SAC updates inside one jitted `lax.scan`, no host round-trip.

`make_train(env, agent, ...)` returns `(init, train_chunk)`: `init(key, env_params)` builds the runner
state (agent, replay buffer, batched envs, the opponent league, RNG, counters) and `train_chunk(runner,
env_params, league_params, hyper, updates_per_iter)` runs `iters_per_chunk` iterations - act in every
env, `env.step_transition` with auto-reset, add the batch to the buffer, then `updates_per_iter` SAC
updates - and returns the new runner state and metrics reduced on device. B is drawn per episode from
the league (`jaxpursuit.loop.league`): the chunk sets the env's b_mix, b_pool and pool from the league's
weights as it starts (and takes the stage's snapshot of A first where `league_params` asks), counts
every finished episode against its member, and at its end takes a league stage's periodic snapshot
and recomputes the weights. `updates_per_iter` and every value in `env_params`, `league_params` and
`hyper` are traced, so changing them (a new stage, a new replay ratio) never recompiles.
"""

from __future__ import annotations

from collections.abc import Callable

import chex
import jax
import jax.numpy as jnp
from flax import struct

from jaxpursuit.agents import replay
from jaxpursuit.agents.sac import SAC, SACHyper, SACState, check_hyper
from jaxpursuit.env import PursuitEnv
from jaxpursuit.env.params import B_POLICY, EnvParams
from jaxpursuit.loop import league
from jaxpursuit.loop.league import LeagueParams, LeagueState


def nonfinite(tree: object) -> jax.Array:
    """int32 count of the NaN and inf entries of `tree`'s floating-point leaves (integer and bool leaves,
    such as Adam's step count or `terminated`, cannot hold one)."""
    counts = [jnp.sum(~jnp.isfinite(x), dtype=jnp.int32) for x in jax.tree.leaves(tree)
              if jnp.issubdtype(jnp.result_type(x), jnp.inexact)]
    return sum(counts, jnp.zeros((), jnp.int32))


@struct.dataclass
class RunnerState:
    agent: SACState
    buffer: replay.ReplayState
    env_state: object  # batched EnvState
    obs: jax.Array  # (num_envs, obs_size)
    key: jax.Array
    env_steps: jax.Array  # int32 total env steps (num_envs per iteration)
    ep_return: jax.Array  # (num_envs,) return of the running episodes
    ep_length: jax.Array  # (num_envs,) int32
    ep_advantage_steps: jax.Array  # (num_envs,) int32 steps of the running episodes with I1_A > I1_B
    ep_advantage: jax.Array  # (num_envs,) their cumulative advantage, eq (32)
    league: LeagueState


def member_index(opponent: object) -> jax.Array:
    """The league member (index into `league.member_names`) of each env's episode."""
    return jnp.where(opponent.kind == B_POLICY, len(league.SCRIPTED) + opponent.member, opponent.kind)


def make_train(env: PursuitEnv, agent: SAC, num_envs: int, buffer_size: int, batch_size: int,
               learning_starts: int, iters_per_chunk: int, max_snapshots: int = 1,
               shard_batch: Callable | None = None) -> tuple[Callable, Callable]:
    """`env` must be a pool env of `league.pool_size(max_snapshots)` members whose opponent is
    `league.make_act`; `shard_batch`, if given, is applied to each sampled batch (`parallel.batch_constraint`)."""
    for name, v in (("num_envs", num_envs), ("buffer_size", buffer_size), ("iters_per_chunk", iters_per_chunk)):
        if not isinstance(v, int) or v < 1:
            raise ValueError(f"train.{name} must be a positive int, got {v!r}")
    check_hyper(batch_size=batch_size)
    if batch_size > buffer_size:
        raise ValueError(f"sac.batch_size ({batch_size}) must not exceed train.buffer_size ({buffer_size})")
    if num_envs > buffer_size:
        raise ValueError(f"train.num_envs ({num_envs}) must not exceed train.buffer_size ({buffer_size})")
    if env.pool_size != league.pool_size(max_snapshots):
        raise ValueError(f"make_train: the env's pool_size ({env.pool_size}) must be league.pool_size("
                         f"{max_snapshots}) = {league.pool_size(max_snapshots)}")
    vreset = jax.vmap(env.reset, in_axes=(0, None))
    vstep = jax.vmap(env.step_transition, in_axes=(0, 0, 0, None))

    def init(key: jax.Array, env_params: EnvParams) -> RunnerState:
        k_agent, k_env, key = jax.random.split(key, 3)
        obs, env_state = vreset(jax.random.split(k_env, num_envs), env_params)
        example = {"obs": obs[0], "action": jnp.zeros(env.action_size), "reward": jnp.zeros(()),
                   "next_obs": obs[0], "terminated": jnp.zeros(()), **agent.transition_extras(jnp.zeros((), bool))}
        agent_state = agent.init(k_agent)
        return RunnerState(agent=agent_state, buffer=replay.init(example, buffer_size), env_state=env_state,
                           obs=obs, key=key, env_steps=jnp.zeros((), jnp.int32),
                           ep_return=jnp.zeros(num_envs), ep_length=jnp.zeros(num_envs, jnp.int32),
                           ep_advantage_steps=jnp.zeros(num_envs, jnp.int32), ep_advantage=jnp.zeros(num_envs),
                           league=league.init(agent_state.actor_params, max_snapshots))

    def iteration(runner: RunnerState, env_params: EnvParams, lp: LeagueParams, hyper: SACHyper,
                  updates_per_iter: jax.Array):
        key, k_act, k_rand, k_env, k_upd = jax.random.split(runner.key, 5)
        policy_action, _ = agent.sample_action(runner.agent.actor_params, runner.obs, k_act)
        random_action = jax.random.uniform(k_rand, policy_action.shape, minval=-1.0, maxval=1.0)
        action = jnp.where(runner.env_steps < learning_starts, random_action, policy_action)
        obs, env_state, reward, done, info, final_obs = vstep(jax.random.split(k_env, num_envs), runner.env_state,
                                                              action, env_params)
        # shape contracts, checked once at trace time (no cost in the compiled chunk)
        chex.assert_shape([action], (num_envs, env.action_size))
        chex.assert_shape([obs, final_obs, runner.obs], (num_envs, env.obs_size))
        chex.assert_shape([reward, done, info["terminated"]], (num_envs,))
        transition = {"obs": runner.obs, "action": action, "reward": reward, "next_obs": final_obs,
                      "terminated": info["terminated"], **agent.transition_extras(info["collision_A"])}
        buffer = replay.add(runner.buffer, transition)
        env_steps = runner.env_steps + num_envs
        ready = (env_steps >= learning_starts) & (buffer.size >= batch_size)
        n_updates = jnp.where(ready, updates_per_iter, 0)

        def update(i, carry):
            state, totals = carry
            k_s, k_u = jax.random.split(jax.random.fold_in(k_upd, i))
            batch = replay.sample(buffer, k_s, batch_size)
            state, m = agent.update(state, batch if shard_batch is None else shard_batch(batch), k_u, hyper)
            return state, jax.tree.map(jnp.add, totals, m)

        zeros = {k: jnp.zeros(()) for k in agent.update_metrics}
        agent_state, sums = jax.lax.fori_loop(0, n_updates, update, (runner.agent, zeros))
        agent_state = agent.record_episodes(agent_state, jnp.sum(done), jnp.sum(info["collision_A"]), hyper, ready)
        delta = info["I1_A"] - info["I1_B"]  # eq (30)
        ep_return = runner.ep_return + reward
        ep_length = runner.ep_length + 1
        ep_adv_steps = runner.ep_advantage_steps + (delta > 0)
        ep_adv = runner.ep_advantage + delta
        # the episode's member: from the state it started this step in (the returned state is reset)
        won = (ep_adv > 0) & ~info["collision_A"]  # a collision ends the episode: this step's flag is the episode's
        lost = (ep_adv < 0) & ~info["collision_B"]
        league_state = league.record_episodes(runner.league, lp, done, member_index(runner.env_state.opponent),
                                              won, lost)

        def finished(x):
            return jnp.sum(jnp.where(done, x, 0))

        stats = {
            "finished": jnp.sum(done), "finished_return": finished(ep_return), "finished_length": finished(ep_length),
            "finished_p1": finished(ep_adv_steps / ep_length), "finished_P1": finished(ep_adv > 0),
            "finished_win": finished(won),
            "collisions_A": jnp.sum(info["collision_A"]), "collisions_B": jnp.sum(info["collision_B"]),
            "interventions_A": jnp.sum(info["shield_A"]), "interventions_B": jnp.sum(info["shield_B"]),
            "updates": n_updates, **sums,
            # every transition is checked as it enters the buffer: a NaN that a reset wipes from the
            # envs before the chunk ends would still be in the buffer, sampled by every later update
            "nonfinite_obs": nonfinite(transition),
        }

        def restart(x):
            return jnp.where(done, jnp.zeros_like(x), x)

        runner = runner.replace(agent=agent_state, buffer=buffer, env_state=env_state, obs=obs, key=key,
                                env_steps=env_steps, ep_return=restart(ep_return), ep_length=restart(ep_length),
                                ep_advantage_steps=restart(ep_adv_steps), ep_advantage=restart(ep_adv),
                                league=league_state)
        return runner, stats

    def snapshot(state: LeagueState, lp: LeagueParams, runner: RunnerState, when: jax.Array) -> LeagueState:
        return jax.lax.cond(when, lambda s: league.add_snapshot(s, lp, runner.agent.actor_params, runner.env_steps),
                            lambda s: s, state)

    def train_chunk(runner: RunnerState, env_params: EnvParams, lp: LeagueParams, hyper: SACHyper,
                    updates_per_iter: jax.Array):
        stage_b_mix = env_params.b_mix
        state = snapshot(runner.league, lp, runner, lp.snapshot_now)
        state = state.replace(next_snapshot=jnp.where(lp.snapshot_now, runner.env_steps + lp.snapshot_every,
                                                      state.next_snapshot))
        state = state.replace(weights=league.current_weights(state, lp, stage_b_mix))
        b_mix, b_pool = league.pool_weights(state.weights)
        env_params = env_params.replace(b_mix=b_mix, b_pool=b_pool,
                                        opponent_params=league.pool_params(env, env_params, state, b_pool))
        runner = runner.replace(league=state)
        runner, stats = jax.lax.scan(lambda r, _: iteration(r, env_params, lp, hyper, updates_per_iter), runner,
                                     None, length=iters_per_chunk)
        state = runner.league
        due = (lp.mode == league.LEAGUE) & (lp.snapshot_every > 0) & (runner.env_steps >= state.next_snapshot)
        state = snapshot(state, lp, runner, due)
        state = state.replace(next_snapshot=jnp.where(due, state.next_snapshot + lp.snapshot_every,
                                                      state.next_snapshot))
        runner = runner.replace(league=state.replace(weights=league.current_weights(state, lp, stage_b_mix)))
        total = jax.tree.map(jnp.sum, stats)
        n_up = jnp.maximum(total["updates"], 1)
        finished = jnp.maximum(total["finished"], 1)
        metrics = {
            "env_steps": runner.env_steps, "updates": total["updates"], "episodes": total["finished"],
            "mean_return": total["finished_return"] / finished,
            "mean_length": total["finished_length"] / finished,
            "collisions_A": total["collisions_A"], "collisions_B": total["collisions_B"],
            # the safety filter's replaced controls (env.shield, env.shield_b), over the chunk's env steps
            "interventions_A": total["interventions_A"], "interventions_B": total["interventions_B"],
            "time_ratio_A": total["finished_p1"] / finished,  # p1 (31) of the episodes finished in the chunk
            "episode_ratio_A": total["finished_P1"] / finished,  # P1 (33)
            "win_rate_A": total["finished_win"] / finished,  # P1's rule, and A did not crash
            **league.metrics(runner.league),
            **{k: total[k] / n_up for k in agent.update_metrics},
            **({} if runner.agent.lagrange is None else {"lagrange": runner.agent.lagrange}),
            # For the host's watchdog, which stops before a checkpoint keeps a NaN: a loss's mean turns NaN
            # by itself, a value that no loss has read yet may not. `nonfinite_params` covers the whole
            # agent state a checkpoint saves (target critics and actor, Adam's moments, log alpha);
            # `nonfinite_obs` every entry the chunk added to the buffer, and the obs the next chunk starts from.
            "nonfinite_params": nonfinite(runner.agent),
            "nonfinite_obs": total["nonfinite_obs"] + nonfinite(runner.obs),
        }
        return runner, metrics

    return init, train_chunk


def over_seeds(fn: Callable, num_seeds: int, in_axes: tuple[int | None, ...]) -> Callable:
    """`fn` over a leading seed axis of the arguments whose in_axes entry is 0 (None: shared by all
    seeds), as PureJaxRL trains many seeds: `jax.vmap` for several; for one seed the axis is dropped
    and put back, so that a single seed runs exactly the unbatched program."""
    if num_seeds > 1:
        return jax.vmap(fn, in_axes=in_axes)

    def one(*args):
        args = [a if ax is None else jax.tree.map(lambda x: x[0], a) for a, ax in zip(args, in_axes, strict=True)]
        return jax.tree.map(lambda x: x[None], fn(*args))

    return one
