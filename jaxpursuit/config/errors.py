"""The config layer's error: a bad value, named by its key, raised on the host before anything compiles."""

from __future__ import annotations

import re
from typing import Any


class ConfigError(ValueError):
    """A bad configuration value; the message starts with the offending key."""


def need(cond: bool, key: str, what: str, value: Any) -> None:
    """Raise ConfigError "<key> <what> (got <value>)" unless `cond`."""
    if not cond:
        raise ConfigError(f"{key} {what} (got {value!r})")


def env_error(e: ValueError) -> ConfigError:
    """The env's own refusal (`PursuitEnv.<field>` or `EnvParams.<field>`) as the config key `env.<field>`."""
    return ConfigError(re.sub(r"\b(PursuitEnv|EnvParams)\.", "env.", str(e)))
