"""Orbax checkpoints of the whole runner state (networks, optimisers, alpha, targets, buffer, envs, RNG,
counters) plus a JSON record of the host loop's position.

Orbax writes each step into a temporary directory and renames it when complete, so a run killed
mid-save leaves the previous checkpoint as the latest; `latest_step` only ever sees complete ones.
Typed PRNG keys are stored as their raw key data and re-wrapped on restore.

A restore is checked three ways, each failure a `CheckpointError` that says what and where: the
stored arrays' names, shapes and dtypes against the template (a checkpoint of another config: the
first differing array is named), orbax's own reading (a truncated or missing file), and a CRC-32 of
every array taken at save time (a file changed in place, which orbax would read without a word).
Only a failed read of the stored data or a failed checksum is called damage (with the advice to delete
the step); a read that may be transient (I/O, permissions, time-outs) is a `CheckpointError` that leaves
the checkpoint alone, and any other error (out of memory, a sharding or template bug) propagates as it is.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import json
import re
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp

CHECKSUMS = "_crc32"  # the meta entry holding each array's checksum (absent in older checkpoints)


class CheckpointError(ValueError):
    """A checkpoint that does not fit the run's config, or cannot be read back as it was written."""


# TensorStore's status codes: of the data itself (missing, cut short, undecodable), and of the way to it.
_DAMAGE_CODES = re.compile(r"\b(OUT_OF_RANGE|DATA_LOSS|NOT_FOUND|INVALID_ARGUMENT|FAILED_PRECONDITION)\b|corrupt",
                           re.IGNORECASE)
_TRANSIENT_CODES = re.compile(r"\b(UNAVAILABLE|DEADLINE_EXCEEDED|PERMISSION_DENIED|ABORTED|UNKNOWN)\b")


def read_failure(error: BaseException) -> str | None:
    """"damaged" where `error` (or what caused it) says the stored data is missing, cut or undecodable;
    "transient" where the read itself failed (I/O, permissions, a time-out); None for anything else."""
    chain, e = [], error
    while e is not None and len(chain) < 8:
        chain.append(e)
        e = e.__cause__ or e.__context__
    for e in chain:
        if isinstance(e, json.JSONDecodeError | FileNotFoundError | IsADirectoryError):
            return "damaged"
        if isinstance(e, KeyError) and ("not found in the checkpoint" in str(e) or "Unknown key" in str(e)):
            return "damaged"  # an item's directory is gone
        if _DAMAGE_CODES.search(str(e)) and ("rror reading" in str(e) or "rror decoding" in str(e)):
            return "damaged"
    for e in chain:
        if isinstance(e, OSError) or (_TRANSIENT_CODES.search(str(e)) and "rror reading" in str(e)):
            return "transient"
    return None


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


def _describe(e: BaseException) -> str:
    first = str(e).splitlines()[0].split(" See full TensorStore details")[0] if str(e) else ""
    return f"{type(e).__name__}: {first}"[:300]


def _name(path: tuple) -> str:
    parts = []
    for k in path:
        for attr in ("name", "key", "idx"):  # GetAttrKey (dataclass field), DictKey, SequenceKey
            if hasattr(k, attr):
                parts.append(str(getattr(k, attr)))
                break
    return ".".join(parts)


def _named(tree: Any) -> dict[str, Any]:
    return {_name(p): x for p, x in jax.tree_util.tree_flatten_with_path(tree)[0]}


def checksums(tree: Any) -> dict[str, int] | None:
    """CRC-32 of each array's bytes, by name; None where arrays span other processes (each process
    holds only its shards, so no one of them can checksum the whole)."""
    named = _named(tree)
    if any(not x.is_fully_addressable for x in named.values() if isinstance(x, jax.Array)):
        return None
    return {k: zlib.crc32(np.ascontiguousarray(np.asarray(x)).view(np.uint8)) for k, x in named.items()}


@functools.cache
def _malloc_trim() -> Any:
    try:
        return ctypes.CDLL(None).malloc_trim  # glibc's; absent on macOS, Windows and musl
    except (AttributeError, OSError):
        return None


def release_free_memory() -> bool:
    """Hand the C heap's free pages back to the OS (glibc's `malloc_trim`); False where there is none.

    A save allocates and frees hundreds of MB of host buffers on orbax's and tensorstore's threads, and
    glibc keeps what they free in per-thread arenas: without this the resident set of a long run crept
    from ~1.1 GB to ~1.25 GB over its first ~50 saves at the default config, with it it stays at ~0.7 GB
    (`python -m bench.memory`)."""
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True


def _check_fits(where: Path, stored: dict[str, Any], wanted: dict[str, Any]) -> None:
    """Refuse, naming the first differing array, a checkpoint whose arrays are not the template's."""
    missing, extra = sorted(set(wanted) - set(stored)), sorted(set(stored) - set(wanted))
    if missing or extra:
        what = (f"lacks {missing[0]}" if missing else f"holds {extra[0]}, which this config has not") + (
            f" ({len(missing)} missing, {len(extra)} unexpected arrays)")
        raise CheckpointError(f"checkpoint {where} was written by another config: it {what}")
    for k, w in wanted.items():
        s = stored[k]
        if tuple(s.shape) != tuple(w.shape) or np.dtype(s.dtype) != np.dtype(w.dtype):
            raise CheckpointError(f"checkpoint {where} was written by another config: {k} is {s.dtype}"
                                  f"{list(s.shape)} there and {w.dtype}{list(w.shape)} here (network sizes, "
                                  "observation mode, rays, obstacles, envs, buffer or seeds differ)")


class Checkpointer:
    """Numbered checkpoints under `directory`, keeping the `keep` most recent (None: all)."""

    def __init__(self, directory: str | Path, keep: int | None = 2, create: bool = True) -> None:
        """`create=False` for a reader: a directory that is not there stays so (and holds no steps)."""
        self.directory = Path(directory).resolve()
        options = ocp.CheckpointManagerOptions(max_to_keep=keep, enable_async_checkpointing=False, create=create)
        handlers = {"state": ocp.StandardCheckpointHandler(), "meta": ocp.JsonCheckpointHandler()}  # for metadata
        self._manager = ocp.CheckpointManager(self.directory, options=options, item_handlers=handlers)

    def latest_step(self) -> int | None:
        return self._manager.latest_step()

    def all_steps(self) -> list[int]:
        return list(self._manager.all_steps())

    def save(self, step: int, state: Any, meta: dict) -> None:
        """Write `state` (a pytree of arrays) and `meta` (JSON) as checkpoint `step`; returns when durable."""
        storable = _to_storable(state)
        meta = {**meta, CHECKSUMS: checksums(storable)}
        if step in self._manager.all_steps():  # written before a kill, now again by the resumed run
            self._manager.delete(step)
        self._manager.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(storable),
                                                         meta=ocp.args.JsonSave(meta)), force=True)
        self._manager.wait_until_finished()
        release_free_memory()

    def restore(self, template: Any, step: int | None = None, partial: bool = False) -> tuple[Any, dict]:
        """Checkpoint `step` (default: the latest) as a pytree shaped like `template`, and its meta;
        CheckpointError if it holds other arrays than `template` or does not read back as written.
        `partial`: `template` may name a part of what was stored (e.g. the actor alone), and only that
        part is read."""
        step = self.latest_step() if step is None else step
        if step is None:
            raise FileNotFoundError(f"no complete checkpoint under {self.directory}")
        if step not in self.all_steps():  # not there at all: nothing to call damaged
            raise CheckpointError(f"checkpoint {self.directory / str(step)} does not exist; the steps there are "
                                  f"{self.all_steps()}")
        abstract = _abstract(template)
        with self._reading(step):
            stored = self._manager.item_metadata(step)["state"]
        if stored is None:
            raise self._damaged(step, "its state is missing")
        stored, wanted = _named(stored), _named(abstract)
        if partial:
            stored = {k: v for k, v in stored.items() if k in wanted}
        _check_fits(self.directory / str(step), stored, wanted)
        with self._reading(step):
            if partial:
                reader = ocp.PyTreeCheckpointer()
                try:
                    state = reader.restore(
                        self.directory / str(step) / "state",
                        args=ocp.args.PyTreeRestore(item=abstract, partial_restore=True,
                                                    restore_args=ocp.checkpoint_utils.construct_restore_args(abstract)))
                finally:
                    reader.close()
                meta = self._manager.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore()))["meta"]
            else:
                out = self._manager.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract),
                                                                          meta=ocp.args.JsonRestore()))
                state, meta = out["state"], out["meta"]
        meta = dict(meta)
        expected = meta.pop(CHECKSUMS, None)
        found = None if expected is None else checksums(state)  # older checkpoints have none
        if found is not None:
            changed = [k for k in found if expected.get(k) != found[k]]
            if changed:
                raise self._damaged(step, f"{len(changed)} array(s) differ from what was written "
                                    f"(checksum), first {changed[0]}")
        return _from_storable(state, template), meta

    @contextlib.contextmanager
    def _reading(self, step: int) -> Iterator[None]:
        """Name the step and what to do where orbax fails to read it: damage, or a read to try again."""
        try:
            yield
        except Exception as e:
            kind = read_failure(e)
            if kind == "damaged":
                raise self._damaged(step, e) from None
            if kind == "transient":
                raise CheckpointError(f"checkpoint {self.directory / str(step)} could not be read "
                                      f"({_describe(e)}); this need not be damage: it was left as it is, "
                                      "try again once the file system answers") from e
            raise

    def _damaged(self, step: int, why: object) -> CheckpointError:
        where = self.directory / str(step)
        if isinstance(why, BaseException):
            why = _describe(why)
        earlier = [s for s in self.all_steps() if s < step]
        hint = (f"delete {where} to resume from the checkpoint before it ({self.directory / str(earlier[-1])})"
                if earlier else "no earlier checkpoint is left; start a new run.name")
        return CheckpointError(f"checkpoint {where} is truncated or corrupted ({why}); {hint}")

    def close(self) -> None:
        self._manager.close()
