"""Analytic geometry: ray casts against circles, oriented boxes and the arena walls; signed distances.

Each function takes one ray or point (scalars) and the whole static-size obstacle set as
structure-of-arrays (K,) leaves, so there is no Python loop over obstacles and XLA vectorises over
obstacles and envs (an array-of-structs (K, 2) layout runs about 7x slower on CPU). Callers vmap over
rays, cars and envs.

A circle keeps its radius in ``hx``; a box keeps its half-extents ``hx``, ``hy`` along its own axes,
rotated by (``cos``, ``sin``) of its angle.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

INF = jnp.inf
# Stands in for 1/0 in the slab method: large but finite, so 0 * _BIG stays 0 and never NaN.
_BIG = 1e30
_EPS = 1e-9


def to_local(x: jax.Array, y: jax.Array, cos: jax.Array, sin: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Rotate world vector (x, y) into the frame whose x axis is (cos, sin)."""
    return cos * x + sin * y, -sin * x + cos * y


def ray_circles(ox, oy, dx, dy, cx, cy, r) -> jax.Array:
    """Distance along the unit ray (o, d) to each circle: 0 if o is inside, inf on a miss."""
    rx, ry = ox - cx, oy - cy
    b = rx * dx + ry * dy
    c = rx * rx + ry * ry - r * r
    disc = b * b - c
    t = -b - jnp.sqrt(jnp.maximum(disc, 0.0))
    hit = (disc >= 0.0) & (t >= 0.0)
    return jnp.where(c <= 0.0, 0.0, jnp.where(hit, t, INF))


def _inverse(d: jax.Array) -> jax.Array:
    return jnp.where(jnp.abs(d) < _EPS, jnp.where(d < 0.0, -_BIG, _BIG), 1.0 / jnp.where(d == 0.0, 1.0, d))


def ray_boxes(ox, oy, dx, dy, cx, cy, hx, hy, cos, sin) -> jax.Array:
    """Distance along the unit ray (o, d) to each oriented box, slab method in the box's frame."""
    lx, ly = to_local(ox - cx, oy - cy, cos, sin)
    ldx, ldy = to_local(dx, dy, cos, sin)
    ix, iy = _inverse(ldx), _inverse(ldy)
    tx1, tx2 = (-hx - lx) * ix, (hx - lx) * ix
    ty1, ty2 = (-hy - ly) * iy, (hy - ly) * iy
    t_near = jnp.maximum(jnp.minimum(tx1, tx2), jnp.minimum(ty1, ty2))
    t_far = jnp.minimum(jnp.maximum(tx1, tx2), jnp.maximum(ty1, ty2))
    inside = (jnp.abs(lx) <= hx) & (jnp.abs(ly) <= hy)
    hit = (t_near <= t_far) & (t_far >= 0.0)
    return jnp.where(inside, 0.0, jnp.where(hit, jnp.maximum(t_near, 0.0), INF))


def ray_walls(ox, oy, dx, dy, x_min, x_max, y_min, y_max) -> jax.Array:
    """Distance along the unit ray from inside the arena to its boundary; 0 if o is outside."""
    tx = jnp.where(dx > _EPS, (x_max - ox) / jnp.where(dx > _EPS, dx, 1.0),
                   jnp.where(dx < -_EPS, (x_min - ox) / jnp.where(dx < -_EPS, dx, -1.0), INF))
    ty = jnp.where(dy > _EPS, (y_max - oy) / jnp.where(dy > _EPS, dy, 1.0),
                   jnp.where(dy < -_EPS, (y_min - oy) / jnp.where(dy < -_EPS, dy, -1.0), INF))
    inside = (ox >= x_min) & (ox <= x_max) & (oy >= y_min) & (oy <= y_max)
    return jnp.where(inside, jnp.minimum(tx, ty), 0.0)


def box_sdf(px, py, cx, cy, hx, hy, cos, sin) -> jax.Array:
    """Signed distance from a point to each oriented box (negative inside)."""
    lx, ly = to_local(px - cx, py - cy, cos, sin)
    qx, qy = jnp.abs(lx) - hx, jnp.abs(ly) - hy
    outside = jnp.sqrt(jnp.maximum(qx, 0.0) ** 2 + jnp.maximum(qy, 0.0) ** 2)
    return outside + jnp.minimum(jnp.maximum(qx, qy), 0.0)


def rounded_box_sdf(px, py, cx, cy, ex, ey, er, cos, sin) -> jax.Array:
    """Signed distance to each rounded box: a box of half-extents (ex, ey) grown by er. A circle is
    the case ex = ey = 0, er = r; a box the case er = 0; so one formula serves both kinds."""
    return box_sdf(px, py, cx, cy, ex, ey, cos, sin) - er


def rounded_box_sdf_normal(px, py, cx, cy, ex, ey, er, cos, sin):
    """`rounded_box_sdf` and its gradient: (distance, nx, ny), n the unit outward normal of the nearest
    surface (for a circle, the direction from its centre)."""
    lx, ly = to_local(px - cx, py - cy, cos, sin)
    qx, qy = jnp.abs(lx) - ex, jnp.abs(ly) - ey
    mx, my = jnp.maximum(qx, 0.0), jnp.maximum(qy, 0.0)
    out2 = mx * mx + my * my
    inv = jax.lax.rsqrt(jnp.maximum(out2, 1e-12))
    sx, sy = jnp.where(lx < 0.0, -1.0, 1.0), jnp.where(ly < 0.0, -1.0, 1.0)
    outside = out2 > 0.0
    gx = jnp.where(outside, sx * mx * inv, jnp.where(qx >= qy, sx, 0.0))
    gy = jnp.where(outside, sy * my * inv, jnp.where(qx >= qy, 0.0, sy))
    d = out2 * inv + jnp.minimum(jnp.maximum(qx, qy), 0.0) - er
    return d, cos * gx - sin * gy, sin * gx + cos * gy


def wall_clearance(px, py, x_min, x_max, y_min, y_max) -> jax.Array:
    """Distance from a point to the nearest arena wall (negative outside)."""
    return jnp.minimum(jnp.minimum(px - x_min, x_max - px), jnp.minimum(py - y_min, y_max - py))
