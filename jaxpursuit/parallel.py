"""Data parallelism over local devices with JAX's own sharding (`train.devices`): a one-axis `Mesh`
named "envs"; the runner's per-env arrays are split along their env axis, everything else (networks,
optimisers, replay buffer, keys, counters) is replicated, and each SAC batch is constrained to be
split along its batch axis, so XLA's SPMD partitioner gives every device its share of the env steps
and of each gradient and all-reduces the gradients. No hand-written communication; one device is
the plain program."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

AXIS = "envs"
PER_ENV = ("env_state", "obs", "ep_return", "ep_length", "ep_advantage_steps", "ep_advantage")  # RunnerState fields


def make_mesh(devices: int) -> Mesh:
    return Mesh(np.asarray(jax.local_devices()[:devices]), (AXIS,))


def runner_shardings(runner: Any, mesh: Mesh) -> Any:
    """Shardings for a runner with a leading seed axis: per-env fields split on axis 1, the rest replicated."""
    split, whole = NamedSharding(mesh, P(None, AXIS)), NamedSharding(mesh, P())
    fields = {name: jax.tree.map(lambda _, s=(split if name in PER_ENV else whole): s, getattr(runner, name))
              for name in runner.__dataclass_fields__}
    return runner.replace(**fields)


def replicated(tree: Any, mesh: Mesh) -> Any:
    return jax.tree.map(lambda _: NamedSharding(mesh, P()), tree)


def batch_constraint(mesh: Mesh) -> Callable[[Any], Any]:
    """Inside the jitted update: split a sampled batch along its first axis across the devices."""
    sharding = NamedSharding(mesh, P(AXIS))
    return lambda batch: jax.tree.map(lambda x: jax.lax.with_sharding_constraint(x, sharding), batch)
