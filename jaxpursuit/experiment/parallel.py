"""Data parallelism over devices and hosts with JAX's own sharding (`train.devices`, `dist`): a one-axis `Mesh`
named "envs"; the runner's per-env arrays are split along their env axis, everything else (networks,
optimisers, replay buffer, keys, counters) is replicated, and each SAC batch is constrained to be
split along its batch axis, so XLA's SPMD partitioner gives every device its share of the env steps
and of each gradient and all-reduces the gradients. No hand-written communication; one device is
the plain program. Several processes (hosts) join with `jax.distributed.initialize` (`dist.*`); the mesh
then spans every process's devices, each process runs the same program on its share, and process 0
alone writes the run's files (orbax checkpoints are written by all, as orbax requires)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, SingleDeviceSharding
from jax.sharding import PartitionSpec as P

AXIS = "envs"
PER_ENV = ("env_state", "obs", "ep_return", "ep_length", "ep_advantage_steps", "ep_advantage")  # RunnerState fields


def initialize(dist: Any) -> None:
    """Join the processes of a multi-process run (`dist.num_processes` > 1 or "auto") with
    `jax.distributed.initialize`, once, before any computation; nothing for one process. On CPU the
    cross-process collectives go through gloo."""
    if dist.num_processes == 1 or jax.distributed.is_initialized():
        return
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    if dist.num_processes == "auto":
        jax.distributed.initialize()
    else:
        jax.distributed.initialize(coordinator_address=dist.coordinator, num_processes=dist.num_processes,
                                   process_id=dist.process_id)


def is_primary() -> bool:
    """Whether this process writes the run's files (process 0; the only one of a one-process run)."""
    return jax.process_index() == 0


def make_mesh(devices: int) -> Mesh:
    """A mesh over the first `devices` devices: of every process in a multi-process run."""
    return Mesh(np.asarray(jax.devices()[:devices]), (AXIS,))


def runner_shardings(runner: Any, mesh: Mesh) -> Any:
    """Shardings for a runner with a leading seed axis: per-env fields split on axis 1, the rest replicated."""
    split, whole = NamedSharding(mesh, P(None, AXIS)), NamedSharding(mesh, P())
    fields = {name: jax.tree.map(lambda _, s=(split if name in PER_ENV else whole): s, getattr(runner, name))
              for name in runner.__dataclass_fields__}
    return runner.replace(**fields)


def put(tree: Any, shardings: Any) -> Any:
    """`jax.device_put(tree, shardings)`, also where the shardings span other processes' devices: there
    each process holds the whole value (the same on all) and gives the mesh its own devices' parts."""
    if jax.process_count() == 1:
        return jax.device_put(tree, shardings)

    def leaf(x, sharding):
        if isinstance(x, jax.Array) and x.sharding == sharding:
            return x
        if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
            return jax.random.wrap_key_data(leaf(jax.random.key_data(x), sharding), impl=jax.random.key_impl(x))
        host = np.asarray(x)
        return jax.make_array_from_callback(host.shape, sharding, lambda index: host[index])

    return jax.tree.map(leaf, tree, shardings)


def with_shardings(abstract: Any, shardings: Any) -> Any:
    """Shape/dtype structs of `abstract` carrying `shardings` (an orbax restore target on the mesh)."""
    return jax.tree.map(lambda t, s: jax.ShapeDtypeStruct(t.shape, t.dtype, sharding=s), abstract, shardings)


def on_one_device(abstract: Any) -> Any:
    """Shape/dtype structs of `abstract` placed on this process's first device: a restore target that does
    not fall back to the layout the checkpoint was saved with (another run's mesh)."""
    return with_shardings(abstract, jax.tree.map(lambda _: SingleDeviceSharding(jax.local_devices()[0]), abstract))


def committed(tree: Any, mesh: Mesh | None) -> Any:
    """On one device (no `mesh`), `tree` committed to this process's first device, as a restored checkpoint's
    arrays are: a fresh run and a resumed one (or one continued from another run) in one process then call
    each program with the same kind of arguments, which jax.jit serves from one compilation. As it is on a
    mesh (placed there already)."""
    return tree if mesh is not None else jax.device_put(tree, jax.local_devices()[0])


def replicated(tree: Any, mesh: Mesh) -> Any:
    return jax.tree.map(lambda _: NamedSharding(mesh, P()), tree)


def batch_constraint(mesh: Mesh) -> Callable[[Any], Any]:
    """Inside the jitted update: split a sampled batch along its first axis across the devices."""
    sharding = NamedSharding(mesh, P(AXIS))
    return lambda batch: jax.tree.map(lambda x: jax.lax.with_sharding_constraint(x, sharding), batch)
