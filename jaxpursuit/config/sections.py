"""The parts of a validated config that the layers below take: the env's static options and its traced
values (`env.<field>` holds both), the sweep's per-seed values, and a stage's budget in chunks."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from omegaconf import DictConfig, OmegaConf

from jaxpursuit.config.curriculum import StageSpec
from jaxpursuit.config.schema import STATIC_TYPES


def static_env_options(cfg: DictConfig) -> dict[str, Any]:
    """The `PursuitEnv` arguments of env.* (shapes and modes)."""
    return {k: cfg.env[k] for k in STATIC_TYPES}


def env_param_values(cfg: DictConfig) -> dict[str, Any]:
    """The `EnvParams` fields of env.* (traced values), sequences as tuples."""
    return {k: (tuple(v) if isinstance(v, Sequence) else v) for k, v in OmegaConf.to_container(cfg.env).items()
            if k not in STATIC_TYPES}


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


def stage_chunks(env_steps: int, train: DictConfig) -> int:
    """Chunks a stage of `env_steps` trains for: its budget rounded up to whole chunks."""
    return -(-env_steps // (train.num_envs * train.iters_per_chunk))


def check_chunks(spec: StageSpec, train: DictConfig) -> int:
    """Chunks between a stage's `until` checks: its check_every (default 5% of its budget) in whole
    chunks, at least one."""
    every = spec.check_every if spec.check_every is not None else spec.env_steps // 20
    return max(1, every // (train.num_envs * train.iters_per_chunk))
