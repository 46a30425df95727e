"""Per-episode scene: obstacles under a static maximum with a validity mask, the cars' starts, and the
scene queries the env needs (lidar, clearance).

Table 1's "obstacle size (m)" is read as the full extent: a circle's diameter, a box's side. A circle of
size s has radius s/2; a box draws each of its two sides from the range independently.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
from flax import struct

from jaxpursuit.env import fastmath, geometry

if TYPE_CHECKING:
    from jaxpursuit.env.params import EnvParams

# Candidate positions tried per obstacle; the first that keeps clear of both cars' starts wins, and an
# obstacle with no clear candidate is left out (mask False). With the default arena and Table 1's
# largest obstacles (stage VI) that happens to fewer than 1 in 10^4 obstacles.
N_CANDIDATES = 6


# The rounding `er` of an unused slot: its signed distance comes out near 1e30, so it never counts.
_UNUSED = -1e30


@struct.dataclass
class Obstacles:
    """A static-size obstacle set of K slots, stored as structure-of-arrays (K,) leaves for speed.

    Every slot is kept as a rounded box: centre (cx, cy), core half-extents (ex, ey) along its own axes
    rotated by (cos, sin), grown by er. A circle is ex = ey = 0, er = radius; a box er = 0; an unused
    slot er = -1e30. One signed-distance formula then serves both kinds with no select, and the state
    an env carries (and auto-reset rewrites) is 7 arrays. The representation of the issue is derived:
    ``centers`` (K,2); ``sizes`` (K,2), a circle's radius in column 0 (and 1), a box's half-extents;
    ``angles`` (K,); ``kinds`` (K,) 0 circle / 1 box; ``mask`` (K,) the slots in use. Build with
    `Obstacles.make` from that representation.
    """

    cx: jax.Array
    cy: jax.Array
    ex: jax.Array
    ey: jax.Array
    er: jax.Array
    cos: jax.Array
    sin: jax.Array

    @property
    def mask(self) -> jax.Array:
        return self.er > 0.5 * _UNUSED

    @property
    def kinds(self) -> jax.Array:
        return (self.ex > 0.0).astype(jnp.int32)

    @property
    def centers(self) -> jax.Array:
        return jnp.stack([self.cx, self.cy], axis=-1)

    @property
    def sizes(self) -> jax.Array:
        box, used = self.ex > 0.0, self.mask
        hx = jnp.where(box, self.ex, jnp.where(used, self.er, 0.0))
        hy = jnp.where(box, self.ey, jnp.where(used, self.er, 0.0))
        return jnp.stack([hx, hy], axis=-1)

    @property
    def angles(self) -> jax.Array:
        return jnp.arctan2(self.sin, self.cos)

    @property
    def count(self) -> int:
        return self.cx.shape[-1]

    @classmethod
    def make(cls, centers, sizes, angles, kinds, mask) -> Obstacles:
        """Build from the (K,2)/(K,) representation (for tests, scenarios and users); sizes must be > 0."""
        centers = jnp.asarray(centers, jnp.float32).reshape(-1, 2)
        sizes = jnp.asarray(sizes, jnp.float32).reshape(-1, 2)
        angles = jnp.asarray(angles, jnp.float32).reshape(-1)
        kinds = jnp.asarray(kinds, jnp.int32).reshape(-1)
        mask = jnp.asarray(mask, bool).reshape(-1)
        return from_parts(centers[:, 0], centers[:, 1], sizes[:, 0], sizes[:, 1], jnp.cos(angles), jnp.sin(angles),
                          kinds, mask)


def from_parts(cx, cy, hx, hy, cos, sin, kinds, mask) -> Obstacles:
    """Obstacles from centres, half-sizes (a circle's radius in hx), rotation, kinds and mask."""
    box = (kinds == 1) & mask
    return Obstacles(cx=cx, cy=cy, ex=jnp.where(box, hx, 0.0), ey=jnp.where(box, hy, 0.0),
                     er=jnp.where(mask, jnp.where(box, 0.0, hx), _UNUSED), cos=cos, sin=sin)


N_START_UNIFORMS = 8


def n_obstacle_uniforms(max_obstacles: int) -> int:
    return 1 + (4 + 2 * N_CANDIDATES) * max_obstacles


def sample_starts(u: jax.Array, params: EnvParams) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """Both cars' start x (2,), y (2,), body angles (2,) and speeds (2,) from N_START_UNIFORMS uniforms.

    Positions are uniform in a square of side ``start_size`` centred on the arena (kept a car radius
    inside the walls); angles uniform in (-pi, pi]; speeds uniform in [v_init_min, v_init_max].
    """
    u = u.reshape(4, 2)
    half = 0.5 * params.start_size

    def axis(lo, hi, w):
        c = 0.5 * (lo + hi)
        s_lo = jnp.maximum(c - half, lo + params.car_radius)
        s_hi = jnp.minimum(c + half, hi - params.car_radius)
        return s_lo + w * (s_hi - s_lo)

    x = axis(params.x_min, params.x_max, u[0])
    y = axis(params.y_min, params.y_max, u[1])
    phi = jnp.pi * (2.0 * u[2] - 1.0)
    v = params.v_init_min + u[3] * (params.v_init_max - params.v_init_min)
    return x, y, phi, v


def sample_obstacles(u: jax.Array, params: EnvParams, max_obstacles: int, start_x: jax.Array,
                     start_y: jax.Array) -> Obstacles:
    """Draw a scene from n_obstacle_uniforms(max_obstacles) uniforms: count uniform in
    [n_obstacles_min, n_obstacles_max], kinds, sizes, angles and positions uniform in the arena, never
    covering either car's start (a disc of car_radius + start_clearance around each start must stay
    clear of the obstacle's bounding circle)."""
    k, c = max_obstacles, N_CANDIDATES
    n_choices = (params.n_obstacles_max - params.n_obstacles_min + 1).astype(jnp.float32)
    count = params.n_obstacles_min + jnp.minimum(jnp.floor(u[0] * n_choices), n_choices - 1).astype(jnp.int32)
    u = u[1:].reshape(4 + 2 * c, k)
    kinds = (u[0] < params.box_fraction).astype(jnp.int32)
    span = params.obstacle_size_max - params.obstacle_size_min
    hx = 0.5 * (params.obstacle_size_min + u[1] * span)
    hy = jnp.where(kinds == 1, 0.5 * (params.obstacle_size_min + u[2] * span), hx)
    angles = jnp.pi * (2.0 * u[3] - 1.0)
    cand_x = params.x_min + u[4 : 4 + c] * (params.x_max - params.x_min)  # (C, K)
    cand_y = params.y_min + u[4 + c :] * (params.y_max - params.y_min)
    bound = jnp.where(kinds == 1, jnp.sqrt(hx * hx + hy * hy), hx)
    keep_out = bound + params.car_radius + params.start_clearance  # (K,)
    gx = cand_x[None] - start_x[:, None, None]  # (2 cars, C, K)
    gy = cand_y[None] - start_y[:, None, None]
    clear = jnp.all(gx * gx + gy * gy > keep_out * keep_out, axis=0)  # (C, K)
    first = jnp.argmax(clear, axis=0)
    cx = jnp.take_along_axis(cand_x, first[None], axis=0)[0]
    cy = jnp.take_along_axis(cand_y, first[None], axis=0)[0]
    mask = (jnp.arange(k) < count) & jnp.any(clear, axis=0)
    sin, cos = fastmath.sincos(angles)
    return from_parts(cx, cy, hx, hy, cos, sin, kinds, mask)


def ray_offsets(n_rays: int, fov: jax.Array) -> jax.Array:
    """Angles (n_rays,) of the lidar rays about psi. Ray 0 is the front ray along psi; rays 1..n-1
    spread evenly from -fov/2 to +fov/2 (with fov = 2*pi: evenly round the circle, skipping ray 0's
    angle)."""
    zero = jnp.zeros((1,), jnp.float32)
    if n_rays == 1:
        return zero
    m = n_rays - 1
    full = 2.0 * jnp.pi * jnp.arange(1, n_rays, dtype=jnp.float32) / n_rays
    steps = jnp.arange(m, dtype=jnp.float32) / max(m - 1, 1)
    partial = fov * (steps - 0.5) if m > 1 else jnp.full((1,), 0.5, jnp.float32) * fov
    return jnp.concatenate([zero, jnp.where(fov >= 2.0 * jnp.pi - 1e-6, full, partial)])


def ray_cast(ox, oy, dx, dy, obstacles: Obstacles, params: EnvParams) -> jax.Array:
    """Lidar reading of one unit ray: nearest obstacle or wall, inf beyond lidar_range (0 from inside
    an obstacle or outside the arena)."""
    t = geometry.ray_walls(ox, oy, dx, dy, params.x_min, params.x_max, params.y_min, params.y_max)
    if obstacles.count > 0:
        o = obstacles
        t_c = geometry.ray_circles(ox, oy, dx, dy, o.cx, o.cy, jnp.maximum(o.er, 0.0))
        t_b = geometry.ray_boxes(ox, oy, dx, dy, o.cx, o.cy, o.ex, o.ey, o.cos, o.sin)
        t_obs = jnp.where(o.mask, jnp.where(o.ex > 0.0, t_b, t_c), geometry.INF)
        t = jnp.minimum(t, jnp.min(t_obs, axis=-1))
    return jnp.where(t <= params.lidar_range, t, geometry.INF)


def cast_lidar(x, y, cos_psi, sin_psi, n_rays: int, obstacles: Obstacles, params: EnvParams) -> jax.Array:
    """Lidar distances (n_rays,) from (x, y) about the heading whose unit vector is (cos_psi, sin_psi)."""
    if n_rays == 1:
        return ray_cast(x, y, cos_psi, sin_psi, obstacles, params)[None]
    off = ray_offsets(n_rays, params.lidar_fov)
    co, so = jnp.cos(off), jnp.sin(off)  # depend on params alone: computed once, not per env
    dx, dy = cos_psi * co - sin_psi * so, sin_psi * co + cos_psi * so
    return jax.vmap(ray_cast, in_axes=(None, None, 0, 0, None, None))(x, y, dx, dy, obstacles, params)


def obstacle_sdf(px, py, obstacles: Obstacles) -> jax.Array:
    """Signed distance (K,) from a point to each obstacle; about 1e30 for an unused slot."""
    o = obstacles
    return geometry.rounded_box_sdf(px, py, o.cx, o.cy, o.ex, o.ey, o.er, o.cos, o.sin)


def clearance(px, py, obstacles: Obstacles, params: EnvParams, sdf: jax.Array | None = None) -> jax.Array:
    """Distance from a point to the nearest obstacle surface or wall (negative inside); `sdf`, the
    point's `obstacle_sdf` when the caller has it already."""
    d = geometry.wall_clearance(px, py, params.x_min, params.x_max, params.y_min, params.y_max)
    if obstacles.count > 0:
        d = jnp.minimum(d, jnp.min(obstacle_sdf(px, py, obstacles) if sdf is None else sdf, axis=-1))
    return d


# The arena walls' inward normals, in the order of `nearest_surface`'s distances to them.
WALL_NORMALS = ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0))


def nearest_surface(px, py, obstacles: Obstacles, params: EnvParams) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(distance, nx, ny): the point's distance to the nearest obstacle surface or wall (as `clearance`,
    up to rounding) and that surface's unit outward normal there, which points from it to the point. A
    sense of what is closest all round, where the lidar's rays may pass beside a corner."""
    d = jnp.stack([px - params.x_min, params.x_max - px, py - params.y_min, params.y_max - py])
    nx, ny = (jnp.asarray([n[i] for n in WALL_NORMALS], jnp.float32) for i in (0, 1))
    if obstacles.count > 0:
        o = obstacles
        d_o, nx_o, ny_o = geometry.rounded_box_sdf_normal(px, py, o.cx, o.cy, o.ex, o.ey, o.er, o.cos, o.sin)
        d, nx, ny = jnp.concatenate([d, d_o]), jnp.concatenate([nx, nx_o]), jnp.concatenate([ny, ny_o])
    i = jnp.argmin(d)
    return d[i], nx[i], ny[i]
