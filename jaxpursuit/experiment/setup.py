"""The experiment: a validated config -> the env, the agent, the stages and the jitted programs a run builds.

No I/O. `Setup.create(cfg)`, the one function below a job that takes the whole typed config, builds the
env (static options), one `Stage` per curriculum stage (traced `EnvParams` and `SACHyper` values, so that
every stage shares the programs), and the agent, and keeps the few values its programs need (no config);
`programs()` gives the three programs of a run, each under its own name so that `CompileCounter` can count
XLA's compilations of each from `jax.monitoring`'s events: `runner_init`, `train_chunk`, `evaluate_policy`.
`experiment.resources.check_resources(cfg)` asks the machine for what the config needs (devices,
processes, memory); training calls it first (before it opens the run directory), while loading a saved
config for evaluation never does; `Setup.mesh` and `config.load(..., join=parallel.initialize)` are the
only other calls that ask.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Collection
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxpursuit import config, metrics
from jaxpursuit.agents.sac import SAC, SACHyper
from jaxpursuit.config import curriculum
from jaxpursuit.config.resolved import Config
from jaxpursuit.config.schema import CrossQConfig, DistConfig, LeagueConfig, SACConfig, TrainConfig
from jaxpursuit.env import PursuitEnv
from jaxpursuit.env.observation import EGOCENTRIC
from jaxpursuit.env.params import EnvParams
from jaxpursuit.experiment import factories, parallel
from jaxpursuit.experiment.compile_counter import PROGRAMS, named
from jaxpursuit.experiment.resources import device_count
from jaxpursuit.loop import league
from jaxpursuit.loop.fused import RunnerState, make_train, over_seeds
from jaxpursuit.loop.league import LeagueParams


@dataclass
class Stage:
    """A curriculum stage (`curriculum.StageSpec`: name, budget, self-play, buffer reset) as the values it
    trains and is evaluated with."""

    spec: curriculum.StageSpec
    env_params: EnvParams  # of the training env (its pool opponent a template: the chunk fills it in)
    eval_params: EnvParams  # of the end-of-stage evaluation (the stage's own unless eval.b_mix or eval.scene; A raw)
    hyper: SACHyper
    league: LeagueParams  # how B is drawn: the stage's b_mix and its frozen copy of A, or the league

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def env_steps(self) -> int:
        return self.spec.env_steps

    @property
    def self_play(self) -> bool:
        return self.spec.self_play

    @property
    def reset_buffer(self) -> bool:
        return self.spec.reset_buffer


@dataclass
class Programs:
    """The pure functions a run jits, over the seed axis (every per-seed array has a leading axis of
    `seeds` entries, also for one seed):

    - init(keys, env_params) -> RunnerState
    - chunk(runner, env_params, league_params, hyper, updates_per_iter) -> (runner, metrics)
    - evaluate(actor_params, opponent, env_params, key) -> per-episode counts (B: the `opponent` actor
      where env_params give the policy weight)
    """

    init: Callable
    chunk: Callable
    evaluate: Callable


@dataclass
class Setup:
    """Everything a run builds from its config before compiling: `env`, whose policy B is one actor (the
    evaluation's), and `train_env`, whose policy B is the league's pool (the training chunk's); and the
    config's values that its programs are built with (it keeps no whole config)."""

    env: PursuitEnv
    train_env: PursuitEnv
    agent: SAC
    stages: list[Stage]
    train: TrainConfig
    dist: DistConfig
    seed: int
    seeds: int
    sweep: dict[str, list]  # sweep.<key> values, one per seed (config.SWEEPABLE keys)
    batch_size: int
    max_snapshots: int  # league.max_snapshots: the pool's static size
    eval_episodes: int

    @classmethod
    def create(cls, cfg: Config) -> Setup:
        agent, env, train_env = learner(tuple(sorted(config.static_env_options(cfg.env).items())), cfg.agent,
                                        cfg.sac, cfg.crossq, cfg.league.max_snapshots)
        sweep = config.sweep_values(cfg.sweep)
        stages = [Stage(spec=s, env_params=factories.make_env_params(cfg.env, train_env, **s.env_overrides),
                        # A's raw policy, whatever env.shield trains with: the filtered one is
                        # `evaluate shield=true`'s, reported beside it
                        eval_params=factories.make_env_params(cfg.env, env, **s.eval_overrides).replace(
                            shield=jnp.float32(0.0)),
                        hyper=swept_hyper(sweep, cfg.seeds, factories.make_hyper(cfg.sac, env, s.target_entropy)),
                        league=league_params(cfg.league, cfg.env.obs_mode, s))
                  for s in cfg.stages]
        return cls(env=env, train_env=train_env, agent=agent, stages=stages, train=cfg.train, dist=cfg.dist,
                   seed=cfg.seed, seeds=cfg.seeds, sweep=sweep, batch_size=cfg.sac.batch_size,
                   max_snapshots=cfg.league.max_snapshots, eval_episodes=cfg.eval.episodes)

    def updates_per_iter(self) -> jax.Array:
        """The chunk's update count: one int32, or one per seed (sweep.train.updates_per_iter)."""
        values = self.sweep.get("train.updates_per_iter")
        return jnp.int32(self.train.updates_per_iter) if values is None else jnp.asarray(values, jnp.int32)

    @functools.cached_property
    def mesh(self) -> Any:
        """The device mesh of train.devices > 1, else None (the plain single-device program)."""
        n = device_count(self.train.devices, self.dist)
        return parallel.make_mesh(n) if n > 1 else None

    def keys(self) -> jax.Array:
        """One PRNG key per seed: seed, seed + 1, ..."""
        data = [jax.random.key_data(jax.random.key(self.seed + i)) for i in range(self.seeds)]
        return jax.random.wrap_key_data(jnp.stack(data))

    def opponent_template(self) -> Any:
        """The opponent slot of a stage without self-play, one copy per seed."""
        template = self.stages[0].eval_params.opponent_params
        return jax.tree.map(lambda x: jnp.broadcast_to(x, (self.seeds, *x.shape)), template)

    @functools.cached_property
    def runner_shapes(self) -> RunnerState:
        """The runner's shapes and dtypes (traced once, no computation)."""
        return jax.eval_shape(self.programs(sharded=False).init, self.keys(), self.stages[0].env_params)

    def programs(self, sharded: bool = True) -> Programs:
        """The run's pure programs; `sharded`: each SAC batch split over `mesh` where there is one."""
        t = self.train
        return built_programs(self.train_env, self.agent, self.env, t.num_envs, t.buffer_size, self.batch_size,
                              t.learning_starts, t.iters_per_chunk, self.max_snapshots,
                              self.mesh if sharded else None, self.seeds, tuple(sorted(self.sweep)),
                              None if "sac.lr" not in self.sweep else tuple(self.sweep["sac.lr"]), self.eval_episodes)

    def evaluator(self, episodes: int) -> Callable:
        """evaluate(actor_params, opponent, env_params, key) -> per-episode counts, per seed (jit it)."""
        return built_evaluator(self.env, self.agent, episodes, self.seeds)

    @property
    def newest_snapshot(self) -> Callable:
        """runner -> the league's newest snapshot of A per seed (a stage's frozen copy: its evaluation's B)."""
        return newest_snapshots

    def stored(self, runner: RunnerState, opponent: Any) -> dict:
        """What a checkpoint holds: the runner (without the buffer unless train.checkpoint_buffer) and
        the current stage's opponent actor."""
        if not self.train.checkpoint_buffer:
            runner = runner.replace(buffer=None)
        return {"runner": runner, "opponent": opponent}


# Runs of one shape in one process (a resume, a sweep's seeds, a notebook's second run, the evaluation of a
# run just trained) share one set of jitted programs, compiled once: the builders below are memoised on
# the values they build from, so that equal configs give the very same function objects, which jax.jit's
# own caches then serve without tracing or compiling again. A few shapes are kept (least recently used
# first out); `forget_programs()` drops them and their compiled executables.
PROGRAMS_KEPT = 4


@functools.lru_cache(maxsize=PROGRAMS_KEPT)
def learner(env_options: tuple[tuple[str, Any], ...], agent_name: str, sac: SACConfig, crossq: CrossQConfig,
            max_snapshots: int) -> tuple[SAC, PursuitEnv, PursuitEnv]:
    """(agent, env, train_env) of the env section's static options (sorted (key, value) pairs), the agent's
    sections and the league's pool size: `env` takes one policy B (the evaluation's), `train_env` the pool."""
    agent = factories.make_agent(agent_name, sac, crossq, factories.make_env_from_options(dict(env_options)))
    # Every run's env can take a policy B, so that any stage sequence shares one compiled chunk; a stage
    # without self-play skips the network (its b_mix gives the policy no weight), so its slot holds zeros of
    # the actor's shapes (from eval_shape: an eager init compiles dozens of tiny ops, seconds at every start
    # of a process).
    shapes = jax.eval_shape(agent.init, jax.random.key(0)).actor_params
    template = jax.tree.map(lambda s: np.zeros(s.shape, s.dtype), shapes)
    env = factories.make_env_from_options(dict(env_options), opponent=(agent.deterministic_action, template))
    return agent, env, league.pool_env(env, agent.deterministic_action, template, max_snapshots)


@functools.lru_cache(maxsize=PROGRAMS_KEPT)
def built_programs(train_env: PursuitEnv, agent: SAC, env: PursuitEnv, num_envs: int, buffer_size: int,
                   batch_size: int, learning_starts: int, iters_per_chunk: int, max_snapshots: int, mesh: Any,
                   seeds: int, swept: tuple[str, ...], lrs: tuple[float, ...] | None, eval_episodes: int) -> Programs:
    """The programs of `Setup.programs`: `swept` names the sweep's keys (their values are traced arguments,
    except the step sizes `lrs` of sweep.sac.lr, which the optimiser states are built with)."""
    init, chunk = make_train(train_env, agent, num_envs=num_envs, buffer_size=buffer_size, batch_size=batch_size,
                             learning_starts=learning_starts, iters_per_chunk=iters_per_chunk,
                             max_snapshots=max_snapshots,
                             shard_batch=None if mesh is None else parallel.batch_constraint(mesh))
    init_seeds = over_seeds(init, seeds, (0, None))
    if lrs is not None:  # each seed its own step size, held in its optimiser states
        plain, steps = init_seeds, jnp.asarray(lrs, jnp.float32)

        def init_seeds(keys, env_params):
            runner = plain(keys, env_params)
            return runner.replace(agent=SAC.with_lr(runner.agent, steps))

    chunk_axes = (0, None, None, 0 if hyper_swept(swept) else None, 0 if "train.updates_per_iter" in swept else None)
    return Programs(init=named(init_seeds, PROGRAMS[0]), chunk=named(over_seeds(chunk, seeds, chunk_axes), PROGRAMS[1]),
                    evaluate=built_evaluator(env, agent, eval_episodes, seeds))


@functools.lru_cache(maxsize=PROGRAMS_KEPT)
def built_evaluator(env: PursuitEnv, agent: SAC, episodes: int, seeds: int) -> Callable:
    """evaluate(actor_params, opponent, env_params, key) -> per-episode counts, per seed, of `Setup.evaluator`."""
    evaluator = metrics.make_evaluator(env, agent.deterministic_action, episodes)

    def one(actor_params, opponent, env_params, key):
        return evaluator(actor_params, env_params.replace(opponent_params=opponent), key)

    return named(over_seeds(one, seeds, (0, 0, None, None)), PROGRAMS[2])


newest_snapshots = jax.jit(jax.vmap(lambda runner: league.newest_actor(runner.league)))


def forget_programs() -> None:
    """Drop the programs kept for runs of the same shape: the next run builds (and compiles) its own."""
    for cached in (learner, built_programs, built_evaluator):
        cached.cache_clear()


HYPER_FIELDS = ("gamma", "tau", "target_entropy")  # SACHyper's, which sweep.sac.<field> may set per seed


def hyper_swept(sweep: Collection[str]) -> bool:
    """Whether `sweep` (config.sweep_values, or its keys) sets any of SACHyper's fields per seed."""
    return any(f"sac.{k}" in sweep for k in HYPER_FIELDS)


def swept_hyper(sweep: dict[str, list], seeds: int, hyper: SACHyper) -> SACHyper:
    """`hyper`, with a leading seed axis on every field where the sweep sets one of them (each seed its
    own swept value, the others repeated); as it is otherwise."""
    if not hyper_swept(sweep):
        return hyper
    return hyper.replace(**{f.name: jnp.asarray(sweep[f"sac.{f.name}"], jnp.float32) if f"sac.{f.name}" in sweep
                            else jnp.full((seeds,), getattr(hyper, f.name), jnp.float32)
                            for f in dataclasses.fields(hyper)})


def league_params(lg: LeagueConfig, obs_mode: str, spec: curriculum.StageSpec) -> LeagueParams:
    """The league values of stage `spec` from the league section (`snapshot_now` is set per chunk by the
    host). The classical controllers read egocentric observations: with env.obs_mode=paper they are left out."""
    readable = set(league.ANCHORS) if obs_mode in EGOCENTRIC else set(league.SCRIPTED)
    return LeagueParams.create(
        mode=league.LEAGUE if spec.league else league.FIXED, rule=lg.rule, power=lg.power,
        newest_share=lg.newest_share, anchor_share=lg.anchor_share, window=lg.window,
        snapshot_every=lg.snapshot_every if spec.league else 0,
        snapshots=lg.max_snapshots if lg.snapshots is None else lg.snapshots,
        base=[float(lg.anchors.get(name, 0.0)) if name in readable else 0.0 for name in league.ANCHORS])
