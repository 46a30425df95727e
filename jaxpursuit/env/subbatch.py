"""`fn(operand)` where a per-env predicate holds, computed for those envs alone under a vmap.

Under `jax.vmap` a `lax.cond` with a batched predicate becomes a select that runs both branches for
every env. The env has work that few envs need at any one step (a fresh episode for the envs that
ended: the auto-reset), so `where_some` carries a batching rule that gathers the envs whose
predicate holds into a sub-batch of a fixed size, runs `fn` on it and puts the results back in place.
If more envs need it at once than the sub-batch holds, `fn` runs for all of them and a select keeps
the right rows: the answer is the same either way, only the cost differs.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp


def _pick(mask: jax.Array, new: Any, old: Any) -> Any:
    return jax.tree.map(lambda n, o: jnp.where(mask.reshape(mask.shape + (1,) * (o.ndim - mask.ndim)), n, o), new, old)


def compact(pred: jax.Array, cap: int) -> tuple[jax.Array, jax.Array]:
    """(idx, rank): idx (cap,) the indices of the first `cap` entries of the 1-d `pred` that hold, in
    order (len(pred) where fewer hold), and rank each entry's count of true entries before it. A binary
    search on the running count: on a CPU `jnp.nonzero(size=...)` costs about twice as much."""
    count = jnp.cumsum(pred)
    idx = jnp.searchsorted(count, jnp.arange(1, cap + 1, dtype=count.dtype), side="left")
    return idx, count - 1


def _conditional(fn: Callable[[Any], Any], rule: Callable[..., Any]) -> Callable[..., Any]:
    """`run(pred, operand, default)`: a `lax.cond` unbatched; under vmap `rule(axis_size, pred, operand,
    o_b, axes, default)` with the predicate and default broadcast to the batch (o_b: which operand
    leaves are batched; axes: their vmap in_axes)."""

    @jax.custom_batching.custom_vmap
    def run(pred, operand, default):
        return jax.lax.cond(pred, fn, lambda _: default, operand)

    @run.def_vmap
    def run_batched(axis_size, in_batched, pred, operand, default):
        p_b, o_b, d_b = in_batched
        if not p_b:
            pred = jnp.broadcast_to(pred, (axis_size,))
        default = jax.tree.map(lambda x, b: x if b else jnp.broadcast_to(x, (axis_size, *x.shape)), default, d_b)
        axes = jax.tree.map(lambda b: 0 if b else None, o_b)
        out = rule(axis_size, pred, operand, o_b, axes, default)
        return out, jax.tree.map(lambda _: True, out)

    return run


def where_some(pred: jax.Array, fn: Callable[[Any], Any], default: Any, operand: Any, divisor: int = 8) -> Any:
    """`fn(operand)` if `pred` else `default` (a pytree of `fn`'s output structure). Under vmap `fn`
    runs on a gathered batch of ceil(envs / divisor) envs, skipped when no env needs it, and on all
    envs in a step where more than that many do."""

    def rule(axis_size, pred, operand, o_b, axes, default):
        def batched_fn(op, size):
            return jax.vmap(fn, in_axes=(axes,), axis_size=size)(op)

        cap = -(-axis_size // divisor)
        idx, rank = compact(pred, cap)
        count = rank[-1] + 1
        src = jnp.minimum(idx, axis_size - 1)
        sub = jax.tree.map(lambda x, b: x[src] if b else x, operand, o_b)

        def some():
            return batched_fn(sub, cap)

        def none():
            # with no env selected every slot below is -1, so these values are never read
            return jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), jax.eval_shape(some))

        # The conditional both skips `fn` when no env needs it and makes XLA materialise its results once
        # rather than fuse their producers (a reset's hash of its key, say) into each consumer; XLA drops
        # an optimization_barrier there.
        done = jax.lax.cond(count > 0, some, none)
        # Gather-and-select rather than scatter: a scatter into state carried by a scan makes XLA
        # copy the whole array, the select passes over it once.
        slot = jnp.where(pred & (rank < cap), rank, -1)
        out = _pick(slot >= 0, jax.tree.map(lambda d: d[jnp.maximum(slot, 0)], done), default)

        def overflow(out):
            return _pick(pred & (rank >= cap), batched_fn(operand, axis_size), out)

        return jax.lax.cond(count > cap, overflow, lambda o: o, out)

    return _conditional(fn, rule)(pred, operand, default)


def in_rounds(pred: jax.Array, fn: Callable[[Any], Any], default: Any, operand: Any, divisor: int = 4) -> Any:
    """`where_some` with `fn` traced once: under vmap `fn` runs on gathered batches of ceil(envs /
    divisor) envs, as many rounds as the envs that need it take (none where none does), never on the
    whole batch. For a large `fn` nested in another: each nesting level compiles one copy, not two."""

    def rule(axis_size, pred, operand, o_b, axes, default):
        cap = -(-axis_size // divisor)
        rounds_max = -(-axis_size // cap)
        idx, rank = compact(pred, rounds_max * cap)
        count = rank[-1] + 1
        src = jnp.minimum(idx, axis_size - 1)
        shapes = jax.eval_shape(lambda op: jax.vmap(fn, in_axes=(axes,), axis_size=cap)(op),
                                jax.tree.map(lambda x, b: x[:cap] if b else x, operand, o_b))
        buf = jax.tree.map(lambda s: jnp.zeros((rounds_max * cap, *s.shape[1:]), s.dtype), shapes)

        def one_round(r, buf):
            rows = jax.lax.dynamic_slice_in_dim(src, r * cap, cap)
            sub = jax.tree.map(lambda x, b: x[rows] if b else x, operand, o_b)
            done = jax.vmap(fn, in_axes=(axes,), axis_size=cap)(sub)
            return jax.tree.map(lambda b, d: jax.lax.dynamic_update_slice_in_dim(b, d, r * cap, 0), buf, done)

        buf = jax.lax.fori_loop(0, -(-count // cap), one_round, buf)
        # gather-and-select, as `where_some`: each env that needs it reads its row of the rounds' results
        return _pick(pred, jax.tree.map(lambda b: b[jnp.clip(rank, 0, rounds_max * cap - 1)], buf), default)

    return _conditional(fn, rule)(pred, operand, default)


def min_over_groups(needed: jax.Array, fn: Callable[[Any, Any], Any], groups: Any, shared: Any,
                    divisor: int = 1) -> Any:
    """The elementwise min of `fn(group, shared)` over the groups g with `needed[g]` (+inf where none),
    `groups` a pytree of leaves with a leading axis of len(needed) and `fn`'s outputs float arrays. Under
    vmap over envs each (env, group) pair that is needed is one item of a work list, g-major, run in rounds
    of ceil(envs / divisor) items with `fn` traced once: with group 0 needed by every env and the others
    by few, as many rounds as group 0 takes and, where any env needs more, the rounds its extra items
    take."""

    def one(g, acc, groups, shared):
        out = fn(jax.tree.map(lambda x: x[g], groups), shared)
        return jax.tree.map(jnp.minimum, acc, out)

    def init(groups, shared):
        shapes = jax.eval_shape(fn, jax.tree.map(lambda x: x[0], groups), shared)
        return jax.tree.map(lambda s: jnp.full(s.shape, jnp.inf, s.dtype), shapes)

    @jax.custom_batching.custom_vmap
    def run(needed, groups, shared):
        def body(g, acc):
            return jax.lax.cond(needed[g], lambda a: one(g, a, groups, shared), lambda a: a, acc)

        return jax.lax.fori_loop(0, needed.shape[0], body, init(groups, shared))

    @run.def_vmap
    def run_batched(axis_size, in_batched, needed, groups, shared):
        n_b, g_b, s_b = in_batched
        n_groups = needed.shape[-1]
        needed = needed if n_b else jnp.broadcast_to(needed, (axis_size, n_groups))
        g_axes = jax.tree.map(lambda b: 0 if b else None, g_b)
        s_axes = jax.tree.map(lambda b: 0 if b else None, s_b)
        cap = -(-axis_size // divisor)
        items = n_groups * axis_size
        rounds_max = -(-items // cap)
        idx, _ = compact(needed.T.reshape(-1), rounds_max * cap)  # g-major: item g * envs + env
        count = jnp.sum(needed)
        item_fn = jax.vmap(lambda g, grp, sh: fn(jax.tree.map(lambda x: x[g], grp), sh), in_axes=(0, g_axes, s_axes))
        first = jax.tree.map(lambda x, b: x[:cap] if b else x, groups, g_b)
        shapes = jax.eval_shape(item_fn, jnp.zeros(cap, jnp.int32), first,
                                jax.tree.map(lambda x, b: x[:cap] if b else x, shared, s_b))
        acc = jax.tree.map(lambda s: jnp.full((axis_size, *s.shape[1:]), jnp.inf, s.dtype), shapes)

        def one_round(r, acc):
            rows = jax.lax.dynamic_slice_in_dim(idx, r * cap, cap)
            env = rows % axis_size
            g = jnp.minimum(rows // axis_size, n_groups - 1)
            grp = jax.tree.map(lambda x, b: x[env] if b else x, groups, g_b)
            sh = jax.tree.map(lambda x, b: x[env] if b else x, shared, s_b)
            done = item_fn(g, grp, sh)
            # items past the count (idx = items) scatter nowhere
            target = jnp.where(rows < items, rows % axis_size, axis_size)
            return jax.tree.map(lambda a, d: a.at[target].min(d, mode="drop"), acc, done)

        acc = jax.lax.fori_loop(0, -(-count // cap), one_round, acc)
        return acc, jax.tree.map(lambda _: True, acc)

    return run(needed, groups, shared)
