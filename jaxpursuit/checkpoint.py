"""Orbax checkpoints of the whole runner state (networks, optimisers, alpha, targets, buffer, envs, RNG,
counters) plus a JSON record of the host loop's position.

Orbax writes each step into a temporary directory and renames it when complete, so a run killed
mid-save leaves the previous checkpoint as the latest; `latest_step` only ever sees complete ones.
Typed PRNG keys are stored as their raw key data and re-wrapped on restore.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import orbax.checkpoint as ocp


def _is_key(x: Any) -> bool:
    return isinstance(x, jax.Array | jax.ShapeDtypeStruct) and jnp.issubdtype(x.dtype, jax.dtypes.prng_key)


def _to_storable(tree: Any) -> Any:
    return jax.tree.map(lambda x: jax.random.key_data(x) if _is_key(x) else x, tree)


def _abstract(template: Any) -> Any:
    def leaf(x):
        sharding = getattr(x, "sharding", None)  # restored onto the template's devices (a mesh's, if given)
        if _is_key(x):
            x = jax.eval_shape(jax.random.key_data, x)
        return jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=sharding)

    return jax.tree.map(leaf, template)


def _from_storable(tree: Any, template: Any) -> Any:
    return jax.tree.map(lambda x, t: jax.random.wrap_key_data(x) if _is_key(t) else x,
                        tree, template)


class Checkpointer:
    """Numbered checkpoints under `directory`, keeping the `keep` most recent (None: all)."""

    def __init__(self, directory: str | Path, keep: int | None = 2) -> None:
        self.directory = Path(directory).resolve()
        options = ocp.CheckpointManagerOptions(max_to_keep=keep, enable_async_checkpointing=False, create=True)
        self._manager = ocp.CheckpointManager(self.directory, options=options, item_names=("state", "meta"))

    def latest_step(self) -> int | None:
        return self._manager.latest_step()

    def all_steps(self) -> list[int]:
        return list(self._manager.all_steps())

    def save(self, step: int, state: Any, meta: dict) -> None:
        """Write `state` (a pytree of arrays) and `meta` (JSON) as checkpoint `step`; returns when durable."""
        self._manager.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(_to_storable(state)),
                                                         meta=ocp.args.JsonSave(meta)), force=True)
        self._manager.wait_until_finished()

    def restore(self, template: Any, step: int | None = None) -> tuple[Any, dict]:
        """Checkpoint `step` (default: the latest) as a pytree shaped like `template`, and its meta."""
        step = self.latest_step() if step is None else step
        if step is None:
            raise FileNotFoundError(f"no complete checkpoint under {self.directory}")
        out = self._manager.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(_abstract(template)),
                                                                  meta=ocp.args.JsonRestore()))
        return _from_storable(out["state"], template), dict(out["meta"])

    def close(self) -> None:
        self._manager.close()
