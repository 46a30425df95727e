"""Observations of one car, from its own side: the paper's state (22) or an egocentric view.

* ``"paper"``: eq (22) normalised, [x, y, phi, v] of self then of the other car, then the lidar:
  positions scaled to [-1, 1] by the arena, phi / pi, v / v_max, and each lidar distance as
  min(d, lidar_range) / lidar_range (1 = nothing seen). With n_rays = 1 this is exactly (22).
* ``"egocentric"`` (default): everything in the observing car's frame (rotated by -psi): the other car's
  relative position and its best attack point p0 (both / arena diagonal), the relative heading (cos,
  sin), both speeds / v_max, the own pose in the arena (x, y scaled to [-1, 1], cos psi, sin psi) so
  that walls are known, then the lidar as above. Invariant to translation and rotation of the
  encounter, which is what a pursuit policy has to learn; the paper's absolute coordinates make the
  network learn the same relation at every place and heading.
* ``"egocentric_near"``: ``"egocentric"``'s entries, then a sense of the nearest obstacle surface or wall
  all round (`scene.nearest_surface`), three more: its distance from the car's centre as the lidar's
  min(d, lidar_range) / lidar_range, and the unit vector toward it in the car's frame ((0, 0) beyond
  lidar_range). The lidar's rays fan over the half plane in front and pass beside a corner between them
  or abreast; the clearance that decides a collision does not.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from jaxpursuit.env import geometry

if TYPE_CHECKING:
    from jaxpursuit.env.dynamics import CarState
    from jaxpursuit.env.params import EnvParams

OBS_MODES = ("egocentric", "paper", "egocentric_near")
# The modes whose first 12 + n_rays entries are "egocentric"'s (what the classical controllers read).
EGOCENTRIC = ("egocentric", "egocentric_near")
NEAR_SIZE = 3  # the nearest surface's entries of "egocentric_near"


def obs_size(mode: str, n_rays: int) -> int:
    if mode == "paper":
        return 8 + n_rays
    if mode in EGOCENTRIC:
        return 12 + n_rays + (NEAR_SIZE if mode == "egocentric_near" else 0)
    raise ValueError(f"obs_mode must be one of {OBS_MODES}, got {mode!r}")


def needs_near(mode: str) -> bool:
    """Whether `observe` in `mode` takes the nearest surface (`scene.nearest_surface`) of the car."""
    return mode == "egocentric_near"


def _scaled_position(car: CarState, params: EnvParams) -> jax.Array:
    cx = 0.5 * (params.x_min + params.x_max)
    cy = 0.5 * (params.y_min + params.y_max)
    return jnp.stack([(car.x - cx) / (0.5 * (params.x_max - params.x_min)),
                      (car.y - cy) / (0.5 * (params.y_max - params.y_min))])


def observe(
    mode: str,
    me: CarState,
    u_me: tuple[jax.Array, jax.Array],
    other: CarState,
    u_other: tuple[jax.Array, jax.Array],
    lidar: jax.Array,
    params: EnvParams,
    near: tuple[jax.Array, jax.Array, jax.Array] | None = None,
) -> jax.Array:
    """Observation vector of `me` (float32, finite for every state); u_* = (cos psi, sin psi); `near`,
    where the mode takes it (`needs_near`), `me`'s `scene.nearest_surface`."""
    if mode not in OBS_MODES:
        raise ValueError(f"obs_mode must be one of {OBS_MODES}, got {mode!r}")
    lidar_n = jnp.minimum(lidar, params.lidar_range) / params.lidar_range
    if mode == "paper":
        parts = [
            _scaled_position(me, params), jnp.stack([me.phi / jnp.pi, me.v / params.v_max]),
            _scaled_position(other, params), jnp.stack([other.phi / jnp.pi, other.v / params.v_max]),
            lidar_n,
        ]
        return jnp.concatenate(parts).astype(jnp.float32)
    c, s = u_me
    c_o, s_o = u_other
    rel_x, rel_y = geometry.to_local(other.x - me.x, other.y - me.y, c, s)
    p0_x = other.x - params.attack_dist * c_o - me.x
    p0_y = other.y - params.attack_dist * s_o - me.y
    p0_lx, p0_ly = geometry.to_local(p0_x, p0_y, c, s)
    dpsi_c, dpsi_s = geometry.to_local(c_o, s_o, c, s)  # (cos, sin) of psi_other - psi_me
    head = jnp.stack([rel_x, rel_y, p0_lx, p0_ly]) / params.diagonal
    parts = [
        head, jnp.stack([dpsi_c, dpsi_s, me.v / params.v_max, other.v / params.v_max]),
        _scaled_position(me, params), jnp.stack([c, s]), lidar_n,
    ]
    if needs_near(mode):
        d, nx, ny = near
        seen = (d < params.lidar_range).astype(jnp.float32)
        out = jnp.where(d < 0.0, 1.0, -1.0)  # from the car to the surface: against the normal, from inside along it
        toward = geometry.to_local(out * nx, out * ny, c, s)
        parts.append(jnp.stack([jnp.clip(d, 0.0, params.lidar_range) / params.lidar_range,
                                seen * toward[0], seen * toward[1]]))
    return jnp.concatenate(parts).astype(jnp.float32)


def bounds(mode: str, n_rays: int, params: EnvParams) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 of every observation entry for the values in `params` (host side, for
    Box spaces). A car is inside the arena at the start of a step and moves at most v_max * dt in it,
    so positions stay within the arena grown by that much; a 1e-4 margin covers float32 rounding."""
    p = {k: float(np.asarray(getattr(params, k))) for k in ("x_min", "x_max", "y_min", "y_max", "v_min", "v_max",
                                                             "dt", "attack_dist")}
    reach = abs(p["v_max"]) * p["dt"]
    half_w, half_h = 0.5 * (p["x_max"] - p["x_min"]), 0.5 * (p["y_max"] - p["y_min"])
    pos = [1.0 + reach / half_w, 1.0 + reach / half_h]
    speed = (p["v_min"] / p["v_max"], 1.0)
    ones = [1.0] * n_rays
    if mode == "paper":
        low = [-pos[0], -pos[1], -1.0, speed[0]] * 2 + [0.0] * n_rays
        high = [pos[0], pos[1], 1.0, speed[1]] * 2 + ones
    else:
        diagonal = float(np.hypot(2 * half_w, 2 * half_h))
        rel = np.hypot(2 * (half_w + reach), 2 * (half_h + reach)) / diagonal
        p0 = rel + p["attack_dist"] / diagonal
        high = [rel, rel, p0, p0, 1.0, 1.0, speed[1], speed[1], pos[0], pos[1], 1.0, 1.0] + ones
        low = [-rel, -rel, -p0, -p0, -1.0, -1.0, speed[0], speed[0], -pos[0], -pos[1], -1.0, -1.0] + [0.0] * n_rays
        if needs_near(mode):
            high, low = high + [1.0, 1.0, 1.0], low + [0.0, -1.0, -1.0]
    assert len(low) == len(high) == obs_size(mode, n_rays)
    return np.asarray(low, np.float32) - 1e-4, np.asarray(high, np.float32) + 1e-4
