"""config.migration: every run config committed in the repo (the shipped policy's, the results') loads
through it; a config saved before a key existed loads with the value such a run trained with; removed
keys are dropped or converted."""

from pathlib import Path

import pytest
from omegaconf import OmegaConf

from jaxpursuit import config
from jaxpursuit.config import migration

ROOT = Path(__file__).resolve().parents[1]
SAVED = sorted([*ROOT.glob("jaxpursuit/runs/shipped/*/config.yaml"), *ROOT.glob("docs/results/*/config.yaml")])


@pytest.mark.parametrize("path", SAVED, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_committed_run_config_loads_and_keeps_its_values(path):
    saved = OmegaConf.to_container(OmegaConf.load(path))
    cfg = config.load(base=saved)
    assert config.load(base=config.as_dict(cfg)) == cfg  # a migrated config migrates to itself
    flat = config.as_dict(cfg)
    for section in ("sac", "train", "eval", "curriculum", "env"):  # what it trained with, unchanged
        assert kept(saved[section], flat[section]), section
    assert "lr_per_seed" not in flat["sac"] and "near_obstacles" not in flat["env"]


def kept(saved, loaded) -> bool:
    """Whether every value of `saved` is in `loaded` as it was (but the keys the migration removes)."""
    if isinstance(saved, dict):
        return isinstance(loaded, dict) and all(kept(v, loaded[k]) for k, v in saved.items()
                                                if k not in ("lr_per_seed", "near_obstacles"))
    return saved == loaded


def test_a_key_added_later_loads_with_the_value_older_runs_trained_with():
    current = config.as_dict(config.load([]))
    for key, value in migration.ADDED.items():
        old = config.as_dict(config.load([]))
        *parents, leaf = key.split(".")
        node = old
        for p in parents:
            node = node[p]
        del node[leaf]
        assert config.flat(config.load(base=old))[key] == value, key
    for section in migration.ADDED_SECTIONS:
        old = config.as_dict(config.load([]))
        del old[section]
        assert config.as_dict(config.load(base=old))[section] == current[section]


def test_removed_keys_are_dropped_or_converted_and_refused_as_overrides():
    old = config.as_dict(config.load(["seeds=2"]))
    old["env"]["near_obstacles"] = 4  # the broad phase: exact, so dropping it plays the same episodes
    old["sac"]["lr_per_seed"] = [1e-3, 1e-4]
    cfg = config.load(base=old)
    assert not hasattr(cfg.env, "near_obstacles") and config.sweep_values(cfg.sweep) == {"sac.lr": [1e-3, 1e-4]}
    for override in ("env.near_obstacles=4", "sac.lr_per_seed=[1e-3,1e-4]"):
        with pytest.raises(config.ConfigError, match=f"^{override.split('=')[0]}"):
            config.load(["seeds=2", override])
    assert migration.migrate(old, config.defaults()) is not old and old["sac"]["lr_per_seed"] == [1e-3, 1e-4]
