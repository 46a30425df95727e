"""Run configuration: the schema, loading `configs/*.yaml` with `key=value` overrides, and validation.

OmegaConf merges the YAML defaults and the command line into a typed schema, so an unknown key or a
value of the wrong type stops with an error naming the key. `load` then checks the values that no
type can express (positive sizes, batch <= capacity, the env's physics via `EnvParams` validation)
and raises `ConfigError` naming the key - all on the host, before anything compiles.

`env.<field>` covers both the env's static options (shapes, modes: `PursuitEnv` arguments) and every
`EnvParams` field (traced values); `static_env_options` and `env_param_values` split them again.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import MISSING, DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from jaxpursuit import curriculum, league, parallel
from jaxpursuit.agents.crossq import CrossQ
from jaxpursuit.agents.sac import SAC, SACHyper, check_hyper
from jaxpursuit.env import PursuitEnv
from jaxpursuit.env import params as params_lib
from jaxpursuit.env.params import EnvParams

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"
AGENTS = ("sac", "crossq")  # agent=<name>: SAC (agents/sac.py) or CrossQ (agents/crossq.py), same actor and loop
# The keys a sweep may give each seed its own value of: traced in the chunk (the optimisers' step size,
# SACHyper, the update count), so one program serves them all. Shapes (sac.hidden, sac.batch_size,
# train.num_envs) and the env's values (shared by every seed's envs and evaluation) are not among them.
SWEEPABLE = ("sac.lr", "sac.gamma", "sac.tau", "sac.target_entropy", "train.updates_per_iter")


class ConfigError(ValueError):
    """A bad configuration value; the message starts with the offending key."""


@dataclass
class RunConfig:
    name: str | None = MISSING
    dir: str = MISSING


@dataclass
class TrainConfig:
    num_envs: int = MISSING
    total_env_steps: int | None = MISSING
    updates_per_iter: int = MISSING
    learning_starts: int = MISSING
    buffer_size: int = MISSING
    iters_per_chunk: int = MISSING
    checkpoint_every: int = MISSING
    checkpoint_buffer: bool = MISSING
    keep_checkpoints: int = MISSING
    devices: Any = 1  # "auto" or a count of local devices; a default, so that older run configs load
    debug_nans: bool = False  # jax_debug_nans: find where a NaN arises (slow); a default, as above
    # where metrics go besides metrics.jsonl (jaxpursuit/runs/loggers.py); defaults, as above
    log: list[str] = field(default_factory=lambda: ["jsonl"])
    wandb_mode: str = "auto"
    wandb_project: str = "jaxpursuit"


@dataclass
class DistConfig:  # every key has a default, so that older run configs load
    coordinator: str | None = None  # "host:port" of process 0
    num_processes: Any = 1  # processes (hosts) taking part; "auto": JAX detects the cluster (SLURM, Open MPI, ...)
    process_id: int | None = None  # this process's rank, 0 .. num_processes - 1


@dataclass
class SACConfig:
    batch_size: int = MISSING
    hidden: list[int] = MISSING
    lr: float = MISSING
    lr_per_seed: list[float] | None = None  # with seeds=K: seed i's own step size (a default: older configs load)
    gamma: float = MISSING
    tau: float = MISSING
    target_entropy: float | None = MISSING
    init_alpha: float = MISSING
    grad_clip: float | None = MISSING
    target_policy: bool = MISSING


@dataclass
class CrossQConfig:  # every key has a default, so that older run configs load
    critic_hidden: list[int] | None = None  # the critics' widths; None = sac.hidden
    policy_delay: int = 3  # critic updates per actor (and temperature) update
    adam_b1: float = 0.5  # Adam's first-moment decay for every optimiser
    momentum: float = 0.99  # of the running statistics
    r_max: float = 3.0  # bounds of batch renormalisation's corrections r and d
    d_max: float = 5.0
    warmup: int = 10_000  # updates of plain batch norm (r = 1, d = 0) before the corrections apply


@dataclass
class StageConfig:
    b_mix: list[float] = MISSING
    n_obstacles: list[int] = MISSING
    obstacle_size: list[float] = MISSING
    start_size: float = MISSING
    env_steps: int = MISSING
    target_entropy: float | None = None
    collision_penalty: float | None = None  # the stage's own; None = env.collision_penalty
    reset_buffer: bool | None = None  # the stage's own; None = curriculum.reset_buffer
    env: dict[str, Any] = field(default_factory=dict)  # the stage's own env.* values (traced fields only)
    league: bool = False  # B drawn from the opponent league (PFSP) instead of b_mix (a default: older configs load)
    until: list[str] | None = None  # criteria ("A.episode_ratio >= 0.95") that end the stage early when all met
    check_every: int | None = None  # env steps between the until checks; None = 5% of the stage's budget


@dataclass
class CurriculumConfig:
    progressive: bool = MISSING
    init_from: str | None = MISSING
    stage_env_steps: int | None = MISSING
    reset_buffer: bool = MISSING
    stages: dict[str, StageConfig] = MISSING


@dataclass
class EvalConfig:
    episodes: int = MISSING
    seed: int = MISSING
    b_mix: list[float] | None = MISSING
    scene: str | None = MISSING
    table4: str | None = None  # the stage whose final actor plays B in the end-of-run Table 4 comparison


def _anchor_defaults() -> dict[str, float]:
    return {"straight": 0.0, "circle": 0.0, "random": 1.0, "pure_pursuit": 1.0, "proportional_navigation": 1.0,
            "evasive": 1.0}


@dataclass
class LeagueConfig:  # every key has a default, so that older run configs load
    max_snapshots: int = 8  # static: snapshot slots of A's actor in the pool
    snapshots: int | None = None  # slots in use (<= max_snapshots); null = all
    snapshot_every: int = 200000  # env steps between snapshots in a league stage (at least one chunk)
    rule: str = "hard"  # PFSP priority: "hard" (1 - w)^power, "variance" w (1 - w), "uniform"
    power: float = 2.0
    newest_share: float = 0.2  # of the draws, to the newest snapshot
    anchor_share: float = 0.3  # of the draws, to the anchors (scripted kinds and controllers) by priority
    window: float = 200.0  # episodes against a member over which its outcome counts decay (by 1 - 1/window each)
    anchors: dict[str, float] = field(default_factory=_anchor_defaults)  # base weight per anchor; 0 = left out


_STATIC_TYPES = {"max_obstacles": int, "n_rays": int, "max_steps": int, "obs_mode": str, "near_obstacles": int}
# Static options added after runs were saved, with the value a saved config without them loads with.
_LATER_STATIC = {"near_obstacles": 0}


def _param_type(name: str) -> Any:
    if name in params_lib.VECTOR_FIELDS:
        return list[float]
    return int if name in params_lib.INT_FIELDS else float


# The fields added after runs were saved: a saved config without them loads with the default (the
# paper's reward, which those runs trained with).
_LATER_PARAMS = ("k_rel", "stall_cost", "stall_speed", "capture_time", "capture_reward")

# One schema field per static option and per EnvParams field; values come from configs/env.yaml.
EnvConfig = dataclasses.make_dataclass(
    "EnvConfig",
    [(n, t, field(default=_LATER_STATIC.get(n, MISSING))) for n, t in _STATIC_TYPES.items()]
    + [(n, _param_type(n), field(default=params_lib.DEFAULTS[n] if n in _LATER_PARAMS else MISSING))
       for n in params_lib.DEFAULTS],
)


@dataclass
class Config:
    stage: str = MISSING
    agent: str = "sac"  # the learner (AGENTS); a default, so that older run configs load
    seed: int = MISSING
    seeds: int = MISSING
    resume: bool = MISSING
    run: RunConfig = field(default_factory=RunConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    league: LeagueConfig = field(default_factory=LeagueConfig)
    sac: SACConfig = field(default_factory=SACConfig)
    crossq: CrossQConfig = field(default_factory=CrossQConfig)
    # per-seed values of traced learner keys: sweep.<key>=[v_0, ..., v_{seeds-1}] (SWEEPABLE); a default,
    # so that older run configs load
    sweep: dict[str, Any] = field(default_factory=dict)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    env: Any = field(default_factory=EnvConfig)
    dist: DistConfig = field(default_factory=DistConfig)


def _defaults(config_dir: Path) -> DictConfig:
    env_yaml = OmegaConf.load(config_dir / "env.yaml")
    return OmegaConf.merge(
        OmegaConf.load(config_dir / "train.yaml"),
        {"sac": OmegaConf.load(config_dir / "sac.yaml")},
        {"crossq": OmegaConf.load(config_dir / "crossq.yaml")},
        {"curriculum": OmegaConf.load(config_dir / "curriculum.yaml")},
        {"env": OmegaConf.merge(env_yaml.static, env_yaml.params)},
    )


# `1e5` or `3.0e+5` for an integer key: YAML reads a float, which an int field refuses.
_INTEGRAL_FLOAT = re.compile(r"^[+]?\d+(\.0*)?[eE][+]?\d+$")


def _normalise(arg: str) -> str:
    if "=" not in arg:
        raise ConfigError(f"{arg!r}: overrides are key=value (e.g. train.num_envs=64)")
    key, value = arg.split("=", 1)
    if key == "curriculum":  # the spelling of the baseline; `curriculum` is otherwise a config group
        if value != "none":
            raise ConfigError(f"curriculum: only curriculum=none (the non-progressive baseline) is a value; set "
                              f"its keys as curriculum.<key>=..., got {value!r}")
        return "curriculum.progressive=false"
    if _INTEGRAL_FLOAT.match(value) and float(value) == int(float(value)):
        value = str(int(float(value)))
    return f"{key}={value}"


def _omegaconf_error(e: OmegaConfBaseException) -> ConfigError:
    key = getattr(e, "full_key", None) or "config"
    msg = str(e).split("\n")[0]
    return ConfigError(f"{key}: {msg}")


def load(overrides: Sequence[str] = (), base: DictConfig | dict | None = None,
         config_dir: Path = CONFIG_DIR, join: bool = False) -> DictConfig:
    """The defaults (or `base`, e.g. a run's saved config.yaml) with `key=value` overrides, validated.
    Loading asks nothing of the machine, except with `join`: a config that trains over several processes
    (dist.*) then joins them first, since JAX must join before its first computation and validation
    computes (the training CLI loads with join=True; evaluating or exporting such a run never joins)."""
    schema = OmegaConf.structured(Config)
    try:
        cfg = OmegaConf.merge(schema, _defaults(config_dir) if base is None else base)
        for arg in overrides:  # one at a time, so that an error that knows no key is put on its own override
            try:
                cfg = OmegaConf.merge(cfg, OmegaConf.from_dotlist([_normalise(arg)]))
            except (OmegaConfBaseException, ConfigError):
                raise
            except (TypeError, ValueError) as e:  # e.g. a mapping given for a list: OmegaConf names no key
                raise ConfigError(f"{arg.split('=', 1)[0]}: cannot take {arg.split('=', 1)[1]!r} ({e})") from None
        missing = sorted(OmegaConf.missing_keys(cfg))
    except OmegaConfBaseException as e:
        raise _omegaconf_error(e) from None
    if missing:
        raise ConfigError(f"{missing[0]}: no value given (missing keys: {missing})")
    if cfg.run.name is None:
        flat = "" if cfg.curriculum.progressive else "-baseline"
        seeds = f"seed{cfg.seed}" if cfg.seeds == 1 else f"seeds{cfg.seed}-{cfg.seed + cfg.seeds - 1}"
        cfg.run.name = f"stage{cfg.stage}{flat}-{seeds}"
    if join:
        _validate_dist(cfg.dist)
        parallel.initialize(cfg.dist)
    validate(cfg)
    return cfg


def need(cond: bool, key: str, what: str, value: Any) -> None:
    """Raise ConfigError "<key> <what> (got <value>)" unless `cond`."""
    if not cond:
        raise ConfigError(f"{key} {what} (got {value!r})")


def validate(cfg: DictConfig) -> None:
    """Value checks beyond the types: each failure raises ConfigError naming the key."""
    try:
        stages = curriculum.specs(cfg)
        previous = curriculum.previous_stage(cfg)
    except curriculum.CurriculumError as e:
        raise ConfigError(str(e)) from None
    need(previous is None or cfg.curriculum.init_from is not None, "curriculum.init_from",
          f"is needed: stage {stages[0].name} continues from the end of stage {previous}; pass "
          f"curriculum.init_from=<the run directory that trained {previous}>", cfg.curriculum.init_from)
    need(previous is not None or cfg.curriculum.init_from is None, "curriculum.init_from",
          "applies only to a run that starts after the curriculum's first stage", cfg.curriculum.init_from)
    need(bool(cfg.run.name) and "/" not in cfg.run.name and cfg.run.name not in (".", ".."), "run.name",
          "must be a plain directory name", cfg.run.name)
    need(cfg.seeds >= 1, "seeds", "must be >= 1 (how many seeds train side by side)", cfg.seeds)
    # A PRNG key holds 32 bits of the seed: beyond them two seeds would give the same key.
    need(0 <= cfg.seed <= 2**32 - cfg.seeds, "seed", f"must lie in [0, 2**32 - seeds] = [0, {2**32 - cfg.seeds}]",
          cfg.seed)
    need(0 <= cfg.eval.seed < 2**32, "eval.seed", "must lie in [0, 2**32)", cfg.eval.seed)
    _validate_dist(cfg.dist)
    t = cfg.train
    for k in ("num_envs", "updates_per_iter", "buffer_size", "iters_per_chunk", "checkpoint_every",
              "keep_checkpoints"):
        need(t[k] >= 1, f"train.{k}", "must be >= 1", t[k])
    need(t.total_env_steps is None or t.total_env_steps >= 1, "train.total_env_steps", "must be >= 1 or null",
          t.total_env_steps)
    need(t.total_env_steps is None or len(stages) == 1, "train.total_env_steps",
          "sets the budget of a single-stage run; for several stages use curriculum.stage_env_steps",
          t.total_env_steps)
    total = sum(s.env_steps for s in stages)
    need(t.learning_starts >= 0, "train.learning_starts", "must be >= 0", t.learning_starts)
    need(t.learning_starts <= total, "train.learning_starts",
          f"must not exceed the run's budget of {total} env steps", t.learning_starts)
    need(t.num_envs <= t.buffer_size, "train.num_envs", f"must not exceed train.buffer_size={t.buffer_size}",
          t.num_envs)
    need(t.buffer_size < 2**31, "train.buffer_size", "must be < 2**31 (int32 ring-buffer indices)", t.buffer_size)
    budget = sum(stage_chunks(s.env_steps, t) * t.num_envs * t.iters_per_chunk for s in stages)
    budget_key = ("train.total_env_steps" if t.total_env_steps is not None else "curriculum.stage_env_steps"
                  if cfg.curriculum.stage_env_steps is not None else "curriculum.stages.<name>.env_steps")
    need(budget < 2**31 and budget // t.num_envs * t.updates_per_iter < 2**31, budget_key,
          f"gives a run of {budget} env steps ({budget // t.num_envs * t.updates_per_iter} updates); the int32 "
          "step and update counters hold < 2**31", budget)
    need(cfg.agent in AGENTS, "agent", f"is not a known agent; known: {', '.join(AGENTS)}", cfg.agent)
    q = cfg.crossq
    need(q.critic_hidden is None or (len(q.critic_hidden) >= 1 and all(h >= 1 for h in q.critic_hidden)),
         "crossq.critic_hidden", "must be null or a non-empty list of positive widths",
         None if q.critic_hidden is None else list(q.critic_hidden))
    need(q.policy_delay >= 1, "crossq.policy_delay", "must be >= 1", q.policy_delay)
    need(0 <= q.adam_b1 < 1, "crossq.adam_b1", "must lie in [0, 1)", q.adam_b1)
    need(0 <= q.momentum < 1, "crossq.momentum", "must lie in [0, 1)", q.momentum)
    need(q.r_max >= 1, "crossq.r_max", "must be >= 1", q.r_max)
    need(q.d_max >= 0, "crossq.d_max", "must be >= 0", q.d_max)
    need(q.warmup >= 0, "crossq.warmup", "must be >= 0", q.warmup)
    s = cfg.sac
    devices = t.devices
    need(devices == "auto" or (isinstance(devices, int) and not isinstance(devices, bool) and devices >= 1),
         "train.devices", "must be 'auto' or a whole number >= 1 (the machine's count is checked when training "
         "starts)", devices)
    try:  # SAC's own bounds, one definition (agents.sac.HYPER_BOUNDS)
        check_hyper(batch_size=s.batch_size, hidden=list(s.hidden), lr=s.lr, gamma=s.gamma, tau=s.tau,
                    init_alpha=s.init_alpha, grad_clip=s.grad_clip)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    need(s.batch_size <= t.buffer_size, "sac.batch_size", f"must not exceed train.buffer_size={t.buffer_size}",
         s.batch_size)
    _validate_sweep(cfg, stages)
    need(s.lr_per_seed is None or (len(s.lr_per_seed) == cfg.seeds and all(v > 0 for v in s.lr_per_seed)),
         "sac.lr_per_seed", f"must be null or a list of seeds={cfg.seeds} positive step sizes, one per seed",
         None if s.lr_per_seed is None else list(s.lr_per_seed))
    need(cfg.eval.episodes >= 1, "eval.episodes", "must be >= 1", cfg.eval.episodes)
    need(cfg.eval.table4 is None or cfg.eval.table4 in curriculum.names(cfg), "eval.table4",
         f"must be null or a stage of the curriculum {curriculum.names(cfg)}", cfg.eval.table4)
    _validate_league(cfg, stages)
    for stage in stages:
        need(stage.check_every is None or stage.check_every >= t.num_envs * t.iters_per_chunk,
             f"curriculum.stages.{stage.name}.check_every",
             f"must be null or at least one chunk (train.num_envs * train.iters_per_chunk = "
             f"{t.num_envs * t.iters_per_chunk} env steps)", stage.check_every)
    for name in curriculum.STAGE_FIELDS:
        given, default = OmegaConf.to_container(cfg.env)[name], params_lib.DEFAULTS[name]
        need(list(given) == list(default) if isinstance(given, list) else given == default, f"env.{name}",
              "is set per stage: change curriculum.stages.<name>.{b_mix, n_obstacles, obstacle_size, start_size} "
              "instead", given)
    env = make_env(cfg, opponent=(lambda p, obs: obs[..., :2], {}))  # a stand-in: only its presence counts
    for stage in stages:  # those this run trains (a resume cannot change `stage`)
        try:
            make_env_params(cfg, env, **stage.env_overrides)
        except ConfigError as e:
            raise ConfigError(f"curriculum.stages.{stage.name}: {e}") from None
        try:
            make_env_params(cfg, env, **stage.eval_overrides)
        except ConfigError as e:
            raise ConfigError(f"eval.b_mix / eval.scene: {e}") from None


def _validate_league(cfg: DictConfig, stages: list[curriculum.StageSpec]) -> None:
    lg, t = cfg.league, cfg.train
    need(lg.max_snapshots >= 1, "league.max_snapshots", "must be >= 1 (snapshot slots of the pool)",
         lg.max_snapshots)
    need(lg.max_snapshots <= 64, "league.max_snapshots", "must be <= 64 (each slot is an actor kept on device)",
         lg.max_snapshots)
    need(lg.snapshots is None or 1 <= lg.snapshots <= lg.max_snapshots, "league.snapshots",
         f"must be null or from 1 to league.max_snapshots={lg.max_snapshots}", lg.snapshots)
    need(lg.rule in league.RULES, "league.rule", f"must be one of {list(league.RULES)}", lg.rule)
    need(lg.power >= 0, "league.power", "must be >= 0", lg.power)
    for key in ("newest_share", "anchor_share"):
        need(0 <= lg[key] <= 1, f"league.{key}", "must lie in [0, 1]", lg[key])
    need(lg.newest_share + lg.anchor_share <= 1, "league.anchor_share",
         f"plus league.newest_share={lg.newest_share} must not exceed 1", lg.anchor_share)
    need(lg.window >= 1, "league.window", "must be >= 1 (episodes)", lg.window)
    for name, w in lg.anchors.items():
        need(name in league.ANCHORS, f"league.anchors.{name}", f"is no member of the pool; the anchors are "
             f"{list(league.ANCHORS)}", w)
        need(isinstance(w, (int, float)) and not isinstance(w, bool) and w >= 0 and w < float("inf"),
             f"league.anchors.{name}", "must be a finite weight >= 0", w)
    leagues = [s.name for s in stages if s.league]
    if not leagues:
        return
    need(lg.anchor_share == 0 or sum(lg.anchors.values()) > 0, "league.anchors",
         f"are all 0 but league.anchor_share={lg.anchor_share} gives them a share of the draws",
         dict(lg.anchors))
    chunk = t.num_envs * t.iters_per_chunk
    need(lg.snapshot_every >= chunk, "league.snapshot_every", f"must be at least one chunk (train.num_envs x "
         f"train.iters_per_chunk = {chunk} env steps): a snapshot is taken at a chunk's end", lg.snapshot_every)


def stage_chunks(env_steps: int, train: DictConfig) -> int:
    """Chunks a stage of `env_steps` trains for: its budget rounded up to whole chunks."""
    return -(-env_steps // (train.num_envs * train.iters_per_chunk))


def check_chunks(spec: curriculum.StageSpec, train: DictConfig) -> int:
    """Chunks between a stage's `until` checks: its check_every (default 5% of its budget) in whole
    chunks, at least one."""
    every = spec.check_every if spec.check_every is not None else spec.env_steps // 20
    return max(1, every // (train.num_envs * train.iters_per_chunk))


def _validate_dist(d: DictConfig) -> None:
    n = d.num_processes
    need(n == "auto" or (isinstance(n, int) and not isinstance(n, bool) and n >= 1), "dist.num_processes",
          "must be 'auto' or a whole number >= 1", n)
    if isinstance(n, int) and n > 1:
        need(d.coordinator is not None and ":" in str(d.coordinator), "dist.coordinator",
              "must be 'host:port' of process 0 when dist.num_processes > 1", d.coordinator)
        need(d.process_id is not None and 0 <= d.process_id < n, "dist.process_id",
              f"must be this process's rank, 0 .. {n - 1}", d.process_id)


def static_env_options(cfg: DictConfig) -> dict[str, Any]:
    return {k: cfg.env[k] for k in _STATIC_TYPES}


def env_param_values(cfg: DictConfig) -> dict[str, Any]:
    return {k: (tuple(v) if isinstance(v, Sequence) else v) for k, v in OmegaConf.to_container(cfg.env).items()
            if k not in _STATIC_TYPES}


def _renamed(e: ValueError) -> ConfigError:
    return ConfigError(re.sub(r"\b(PursuitEnv|EnvParams)\.", "env.", str(e)))


def make_env(cfg: DictConfig, opponent: tuple[Any, Any] | None = None, pool_size: int = 1) -> PursuitEnv:
    """The env of `cfg`; `opponent` = (apply, params template) of the policy opponent, if any (a pool of
    `pool_size` members: the league's)."""
    apply, template = opponent if opponent is not None else (None, None)
    try:
        return PursuitEnv(**static_env_options(cfg), opponent_apply=apply, opponent_params=template,
                          pool_size=pool_size)
    except ValueError as e:
        raise _renamed(e) from None


def make_env_params(cfg: DictConfig, env: PursuitEnv, **overrides: Any) -> EnvParams:
    """`cfg`'s env values with `overrides` (e.g. a stage's), validated."""
    try:
        return env.make_params(**{**env_param_values(cfg), **overrides})
    except ValueError as e:
        raise _renamed(e) from None


def make_agent(cfg: DictConfig, env: PursuitEnv) -> SAC:
    """The learner `agent` names (a CrossQ is a SAC: the same actor, interface and state)."""
    s = cfg.sac
    if cfg.agent == "crossq":
        q = cfg.crossq
        return CrossQ(env.obs_size, env.action_size, hidden=tuple(s.hidden), lr=s.lr, grad_clip=s.grad_clip,
                      init_alpha=s.init_alpha,
                      critic_hidden=None if q.critic_hidden is None else tuple(q.critic_hidden),
                      policy_delay=q.policy_delay, adam_b1=q.adam_b1,
                      renorm={"momentum": q.momentum, "r_max": q.r_max, "d_max": q.d_max, "warmup": q.warmup})
    return SAC(env.obs_size, env.action_size, hidden=tuple(s.hidden), lr=s.lr, grad_clip=s.grad_clip,
               init_alpha=s.init_alpha, target_policy=s.target_policy)


def sweep_values(cfg: DictConfig) -> dict[str, Any]:
    """The sweep as {dotted key: per-seed values}: `sweep.sac.lr=[...]` nests as {"sac": {"lr": [...]}}."""
    out: dict[str, Any] = {}

    def walk(node: Any, prefix: str) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, f"{prefix}.{k}" if prefix else str(k))
        else:
            out[prefix] = node

    sweep = cfg.get("sweep")
    walk(OmegaConf.to_container(sweep) if isinstance(sweep, DictConfig) else dict(sweep or {}), "")
    return out


def _validate_sweep(cfg: DictConfig, stages: list) -> None:
    for key, values in sweep_values(cfg).items():
        name = f"sweep.{key}"
        need(key in SWEEPABLE, name, "cannot differ between the seeds of one program: only the traced learner values "
             f"{', '.join(SWEEPABLE)} can (shapes such as sac.hidden, sac.batch_size or train.num_envs: compare them "
             "as separate runs, e.g. with python -m bench.time_to_target)", values)
        need(isinstance(values, list) and len(values) == cfg.seeds, name,
             f"must be a list of seeds={cfg.seeds} values, one per seed", values)
        if key == "train.updates_per_iter":
            need(all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in values), name,
                 "must hold whole numbers >= 1", values)
        elif key == "sac.target_entropy":
            need(all(isinstance(v, int | float) and not isinstance(v, bool) for v in values), name,
                 "must hold numbers", values)
            own = [st.name for st in stages if st.target_entropy is not None]
            need(not own, name, f"would be overridden by the stages' own target_entropy ({', '.join(own)})", values)
        else:
            field_name = key.split(".", 1)[1]
            for v in values:
                try:
                    check_hyper(**{field_name: v})
                except ValueError as e:
                    raise ConfigError(f"{name}: {e}") from None
        need(key != "sac.lr" or cfg.sac.lr_per_seed is None, name, "and sac.lr_per_seed both set the step sizes; "
             "give one", values)


def make_hyper(cfg: DictConfig, env: PursuitEnv, stage_target_entropy: float | None = None) -> SACHyper:
    """SAC's traced values; the target entropy is the stage's, else sac.target_entropy, else -|A|."""
    s = cfg.sac
    target_entropy = stage_target_entropy if stage_target_entropy is not None else s.target_entropy
    if target_entropy is None:
        target_entropy = -float(env.action_size)
    return SACHyper.create(gamma=s.gamma, tau=s.tau, target_entropy=target_entropy)


def to_yaml(cfg: DictConfig) -> str:
    return OmegaConf.to_yaml(cfg)

