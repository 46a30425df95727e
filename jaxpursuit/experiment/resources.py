"""What a config asks of this machine (devices, processes, memory): the one place that asks, checked before
anything compiles."""

from __future__ import annotations

import os

import jax

from jaxpursuit import config
from jaxpursuit.config.resolved import Config
from jaxpursuit.config.schema import DistConfig
from jaxpursuit.experiment import factories, parallel


def device_count(devices: int | str, dist: DistConfig) -> int:
    """How many devices train.devices (`devices`) asks for ("auto": all of them, over every process of a
    multi-process run); refused naming the key. Joins the processes of `dist` first (once)."""
    parallel.initialize(dist)
    value, available = devices, jax.device_count()
    if value == "auto":
        return available
    config.need(1 <= value <= available, "train.devices",
                f"must be 'auto' or a whole number from 1 to the {available} device(s)", value)
    config.need(jax.process_count() == 1 or value == available, "train.devices",
                f"must be 'auto' or all {available} devices of the {jax.process_count()} processes", value)
    return value


def check_resources(cfg: Config) -> None:
    """What the config asks of this machine, checked before anything compiles (ConfigError naming the
    key): the devices and processes of train.devices and dist, and on CPU the replay buffer's memory."""
    n_dev = device_count(cfg.train.devices, cfg.dist)
    t, s = cfg.train, cfg.sac
    config.need(t.num_envs % n_dev == 0, "train.num_envs", f"must be a multiple of train.devices={n_dev} (each "
                "device steps its share of the envs)", t.num_envs)
    config.need(s.batch_size % n_dev == 0, "sac.batch_size", f"must be a multiple of train.devices={n_dev} (each "
                "device takes its share of the batch)", s.batch_size)
    if jax.default_backend() != "cpu":  # an accelerator's own out-of-memory error names the allocation
        return
    env = factories.make_env(cfg.env)
    per_transition = 4 * (2 * env.obs_size + env.action_size + 2)  # obs, next_obs, action, reward, terminated
    need = cfg.seeds * t.buffer_size * per_transition
    have = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    config.need(need < have, "train.buffer_size", f"needs {need / 2**30:.1f} GiB of replay buffer (seeds x "
                f"buffer_size x {per_transition} B), more than this machine's {have / 2**30:.1f} GiB of memory",
                t.buffer_size)
