"""A safety filter on the env's own geometry: action replacement with backup maneuvers.

A proposed control (acceleration, steering) is *safe* when, after one step with it, at least one backup
maneuver held for the remaining ``horizon - 1`` steps keeps the car's disc clear of every obstacle and
wall at every one of the ``horizon`` steps, by more than ``shield_margin``. The prediction runs the env's
own kinematic bicycle (eqs (1)-(5), `dynamics.step_car`) and its own distances (`scene.clearance`), the
very functions with which the env decides a collision, so a control judged safe does not collide in the
next step, and while a safe control exists at every step the car never collides (obstacles do not move;
the other car is no obstacle). The backups are: holding the proposed control itself, and full braking at
full left lock, straight and full right lock.

Where the proposed control is not safe the filter replaces it (action replacement, which beat
projection and masking in a comparison of provably safe RL methods, arXiv 2205.06750):

- ``nearest``: the safe control of a fixed grid (3 accelerations x 5 steering angles) nearest to the
  proposed one in the normalised action space; where none is safe, the grid's control whose best
  backup keeps the largest clearance;
- ``backup``: the first control of the backup maneuver that keeps the largest clearance.

Everything is a pure function of one car (vmap it over envs); under a vmap the grid search runs only
for the envs whose proposed control is unsafe (`subbatch.where_some`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp

from jaxpursuit.env import dynamics, scene, subbatch
from jaxpursuit.env.dynamics import CarState
from jaxpursuit.env.scene import Obstacles

if TYPE_CHECKING:
    from jaxpursuit.env.params import EnvParams

MODES = ("nearest", "backup")
# Backup maneuvers after the first step, normalised (acceleration, steering): full braking at full left
# lock, straight, full right lock (holding the proposed control is the fourth).
BACKUPS = ((-1.0, -1.0), (-1.0, 0.0), (-1.0, 1.0))
# The replacement grid of mode "nearest", normalised.
GRID = tuple((a, s) for a in (-1.0, 0.0, 1.0) for s in (-1.0, -0.5, 0.0, 0.5, 1.0))


def to_physical(u: jax.Array, params: EnvParams) -> tuple[jax.Array, jax.Array]:
    """Normalised (..., 2) controls to (acceleration, steering) in physical units."""
    return (dynamics.scale_action(u[..., 0], params.a_min, params.a_max),
            dynamics.scale_action(u[..., 1], params.delta_min, params.delta_max))


def to_normalised(accel: jax.Array, steer: jax.Array, params: EnvParams) -> jax.Array:
    """Physical controls to the normalised (..., 2) action space (the inverse of `to_physical`)."""
    def unscale(x, lo, hi):
        return 2.0 * (x - lo) / jnp.maximum(hi - lo, 1e-9) - 1.0

    return jnp.stack([unscale(accel, params.a_min, params.a_max), unscale(steer, params.delta_min, params.delta_max)],
                     -1)


def path_clearance(car: CarState, first: tuple[jax.Array, jax.Array], hold: tuple[jax.Array, jax.Array],
                   obstacles: Obstacles, params: EnvParams, horizon: int) -> jax.Array:
    """The smallest clearance of the car's disc (distance to the nearest obstacle or wall, less
    car_radius) over `horizon` steps: one step with the control `first`, then `hold` held."""

    def step(c, t):
        accel = jnp.where(t == 0, first[0], hold[0])
        steer = jnp.where(t == 0, first[1], hold[1])
        c, _, _ = dynamics.step_car(c, accel, steer, params.l_r, params.l_f, params.dt, params.v_min, params.v_max)
        return c, scene.clearance(c.x, c.y, obstacles, params)

    _, clear = jax.lax.scan(step, car, jnp.arange(horizon))
    return jnp.min(clear) - params.car_radius


def margin(car: CarState, accel: jax.Array, steer: jax.Array, obstacles: Obstacles, params: EnvParams,
           horizon: int) -> jax.Array:
    """The best clearance over the backups after one step with (accel, steer) (`path_clearance`): the
    control is safe where this exceeds params.shield_margin."""
    backups = jnp.asarray(BACKUPS, jnp.float32)
    ba, bs = to_physical(backups, params)
    holds = (jnp.concatenate([accel[None], ba]), jnp.concatenate([steer[None], bs]))
    clear = jax.vmap(path_clearance, in_axes=(None, None, 0, None, None, None))(
        car, (accel, steer), holds, obstacles, params, horizon)
    return jnp.max(clear)


def is_safe(car: CarState, accel: jax.Array, steer: jax.Array, obstacles: Obstacles, params: EnvParams,
            horizon: int) -> jax.Array:
    """Whether (accel, steer) is safe by the filter's rule (see the module's docstring)."""
    return margin(car, accel, steer, obstacles, params, horizon) > params.shield_margin


def replacement(car: CarState, accel: jax.Array, steer: jax.Array, obstacles: Obstacles, params: EnvParams,
                horizon: int, mode: str) -> tuple[jax.Array, jax.Array]:
    """The control that replaces an unsafe (accel, steer) in `mode` (see the module's docstring)."""
    if mode not in MODES:
        raise ValueError(f"env.shield_mode must be one of {MODES}, got {mode!r}")
    if mode == "backup":
        ba, bs = to_physical(jnp.asarray(BACKUPS, jnp.float32), params)
        clear = jax.vmap(path_clearance, in_axes=(None, 0, 0, None, None, None))(
            car, (ba, bs), (ba, bs), obstacles, params, horizon)
        best = jnp.argmax(clear)
        return ba[best], bs[best]
    grid = jnp.asarray(GRID, jnp.float32)
    ga, gs = to_physical(grid, params)
    m = jax.vmap(margin, in_axes=(None, 0, 0, None, None, None))(car, ga, gs, obstacles, params, horizon)
    distance = jnp.sum((grid - to_normalised(accel, steer, params)) ** 2, axis=-1)
    safe = m > params.shield_margin
    best = jnp.where(jnp.any(safe), jnp.argmin(jnp.where(safe, distance, jnp.inf)), jnp.argmax(m))
    return ga[best], gs[best]


def filter_controls(car: CarState, accel: jax.Array, steer: jax.Array, obstacles: Obstacles, params: EnvParams,
                    horizon: int, mode: str) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(accel, steer, intervened): the proposed physical control where it is safe, else its `replacement`.
    `accel` and `steer` are taken as they will be applied (clipped to the limits)."""
    accel = jnp.clip(accel, params.a_min, params.a_max)
    steer = jnp.clip(steer, params.delta_min, params.delta_max)
    unsafe = ~is_safe(car, accel, steer, obstacles, params, horizon)

    def replace(op):
        return replacement(*op, horizon, mode)

    new_a, new_s = subbatch.where_some(unsafe, replace, (accel, steer), (car, accel, steer, obstacles, params),
                                       divisor=8)
    return jnp.where(unsafe, new_a, accel), jnp.where(unsafe, new_s, steer), unsafe
