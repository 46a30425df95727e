"""Broad phase: each car keeps copies of its nearest M obstacles, so that its short-range passes
(collision, B's avoidance field) visit M obstacles instead of all K.

A car's `Nearby` set was chosen at an anchor point p0: the M obstacles of least `lower_bounds` there,
and `guard`, the least lower bound among the rest. A lower bound is the distance to the obstacle's
bounding circle, |p - c| - (er + |(ex, ey)|), never more than the signed distance to the obstacle, and
it falls by at most |p - p0| as the car moves from p0 to p. So at p every obstacle left out is at a
signed distance of at least guard - |p - p0|, and a pass that only counts obstacles closer than a
reach r gives the same answer from the kept set as from all K whenever guard - |p - p0| > r
(`covers`). The env checks that at every step: where it fails the car's set is chosen afresh
(`maintain`, for the envs that need it alone), and where it still fails (more than M obstacles within
reach, a crowded scene) that env's passes run over all K obstacles. Exact, then, at any speed and
any refresh interval; the interval only decides the cost.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxpursuit.env import subbatch
from jaxpursuit.env.scene import Obstacles

# Slack (m) on the cover test, far above float32 rounding of distances in the arena.
MARGIN = 0.01
# A set that does not cover its car even when fresh is chosen again only after the car has moved
# this far (m) from where it was chosen: at the same spot the same M would come back.
MIN_MOVE = 1.0


@struct.dataclass
class Nearby:
    """One car's kept obstacles (M slots, copies of `Obstacles` entries), the anchor (x0, y0) where they
    were chosen and `guard`, a lower bound there on the signed distance of every obstacle left out."""

    obstacles: Obstacles
    x0: jax.Array
    y0: jax.Array
    guard: jax.Array


def lower_bounds(obstacles: Obstacles, px: jax.Array, py: jax.Array) -> jax.Array:
    """(K,) distance from a point to each obstacle's bounding circle: at most its signed distance;
    about 1e30 for an unused slot."""
    o = obstacles
    gx, gy = px - o.cx, py - o.cy
    return jnp.sqrt(gx * gx + gy * gy) - (o.er + jnp.sqrt(o.ex * o.ex + o.ey * o.ey))


def select(obstacles: Obstacles, px: jax.Array, py: jax.Array, m: int) -> Nearby:
    """The m obstacles of least lower bound at (px, py), and the guard of the rest (m < K)."""
    neg, idx = jax.lax.top_k(-lower_bounds(obstacles, px, py), m + 1)
    kept = jax.tree.map(lambda a: a[idx[:m]], obstacles)
    return Nearby(obstacles=kept, x0=px, y0=py, guard=-neg[m])


def covers(near: Nearby, px: jax.Array, py: jax.Array, reach: jax.Array) -> jax.Array:
    """Whether no obstacle outside `near` lies within `reach` of (px, py)."""
    gx, gy = px - near.x0, py - near.y0
    return near.guard - jnp.sqrt(gx * gx + gy * gy) > reach + MARGIN


def maintain(near: Nearby, obstacles: Obstacles, px: jax.Array, py: jax.Array, reach: jax.Array) -> Nearby:
    """`near`, or a fresh set chosen at (px, py) where it no longer covers `reach` there and the car has
    moved at least MIN_MOVE since it was chosen (under vmap, for those envs alone)."""
    gx, gy = px - near.x0, py - near.y0
    stale = ~covers(near, px, py, reach) & (gx * gx + gy * gy >= MIN_MOVE * MIN_MOVE)
    m = near.obstacles.count
    return subbatch.where_some(stale, lambda op: select(*op, m), near, (obstacles, px, py))
