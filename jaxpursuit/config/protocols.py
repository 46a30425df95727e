"""Named protocols: presets of the whole config, `protocol=<name>` (configs/protocols/<name>.yaml).

`protocol=paper` is the paper as written and `protocol=league` (the default) the project's game;
docs/protocol.md sets their values side by side. A preset is applied to the defaults (or to a saved config
that ran another protocol) before the command line, so that every override still goes on top. Its mappings
replace the values at the same keys; `curriculum.stages` is replaced whole, so that no stage keeps a value
of the other protocol's game.
"""

from __future__ import annotations

import copy
from pathlib import Path

from omegaconf import OmegaConf

from jaxpursuit.config.errors import ConfigError

WHOLE = (("curriculum", "stages"),)  # replaced whole by a preset that names them, never merged key by key


def names(config_dir: Path) -> list[str]:
    """The protocols there are: the presets under `config_dir`/protocols/."""
    return sorted(p.stem for p in (Path(config_dir) / "protocols").glob("*.yaml"))


def preset(name: str, config_dir: Path) -> dict:
    """The values protocol `name` sets, as plain nested data; an unknown name is refused naming the key."""
    known = names(config_dir)
    if name not in known:
        raise ConfigError(f"protocol: unknown protocol {name!r}; one of {known}")
    loaded = OmegaConf.to_container(OmegaConf.load(Path(config_dir) / "protocols" / f"{name}.yaml"))
    if not isinstance(loaded, dict):
        raise ConfigError(f"protocol: configs/protocols/{name}.yaml must hold a mapping of config keys")
    return loaded


def apply(tree: dict, name: str, config_dir: Path) -> dict:
    """`tree` (plain config data) with protocol `name`'s values in place and `protocol` set to it."""
    out = copy.deepcopy(tree)
    _replace(out, preset(name, config_dir), ())
    out["protocol"] = name
    return out


def _replace(tree: dict, values: dict, path: tuple[str, ...]) -> None:
    for key, value in values.items():
        here = (*path, key)
        if isinstance(value, dict) and isinstance(tree.get(key), dict) and here not in WHOLE:
            _replace(tree[key], value, here)
        else:
            tree[key] = copy.deepcopy(value)


def requested(overrides: list[str] | tuple[str, ...]) -> str | None:
    """The protocol the command line asks for (its last `protocol=`), or None."""
    chosen = None
    for arg in overrides:
        key, sep, value = arg.partition("=")
        if sep and key.strip() == "protocol":
            chosen = value.strip()
    return chosen

