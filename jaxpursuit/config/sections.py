"""The parts of a validated config that the layers below take: the env's static options and its traced
values (`env.<field>` holds both), the sweep's per-seed values, a stage's budget in chunks, and the
episodes of an evaluation split."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from jaxpursuit.config.curriculum import StageSpec
from jaxpursuit.config.schema import STATIC_TYPES, EnvConfig, EvalConfig, TrainConfig


def static_env_options(env: EnvConfig) -> dict[str, Any]:
    """The `PursuitEnv` arguments of the env section (shapes and modes)."""
    return {k: getattr(env, k) for k in STATIC_TYPES}


def env_param_values(env: EnvConfig) -> dict[str, Any]:
    """The `EnvParams` fields of the env section (traced values)."""
    return {f.name: getattr(env, f.name) for f in dataclasses.fields(env) if f.name not in STATIC_TYPES}


def sweep_values(sweep: Mapping[str, Any]) -> dict[str, Any]:
    """The sweep section as {dotted key: per-seed values}: `sweep.sac.lr=[...]` nests as {"sac": {"lr": [...]}}."""
    out: dict[str, Any] = {}

    def walk(node: Any, prefix: str) -> None:
        if isinstance(node, Mapping):
            for k, v in node.items():
                walk(v, f"{prefix}.{k}" if prefix else str(k))
        else:
            out[prefix] = list(node) if isinstance(node, tuple) else node

    walk(sweep, "")
    return out


def stage_chunks(env_steps: int, train: TrainConfig) -> int:
    """Chunks a stage of `env_steps` trains for: its budget rounded up to whole chunks."""
    return -(-env_steps // (train.num_envs * train.iters_per_chunk))


def check_chunks(spec: StageSpec, train: TrainConfig) -> int:
    """Chunks between a stage's `until` checks: its check_every (default 5% of its budget) in whole
    chunks, at least one."""
    every = spec.check_every if spec.check_every is not None else spec.env_steps // 20
    return max(1, every // (train.num_envs * train.iters_per_chunk))


# The two disjoint sets of evaluation episodes: what is reported, and what selects.
TEST, VALIDATION = "test", "validation"
SPLITS = (TEST, VALIDATION)


def episode_set(ev: EvalConfig, split: str) -> tuple[int, int]:
    """(seed, episodes) of the evaluation split `split`: eval.seed's test episodes or eval.validation_seed's
    validation episodes (as many as the test ones where null; validation refuses equal seeds, so the sets
    share no episode)."""
    if split not in SPLITS:
        raise ValueError(f"split: {split!r} is not one of {list(SPLITS)}")
    if split == TEST:
        return ev.seed, ev.episodes
    return ev.validation_seed, ev.episodes if ev.validation_episodes is None else ev.validation_episodes
