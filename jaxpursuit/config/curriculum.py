"""The progressive curriculum (Table 1; the loop over curricula j of Algorithm 1) as data.

`configs/curriculum.yaml` lists the stages in training order. `select` turns `stage=` into the stages
to train (`I`, `all`, or a range `II..IV`), and `specs` gives each one's env values (which replace
the matching `env.*` values), budget, target entropy and whether B is A's frozen policy (self-play).
Every stage changes values only, so a whole `stage=all` run uses one compiled training chunk.
`curriculum.progressive=false` gives the non-progressive baseline instead: one stage, "baseline".
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from jaxpursuit.config.schema import ConfigSchema, CurriculumConfig
from jaxpursuit.env.params import B_POLICY, DEFAULTS
from jaxpursuit.metrics import RECORD_FIGURES, figure

BASELINE_B_MIX = (0.0, 0.0, 1.0, 0.0)  # random maneuvering
# The EnvParams fields of a stage's scene (obstacles and start area; eval.scene takes them from a stage),
# and all the fields every stage sets (env.* must leave them alone).
SCENE_FIELDS = ("n_obstacles_min", "n_obstacles_max", "obstacle_size_min", "obstacle_size_max", "start_size")
STAGE_FIELDS = ("b_mix", *SCENE_FIELDS)


class CurriculumError(ValueError):
    """A bad stage selection or stage entry; the message starts with the key."""


@dataclass(frozen=True)
class Criterion:
    """One of a stage's `until` criteria: the eval record's figure at `path` compared with `value`."""

    path: str  # a dotted figure of the eval record (metrics.RECORD_FIGURES), e.g. "A.episode_ratio"
    op: str  # ">=" or "<="
    value: float

    def met(self, record: dict) -> bool:
        x = figure(record, self.path)
        return x >= self.value if self.op == ">=" else x <= self.value

    def __str__(self) -> str:
        return f"{self.path} {self.op} {self.value:g}"


def parse_until(name: str, texts: Sequence[str] | None) -> tuple[Criterion, ...]:
    """Stage `name`'s `until` list ("A.episode_ratio >= 0.95", ...) as criteria; a bad one names the key."""
    out = []
    for text in texts or ():
        key = f"curriculum.stages.{name}.until"
        for op in (">=", "<="):
            path, sep, value = str(text).partition(op)
            if sep:
                break
        else:
            raise CurriculumError(f"{key}: {text!r} must read '<figure> >= <number>' or '<figure> <= <number>'")
        path = path.strip()
        if path not in RECORD_FIGURES:
            raise CurriculumError(f"{key}: {path!r} is not a figure of the evaluation record; one of "
                                  f"{list(RECORD_FIGURES)}")
        try:
            number = float(value)
        except ValueError:
            raise CurriculumError(f"{key}: {text!r}: {value.strip()!r} is not a number") from None
        out.append(Criterion(path, op, number))
    return tuple(out)


@dataclass(frozen=True)
class StageSpec:
    name: str
    env_overrides: dict[str, Any]  # EnvParams field -> value
    env_steps: int
    target_entropy: float | None
    self_play: bool
    eval_overrides: dict[str, Any]  # EnvParams field -> value of the end-of-stage evaluation
    reset_buffer: bool = False  # the replay buffer is emptied when this stage begins
    number: int | None = None  # its 1-based place in the curriculum (its stage checkpoint); None: the baseline
    league: bool = False  # B drawn from the opponent league (PFSP) rather than as b_mix says
    until: tuple[Criterion, ...] = ()  # the stage ends at a check where all are met (the budget stays a cap)
    check_every: int | None = None  # env steps between those checks (None: 5% of the budget)


def names(curriculum: CurriculumConfig) -> list[str]:
    return list(curriculum.stages.keys())


def number(curriculum: CurriculumConfig, name: str) -> int | None:
    """Stage `name`'s 1-based place in the curriculum (its stage_checkpoints step), None for the baseline."""
    order = names(curriculum)
    return order.index(name) + 1 if name in order else None


def select(stage: str, curriculum: CurriculumConfig) -> list[str]:
    """The stage names that `stage=` asks for, in curriculum order."""
    order = names(curriculum)
    if stage == "all":
        return order
    first, sep, last = stage.partition("..")
    for name in (first, last) if sep else (first,):
        if name not in order:
            raise CurriculumError(f"stage: unknown stage {name!r}; the curriculum has {order}, or use 'all' "
                                  f"or a range like '{order[0]}..{order[-1]}'")
    if not sep:
        return [first]
    i, j = order.index(first), order.index(last)
    if i > j:
        raise CurriculumError(f"stage: the range {stage!r} runs backwards (the order is {order})")
    return order[i : j + 1]


def previous_stage(stage: str, curriculum: CurriculumConfig) -> str | None:
    """The stage a progressive run that starts later in the curriculum continues from, else None."""
    order, first = names(curriculum), select(stage, curriculum)[0]
    i = order.index(first)
    return order[i - 1] if curriculum.progressive and i > 0 else None


def env_overrides(cfg: ConfigSchema, name: str) -> dict[str, Any]:
    """The EnvParams values stage `name` sets."""
    stage = cfg.curriculum.stages[name]
    for key, n in (("b_mix", 4), ("n_obstacles", 2), ("obstacle_size", 2)):
        if len(getattr(stage, key)) != n:
            raise CurriculumError(f"curriculum.stages.{name}.{key} must have {n} entries, got "
                                  f"{list(getattr(stage, key))}")
    out = {"b_mix": tuple(stage.b_mix), "n_obstacles_min": stage.n_obstacles[0],
           "n_obstacles_max": stage.n_obstacles[1], "obstacle_size_min": stage.obstacle_size[0],
           "obstacle_size_max": stage.obstacle_size[1], "start_size": stage.start_size}
    if stage.collision_penalty is not None:
        out["collision_penalty"] = stage.collision_penalty
    for key, value in stage.env.items():
        if key not in DEFAULTS or key in out:
            why = ("is set by the stage's b_mix, n_obstacles, obstacle_size, start_size or collision_penalty"
                   if key in out else "is not a traced env value (a stage's env takes values such as v_min, w1 "
                   "or attack_angle, not shapes such as max_obstacles)")
            raise CurriculumError(f"curriculum.stages.{name}.env.{key} {why}")
        out[key] = tuple(value) if isinstance(value, Sequence) and not isinstance(value, str) else value
    return out



def eval_overrides(cfg: ConfigSchema, overrides: dict[str, Any]) -> dict[str, Any]:
    """The env values of an evaluation after a stage whose own are `overrides`: eval.scene (a stage name)
    replaces its obstacles and start area, eval.b_mix its opponent, where they are set."""
    out = dict(overrides)
    if cfg.eval.scene is not None:
        if cfg.eval.scene not in names(cfg.curriculum):
            raise CurriculumError(f"eval.scene: unknown stage {cfg.eval.scene!r}; the curriculum has "
                                  f"{names(cfg.curriculum)}")
        scene = env_overrides(cfg, cfg.eval.scene)
        out.update({k: scene[k] for k in SCENE_FIELDS})
    if cfg.eval.b_mix is not None:
        if len(cfg.eval.b_mix) != 4:
            raise CurriculumError(f"eval.b_mix must have 4 entries (straight, circle, random, policy), got "
                                  f"{list(cfg.eval.b_mix)}")
        out["b_mix"] = tuple(cfg.eval.b_mix)
    return out


def specs(cfg: ConfigSchema) -> list[StageSpec]:
    """One spec per selected stage. A single stage's budget is train.total_env_steps when set; every
    stage's is curriculum.stage_env_steps when set; otherwise each stage's own env_steps."""
    chosen = select(cfg.stage, cfg.curriculum)
    out = []
    for name in chosen:
        s = cfg.curriculum.stages[name]
        budget, key = s.env_steps, f"curriculum.stages.{name}.env_steps"
        if cfg.curriculum.stage_env_steps is not None:
            budget, key = cfg.curriculum.stage_env_steps, "curriculum.stage_env_steps"
        if len(chosen) == 1 and cfg.train.total_env_steps is not None:
            budget, key = cfg.train.total_env_steps, "train.total_env_steps"
        if budget < 1:
            raise CurriculumError(f"{key} must be >= 1, got {budget}")
        own = env_overrides(cfg, name)
        reset = cfg.curriculum.reset_buffer if s.reset_buffer is None else s.reset_buffer
        league = s.league
        out.append(StageSpec(name=name, env_overrides=own, env_steps=int(budget), target_entropy=s.target_entropy,
                             self_play=bool(s.b_mix[B_POLICY] > 0) or league, eval_overrides=eval_overrides(cfg, own),
                             reset_buffer=reset, number=number(cfg.curriculum, name), league=league,
                             until=parse_until(name, s.until), check_every=s.check_every))
    if cfg.curriculum.progressive:
        return out
    # The non-progressive baseline (the paper's Figure 6): the same total budget spent directly in the
    # last selected stage's scene, against B's random maneuvering (self-play from the start would pit A
    # against its own untrained copy).
    last = out[-1]
    own = {**last.env_overrides, "b_mix": BASELINE_B_MIX}
    return [StageSpec(name="baseline", env_overrides=own, env_steps=sum(s.env_steps for s in out),
                      target_entropy=last.target_entropy, self_play=False, eval_overrides=eval_overrides(cfg, own))]
