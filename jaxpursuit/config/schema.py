"""The run configuration's schema: the keys and their types, as frozen dataclasses.

OmegaConf merges the YAML and the overrides into these classes (an unknown key or a wrong type stops the
load naming it); `jaxpursuit.config.load` then returns them as plain frozen instances (lists as tuples,
mappings read-only), the one typed config of a job. Each layer below takes its own section of it.

Values come from `configs/*.yaml` alone (every field below is MISSING, so a key the YAML lacks stops the
load naming it); the fields of a curriculum stage that a stage may leave out say what leaving them out
means. Older run configs are brought to this schema by `jaxpursuit.config.migration.migrate`, not by
defaults here.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from omegaconf import MISSING

from jaxpursuit.env import params as params_lib

AGENTS = ("sac", "crossq")  # agent=<name>: SAC (agents/sac.py) or CrossQ (agents/crossq.py), same actor and loop
# The keys a sweep may give each seed its own value of: traced in the chunk (the optimisers' step size,
# SACHyper, the update count), so one program serves them all. Shapes (sac.hidden, sac.batch_size,
# train.num_envs) and the env's values (shared by every seed's envs and evaluation) are not among them.
SWEEPABLE = ("sac.lr", "sac.gamma", "sac.tau", "sac.target_entropy", "train.updates_per_iter")
# The env's static options (PursuitEnv arguments: shapes and modes); every other env.* key is an EnvParams field.
STATIC_TYPES = {"max_obstacles": int, "n_rays": int, "max_steps": int, "obs_mode": str, "shield_horizon": int | None,
                "shield_mode": str}


@dataclass(frozen=True)
class RunConfig:
    name: str | None = MISSING
    dir: str = MISSING


@dataclass(frozen=True)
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
    devices: Any = MISSING  # "auto" or a count of local devices
    debug_nans: bool = MISSING
    log: list[str] = MISSING  # where metrics go besides metrics.jsonl (jaxpursuit/runs/loggers.py)
    wandb_mode: str = MISSING
    wandb_project: str = MISSING


@dataclass(frozen=True)
class DistConfig:
    coordinator: str | None = MISSING  # "host:port" of process 0
    num_processes: Any = MISSING  # processes (hosts) taking part; "auto": JAX detects the cluster
    process_id: int | None = MISSING  # this process's rank, 0 .. num_processes - 1


@dataclass(frozen=True)
class SACConfig:
    batch_size: int = MISSING
    hidden: list[int] = MISSING
    lr: float = MISSING
    gamma: float = MISSING
    tau: float = MISSING
    target_entropy: float | None = MISSING
    init_alpha: float = MISSING
    grad_clip: float | None = MISSING
    target_policy: bool = MISSING
    cost_budget: float | None = MISSING
    lagrange_lr: float = MISSING
    init_lagrange: float = MISSING


@dataclass(frozen=True)
class CrossQConfig:
    critic_hidden: list[int] | None = MISSING  # the critics' widths; None = sac.hidden
    policy_delay: int = MISSING
    adam_b1: float = MISSING
    momentum: float = MISSING
    r_max: float = MISSING
    d_max: float = MISSING
    warmup: int = MISSING


@dataclass(frozen=True)
class StageConfig:
    b_mix: list[float] = MISSING
    n_obstacles: list[int] = MISSING
    obstacle_size: list[float] = MISSING
    start_size: float = MISSING
    env_steps: int = MISSING
    # A stage may leave the keys below out (configs/curriculum.yaml says what each means).
    target_entropy: float | None = None  # None = sac.target_entropy
    collision_penalty: float | None = None  # None = env.collision_penalty
    reset_buffer: bool | None = None  # None = curriculum.reset_buffer
    env: dict[str, Any] = field(default_factory=dict)  # the stage's own env.* values (traced fields only)
    league: bool = False  # B drawn from the opponent league (PFSP) instead of b_mix
    until: list[str] | None = None  # criteria ("A.episode_ratio >= 0.95") that end the stage early when all met
    check_every: int | None = None  # env steps between the until checks; None = 5% of the stage's budget


@dataclass(frozen=True)
class CurriculumConfig:
    progressive: bool = MISSING
    init_from: str | None = MISSING
    stage_env_steps: int | None = MISSING
    reset_buffer: bool = MISSING
    stages: dict[str, StageConfig] = MISSING


@dataclass(frozen=True)
class EvalConfig:
    episodes: int = MISSING  # test episodes: what is reported
    seed: int = MISSING
    validation_episodes: int | None = MISSING  # validation episodes, what selects (until, screening); None: episodes
    validation_seed: int = MISSING
    b_mix: list[float] | None = MISSING
    scene: str | None = MISSING
    table4: str | None = MISSING  # the stage whose final actor plays B in the end-of-run Table 4 comparison


@dataclass(frozen=True)
class LeagueConfig:
    max_snapshots: int = MISSING  # static: snapshot slots of A's actor in the pool
    snapshots: int | None = MISSING  # slots in use (<= max_snapshots); null = all
    snapshot_every: int = MISSING
    rule: str = MISSING
    power: float = MISSING
    newest_share: float = MISSING
    anchor_share: float = MISSING
    window: float = MISSING
    anchors: dict[str, float] = MISSING  # base weight per anchor; 0 = left out


def _param_type(name: str) -> Any:
    if name in params_lib.VECTOR_FIELDS:
        return list[float]
    if name in params_lib.BOOL_FIELDS:
        return bool
    return int if name in params_lib.INT_FIELDS else float


# One schema field per static option and per EnvParams field (the env's own list of them).
EnvConfig = dataclasses.make_dataclass(
    "EnvConfig",
    [(n, t, field(default=MISSING)) for n, t in STATIC_TYPES.items()]
    + [(n, _param_type(n), field(default=MISSING)) for n in params_lib.DEFAULTS],
    frozen=True,
)
EnvConfig.__module__ = __name__  # where pickle and reprs find it (make_dataclass's own `module=` is 3.12+)


@dataclass(frozen=True)
class ConfigSchema:
    """The whole tree's keys and types, as OmegaConf merges into it (`jaxpursuit.config.Config`, what
    `config.load` returns, adds what the values resolve to)."""

    protocol: str = MISSING  # the preset the config started from (configs/protocols/<name>.yaml)
    stage: str = MISSING
    agent: str = MISSING
    seed: int = MISSING
    seeds: int = MISSING
    resume: bool = MISSING
    sweep: dict[str, Any] = MISSING  # per-seed values of traced learner keys: sweep.<key>=[v_0, ..., v_{seeds-1}]
    run: RunConfig = field(default_factory=RunConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    league: LeagueConfig = field(default_factory=LeagueConfig)
    sac: SACConfig = field(default_factory=SACConfig)
    crossq: CrossQConfig = field(default_factory=CrossQConfig)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    env: EnvConfig = field(default_factory=EnvConfig)  # type: ignore[valid-type]
    dist: DistConfig = field(default_factory=DistConfig)
