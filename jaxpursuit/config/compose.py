"""Loading a config: `configs/*.yaml` (or a run's saved config, migrated) with `key=value` overrides,
merged into the typed schema and validated.

OmegaConf merges the YAML defaults and the command line into the schema (`jaxpursuit.config.schema`), so
an unknown key or a value of the wrong type stops with an error naming the key; `validate` then checks
what no type can express. All on the host, before anything compiles; loading asks nothing of the machine.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from jaxpursuit.config.errors import ConfigError
from jaxpursuit.config.migration import migrate
from jaxpursuit.config.schema import Config
from jaxpursuit.config.validation import validate, validate_dist

CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs"


def defaults(config_dir: Path = CONFIG_DIR) -> DictConfig:
    """The YAML defaults as one tree: train.yaml at the top, the other files under their sections."""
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


def _merged(overrides: Sequence[str], base: DictConfig | dict | None, config_dir: Path) -> DictConfig:
    schema = OmegaConf.structured(Config)
    try:
        if base is None:
            start: Any = defaults(config_dir)
        else:  # a saved config: brought to the current schema first
            saved = OmegaConf.to_container(base) if isinstance(base, DictConfig) else dict(base)
            start = migrate(saved, OmegaConf.to_container(defaults(config_dir)))
        cfg = OmegaConf.merge(schema, start)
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
    return cfg


def load(overrides: Sequence[str] = (), base: DictConfig | dict | None = None,
         config_dir: Path = CONFIG_DIR, join: Callable[[Any], None] | None = None) -> DictConfig:
    """The defaults (or `base`, e.g. a run's saved config.yaml, migrated) with `key=value` overrides,
    validated. `join(dist)`, where given, is called with the checked `dist` section before the values
    are validated: a config that trains over several processes joins them there, since JAX must join
    before its first computation and validation computes (the training CLI passes
    `experiment.parallel.initialize`; evaluating or exporting such a run never joins)."""
    cfg = _merged(overrides, base, config_dir)
    if cfg.run.name is None:
        flat = "" if cfg.curriculum.progressive else "-baseline"
        seeds = f"seed{cfg.seed}" if cfg.seeds == 1 else f"seeds{cfg.seed}-{cfg.seed + cfg.seeds - 1}"
        cfg.run.name = f"stage{cfg.stage}{flat}-{seeds}"
    if join is not None:
        validate_dist(cfg.dist)
        join(cfg.dist)
    validate(cfg)
    return cfg


def to_yaml(cfg: DictConfig) -> str:
    return OmegaConf.to_yaml(cfg)
