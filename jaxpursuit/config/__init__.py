"""The run configuration layer: the typed schema (`schema`), loading `configs/*.yaml` or a saved run's
config with `key=value` overrides into one frozen, typed `Config` (`compose`), the training job's
config with resume (`resume`), the value checks (`validation`), the one migration of older
run configs (`migration`), the named presets (`protocols`), the curriculum as data (`curriculum`), the parts
of a config the layers below take (`sections`) and the small CLIs' argument parser (`arguments`). Asks
nothing of the machine.

`env.<field>` covers both the env's static options (shapes, modes: `PursuitEnv` arguments) and every
`EnvParams` field (traced values); `static_env_options` and `env_param_values` split them again.
"""

from jaxpursuit.config.compose import CONFIG_DIR, as_dict, defaults, flat, load, to_yaml
from jaxpursuit.config.errors import ConfigError, need
from jaxpursuit.config.resolved import Config
from jaxpursuit.config.resume import RESUMABLE_KEYS, SAVED_CONFIG, training_config
from jaxpursuit.config.schema import AGENTS, SWEEPABLE
from jaxpursuit.config.sections import (
           SPLITS,
           TEST,
           VALIDATION,
           check_chunks,
           env_param_values,
           episode_set,
           stage_chunks,
           static_env_options,
           sweep_values,
)

__all__ = ["AGENTS", "CONFIG_DIR", "RESUMABLE_KEYS", "SAVED_CONFIG", "SPLITS", "SWEEPABLE", "TEST", "VALIDATION",
           "Config", "ConfigError", "as_dict", "check_chunks", "defaults", "env_param_values", "episode_set", "flat",
           "load", "need", "stage_chunks",
           "static_env_options", "sweep_values", "to_yaml", "training_config"]
