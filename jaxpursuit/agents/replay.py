"""Device-resident ring buffer of transitions, a pytree that lives inside the jitted training loop.

`add` writes a whole batch (one row per env) at the write position, wrapping around; `sample` draws
uniform indices with `jax.random.randint` over the filled rows (O(batch), never O(capacity)), and the
buffer is never rolled or copied to the host.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

Transition = Any  # a pytree of arrays with a leading batch axis


@struct.dataclass
class ReplayState:
    data: Any  # pytree like a transition, each leaf with leading axis `capacity`
    pos: jax.Array  # int32 next row to write
    size: jax.Array  # int32 rows filled, <= capacity

    @property
    def capacity(self) -> int:
        return jax.tree.leaves(self.data)[0].shape[0]


def init(example: Transition, capacity: int) -> ReplayState:
    """An empty buffer for `capacity` transitions shaped like one row of `example` (no batch axis)."""
    if not isinstance(capacity, int) or capacity < 1:
        raise ValueError(f"replay capacity must be a positive int, got {capacity!r}")
    data = jax.tree.map(lambda x: jnp.zeros((capacity, *jnp.shape(x)), jnp.asarray(x).dtype), example)
    return ReplayState(data=data, pos=jnp.zeros((), jnp.int32), size=jnp.zeros((), jnp.int32))


def add(state: ReplayState, batch: Transition) -> ReplayState:
    """Append a batch of n transitions (leading axis n <= capacity), overwriting the oldest rows."""
    n = jax.tree.leaves(batch)[0].shape[0]
    cap = state.capacity
    if n > cap:
        raise ValueError(f"a batch of {n} transitions does not fit a replay capacity of {cap}")
    idx = (state.pos + jnp.arange(n, dtype=jnp.int32)) % cap
    data = jax.tree.map(lambda buf, x: buf.at[idx].set(x.astype(buf.dtype), unique_indices=True), state.data, batch)
    return ReplayState(data=data, pos=(state.pos + n) % cap, size=jnp.minimum(state.size + n, cap))


def sample(state: ReplayState, key: jax.Array, batch_size: int) -> Transition:
    """`batch_size` transitions drawn uniformly, with replacement, from the filled rows (size must be > 0)."""
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(state.size, 1))
    return jax.tree.map(lambda buf: buf[idx], state.data)
