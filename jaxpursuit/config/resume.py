"""The training job's config: the defaults with the command line, or, for `resume=true` of a run that
exists, the config saved in its directory, where the command line may change only `RESUMABLE_KEYS`."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from jaxpursuit.config.compose import flat, load
from jaxpursuit.config.errors import ConfigError
from jaxpursuit.config.resolved import Config
from jaxpursuit.config.sections import VALIDATION, episode_set

SAVED_CONFIG = "config.yaml"  # a run's (and a policy directory's) resolved config, beside its checkpoints
# Keys a resumed run may change; any other difference from the saved config.yaml is refused.
# run.dir and run.name say where it lives now (a run directory may be moved or copied and resumed).
RESUMABLE_KEYS = ("resume", "run.dir", "run.name", "train.total_env_steps", "curriculum.stage_env_steps",
                  "train.checkpoint_every", "train.keep_checkpoints", "train.devices", "train.debug_nans",
                  "dist.coordinator", "dist.num_processes", "dist.process_id", "eval.episodes", "eval.seed",
                  "eval.b_mix", "eval.scene", "train.log", "train.wandb_mode", "train.wandb_project")


def training_config(argv: Sequence[str], join: Callable[[Any], None] | None = None) -> Config:
    """The config of `python -m jaxpursuit.train ARGV`, validated (`join` as for `load`)."""
    cfg = load(argv, join=join)
    saved = Path(cfg.run.dir) / cfg.run.name / SAVED_CONFIG
    if not cfg.resume or not saved.exists():
        return cfg
    resumed, before = load(argv, base=saved, join=join), load(base=saved)
    old, new = flat(before), flat(resumed)
    for key in sorted(set(old) | set(new)):
        if key not in RESUMABLE_KEYS and old.get(key) != new.get(key):
            raise ConfigError(f"{key}: cannot change on resume (run has {old.get(key)!r}, got {new.get(key)!r}); "
                              "start a new run.name instead")
    # the until checks read the validation episodes, whose count follows eval.episodes where it is null
    sets = [episode_set(c.eval, VALIDATION) for c in (before, resumed)]
    if sets[0] != sets[1] and any(s.until for s in resumed.stages):
        raise ConfigError(f"eval.validation_episodes: cannot change on resume, the until checks read them (run has "
                          f"{sets[0][1]} of seed {sets[0][0]}, got {sets[1][1]}; null means as many as eval.episodes)")
    return resumed
