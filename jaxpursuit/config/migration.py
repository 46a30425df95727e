"""Older run configs, brought to the current schema: the one place that knows what changed.

A run directory keeps the config it trained with (config.yaml); keys were added and removed since some
were saved. `migrate` fills each added key with the value such a run trained with (pinned here, so that a
later change of a default never changes what an old run replays), takes the sections no older run used
(CrossQ, the league) from the current defaults, and drops or converts the removed keys. Loading a saved
config (`config.load(base=...)`) always goes through it.
"""

from __future__ import annotations

import copy
from typing import Any

# Keys added after runs were saved -> the value a saved config without them trained with.
ADDED = {
    "protocol": "league",  # the project's game, as every run before the presets played it
    "agent": "sac",
    "sweep": {},
    "train.devices": 1,
    "train.debug_nans": False,
    "train.log": ["jsonl"],
    "train.wandb_mode": "auto",
    "train.wandb_project": "jaxpursuit",
    "dist.coordinator": None,
    "dist.num_processes": 1,
    "dist.process_id": None,
    "eval.table4": None,
    # the validation episodes: a run saved before them checked its until criteria on eval.seed's episodes,
    # so one resumed mid-stage checks the rest of that stage on these (its reported test episodes stay)
    "eval.validation_episodes": None,
    "eval.validation_seed": 54321,
    # the paper's reward (25), before the levers against standoffs
    "env.k_rel": 0.0,
    "env.stall_cost": 0.0,
    "env.stall_speed": 2.0,
    "env.capture_time": 2.0,
    "env.capture_reward": 0.0,
    # no safety filter before it existed
    "env.shield_horizon": None,
    "env.shield_mode": "nearest",
    "env.shield": False,
    "env.shield_b": False,
    "env.shield_penalty": 0.0,
    "env.shield_margin": 0.1,
    "env.start_check": False,
    # plain SAC before the constrained one
    "sac.cost_budget": None,
    "sac.lagrange_lr": 1.0,
    "sac.init_lagrange": 0.0,
}
# Sections added later that no older run used (it trained SAC, without a league): the current defaults'.
ADDED_SECTIONS = ("crossq", "league")
# Removed keys: the broad phase (exact, so a run that had it plays the same episodes without it).
REMOVED = ("env.near_obstacles",)


def _pop(tree: dict, dotted: str) -> Any:
    *parents, leaf = dotted.split(".")
    for p in parents:
        tree = tree.get(p) or {}
    return tree.pop(leaf, None) if isinstance(tree, dict) else None


def _setdefault(tree: dict, dotted: str, value: Any) -> None:
    *parents, leaf = dotted.split(".")
    for p in parents:
        tree = tree.setdefault(p, {})
    tree.setdefault(leaf, copy.deepcopy(value))


def migrate(saved: dict, defaults: dict) -> dict:
    """`saved` (a run's config as a plain dict) in the current schema; `defaults` is the current
    configs/*.yaml as one dict. Returns a new dict; `saved` is left as it was."""
    out = copy.deepcopy(saved)
    for key in REMOVED:
        _pop(out, key)
    lrs = _pop(out, "sac.lr_per_seed")  # an older spelling of sweep.sac.lr
    if lrs is not None:
        out.setdefault("sweep", {}).setdefault("sac", {}).setdefault("lr", list(lrs))
    for key, value in ADDED.items():
        _setdefault(out, key, value)
    for section in ADDED_SECTIONS:
        _fill(out.setdefault(section, {}), defaults[section])
    return out


def _fill(tree: dict, defaults: dict) -> None:
    for key, value in defaults.items():
        if isinstance(value, dict) and isinstance(tree.get(key), dict):
            _fill(tree[key], value)
        else:
            tree.setdefault(key, copy.deepcopy(value))
