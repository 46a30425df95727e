"""Loading a config: `configs/*.yaml` (or a run's saved config, migrated) with `key=value` overrides,
merged into the typed schema, validated and returned as one frozen `Config`.

OmegaConf merges the YAML defaults and the command line into the schema (`jaxpursuit.config.schema`), so
an unknown key or a value of the wrong type stops with an error naming the key; `validate` then checks
what no type can express. All on the host, before anything compiles; loading asks nothing of the machine.
OmegaConf stays inside this package: what leaves it is the frozen dataclasses (lists as tuples, mappings
read-only), and `as_dict` / `to_yaml` / `flat` give them back as plain data.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import importlib.resources
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from flax.core import FrozenDict
from omegaconf import DictConfig, ListConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from jaxpursuit.config import protocols
from jaxpursuit.config.errors import ConfigError
from jaxpursuit.config.migration import migrate
from jaxpursuit.config.resolved import Config
from jaxpursuit.config.schema import ConfigSchema
from jaxpursuit.config.validation import validate, validate_dist

# The defaults: the repository's top-level configs/, which the package reaches through its link
# jaxpursuit/configs and a wheel carries as package data, so that a plain install reads the same files.
CONFIG_DIR = Path(str(importlib.resources.files("jaxpursuit") / "configs"))


def defaults(config_dir: Path = CONFIG_DIR) -> DictConfig:
    """The YAML defaults as one tree: train.yaml at the top, the other files under their sections."""
    return OmegaConf.create(default_tree(config_dir))


def default_tree(config_dir: Path = CONFIG_DIR) -> dict:
    """`defaults` as plain data, a fresh copy: the files are parsed once per version of them (their
    sizes and modification times), since every load starts from them."""
    stamp = tuple((p.name, p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(Path(config_dir).glob("*.yaml")))
    return copy.deepcopy(_parsed(Path(config_dir), stamp))


@functools.lru_cache(maxsize=8)
def _parsed(config_dir: Path, stamp: tuple) -> dict:
    env_yaml = OmegaConf.load(config_dir / "env.yaml")
    return OmegaConf.to_container(OmegaConf.merge(
        OmegaConf.load(config_dir / "train.yaml"),
        {"sac": OmegaConf.load(config_dir / "sac.yaml")},
        {"crossq": OmegaConf.load(config_dir / "crossq.yaml")},
        {"curriculum": OmegaConf.load(config_dir / "curriculum.yaml")},
        {"env": OmegaConf.merge(env_yaml.static, env_yaml.params)},
    ))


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


Base = Config | Mapping | Path | None  # a config to start from: typed, plain data, or a saved config.yaml


def _start(base: Base, config_dir: Path) -> Any:
    if base is None:
        return default_tree(config_dir)
    if isinstance(base, Config):
        return as_dict(base)
    # a saved config: brought to the current schema first
    if isinstance(base, Path):
        saved = OmegaConf.to_container(OmegaConf.load(base))
    else:
        saved = OmegaConf.to_container(base) if isinstance(base, DictConfig) else as_dict(base)
    return migrate(saved, default_tree(config_dir))


def _with_protocol(start: dict, name: str | None, fresh: bool, config_dir: Path) -> dict:
    """The defaults with the preset of protocol `name` (else of the defaults' own `protocol`); a saved or
    given config keeps the protocol it ran."""
    if fresh:
        return protocols.apply(start, name or start["protocol"], config_dir)
    if name is not None and name != start.get("protocol"):
        raise ConfigError(f"protocol: this config ran protocol={start.get('protocol')!r}, not {name!r}; a run's "
                          "protocol cannot change (start a new run.name with the protocol instead)")
    return start


def _merged(overrides: Sequence[str], base: Base, config_dir: Path) -> DictConfig:
    # The frozen schema's nodes are read-only; the root is not, so that the merges below can fill it.
    # unsafe_merge: in place (OmegaConf.merge first copies the whole tree, most of a load's time); each
    # tree merged into is this load's own and is not used again.
    schema = OmegaConf.structured(ConfigSchema, flags={"readonly": False})
    try:
        start = _with_protocol(_start(base, config_dir), protocols.requested(overrides), base is None, config_dir)
        cfg = OmegaConf.unsafe_merge(schema, start)
        for arg in overrides:  # one at a time, so that an error that knows no key is put on its own override
            try:
                cfg = OmegaConf.unsafe_merge(cfg, OmegaConf.from_dotlist([_normalise(arg)]))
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


def _frozen(x: Any) -> Any:
    """OmegaConf's instances made immutable all the way down: lists as tuples, dicts as FrozenDicts (ordered,
    picklable)."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return type(x)(**{f.name: _frozen(getattr(x, f.name)) for f in dataclasses.fields(x)})
    if isinstance(x, list | tuple):
        return tuple(_frozen(v) for v in x)
    if isinstance(x, Mapping):
        return FrozenDict({k: _frozen(v) for k, v in x.items()})
    return x


def load(overrides: Sequence[str] = (), base: Base = None, config_dir: Path = CONFIG_DIR,
         join: Callable[[Any], None] | None = None) -> Config:
    """The defaults (or `base`: a typed config, plain data, or the path of a run's saved config.yaml,
    migrated) with `key=value` overrides, validated, as one frozen `Config`. `join(dist)`, where given,
    is called with the checked `dist` section before the values are validated: a config that trains over
    several processes joins them there, since JAX must join before its first computation and validation
    computes (the training CLI passes `experiment.parallel.initialize`; evaluating or exporting such a run
    never joins)."""
    merged = _merged(overrides, base, config_dir)
    if merged.run.name is None:
        baseline = "" if merged.curriculum.progressive else "-baseline"
        protocol = "" if merged.protocol == "league" else f"-{merged.protocol}"  # league: the default's name
        seeds = f"seed{merged.seed}" if merged.seeds == 1 else f"seeds{merged.seed}-{merged.seed + merged.seeds - 1}"
        merged = OmegaConf.merge(merged, {"run": {"name": f"stage{merged.stage}{protocol}{baseline}-{seeds}"}})
    tree = OmegaConf.to_object(merged)
    cfg = Config(**{f.name: _frozen(getattr(tree, f.name)) for f in dataclasses.fields(tree)})
    if join is not None:
        validate_dist(cfg.dist)
        join(cfg.dist)
    validate(cfg)
    return cfg


def as_dict(x: Any) -> Any:
    """A typed config (or any section of it) as plain nested dicts and lists: for YAML, W&B, comparisons."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: as_dict(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, list | tuple | ListConfig):
        return [as_dict(v) for v in x]
    if isinstance(x, Mapping):
        return {k: as_dict(v) for k, v in x.items()}
    return x


def flat(x: Any, prefix: str = "") -> dict[str, Any]:
    """Every leaf of a typed config (or plain data) by its dotted key; a list is one leaf."""
    tree = as_dict(x)
    out: dict[str, Any] = {}
    for k, v in tree.items():
        if isinstance(v, dict) and v:
            out.update(flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def to_yaml(cfg: Config) -> str:
    return OmegaConf.to_yaml(OmegaConf.create(as_dict(cfg)))
