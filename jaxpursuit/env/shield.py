"""A safety filter on the env's own geometry: action replacement with certified backup maneuvers.

A proposed control (acceleration, steering) is *safe* when, after one step with it, at least one backup
maneuver -- full braking at full left lock, straight, or at full right lock -- keeps the car's disc clear
of every obstacle and wall by more than ``shield_margin`` at each of the ``horizon`` steps, *and* ends in a
state that stays clear for ever:

- stopped (speed 0, where ``v_min <= 0``), or
- at a constant speed (``v_min``, the speed floor) at full lock: the env's Euler steps (eqs (1)-(5)) then
  put the car on the vertices of a regular polygon, inscribed in a circle whose centre and radius follow
  from the state in closed form (`orbit`); that circle is checked at `RING` points, less the most the
  clearance can fall between two of them (it is 1-Lipschitz).

The prediction runs the env's own kinematic bicycle (`dynamics.step_car`) and distances
(`scene.clearance`), the very functions with which the env decides a collision. The certificate is
recursive: the backup that certified the last step's control is, from the next state, one of the
replacement grid's controls with the same path and the same end, so once a safe control exists one exists
at every later step and the car never hits an obstacle or a wall (obstacles do not move; the other car is
no obstacle). A backup that has not stopped or reached its constant-speed orbit within the horizon
certifies nothing: the horizon must cover braking from v_max (34 steps at the defaults, 30 in stage VI),
or the filter, still sound, brakes more than it needs to.

Where the proposed control is not safe the filter replaces it (action replacement, which beat
projection and masking in a comparison of provably safe RL methods, arXiv 2205.06750):

- ``nearest``: the safe control of a fixed grid (3 accelerations x 5 steering angles, the backups' first
  controls among them) nearest to the proposed one in the normalised action space; where none is safe, the
  grid's control whose best backup keeps the largest clearance;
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
# lock, straight, full right lock.
BACKUPS = ((-1.0, -1.0), (-1.0, 0.0), (-1.0, 1.0))
DEFAULT_HORIZON = 40  # steps (4 s): covers braking from 10 m/s at 3 m/s^2 (the defaults' v_max, a_min)
RING = 64  # points at which a backup's final orbit is checked
# Subtracted from the clearance of a backup that ends neither stopped nor on its orbit: it certifies
# nothing, yet the fallback (no safe control at all) still ranks such backups by their paths.
UNCERTIFIED = 1.0e3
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


def orbit(car: CarState, accel: jax.Array, steer: jax.Array, params: EnvParams
          ) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """(centre x, centre y, radius, certified) of the positions the car takes from `car` on with (accel,
    steer) held, where it then keeps its speed: stopped (radius 0) or turning at a constant speed (the
    vertices of a regular polygon, step dt v, turn dt v sin(beta) / l_r, eq (3)); `certified` is false
    where the speed still changes or the car runs straight (no bounded orbit)."""
    v = car.v
    steady = jnp.abs(jnp.clip(v + params.dt * accel, params.v_min, params.v_max) - v) <= 1e-6
    stopped = jnp.abs(v) <= 1e-6
    beta = dynamics.slip_angle(steer, params.l_r, params.l_f)
    chord = params.dt * v
    turn = chord * jnp.sin(beta) / params.l_r
    turning = jnp.abs(turn) > 1e-6
    half = jnp.where(turning, 0.5 * turn, 1.0)
    psi = car.phi + beta  # the direction of the next step
    along, across = 0.5 * chord, 0.5 * chord / jnp.tan(half)
    cx = car.x + along * jnp.cos(psi) - across * jnp.sin(psi)
    cy = car.y + along * jnp.sin(psi) + across * jnp.cos(psi)
    radius = jnp.where(stopped, 0.0, jnp.abs(0.5 * chord / jnp.sin(half)))
    return (jnp.where(stopped, car.x, cx), jnp.where(stopped, car.y, cy), radius,
            steady & (stopped | turning))


def orbit_clearance(cx: jax.Array, cy: jax.Array, radius: jax.Array, obstacles: Obstacles,
                    params: EnvParams) -> jax.Array:
    """A lower bound of the clearance of the car's disc anywhere on the circle (cx, cy, radius)."""
    theta = jnp.arange(RING, dtype=jnp.float32) * (2.0 * jnp.pi / RING)
    clear = jax.vmap(lambda px, py: scene.clearance(px, py, obstacles, params))(
        cx + radius * jnp.cos(theta), cy + radius * jnp.sin(theta))
    return jnp.min(clear) - radius * (jnp.pi / RING) - params.car_radius


def path_clearance(car: CarState, first: tuple[jax.Array, jax.Array], hold: tuple[jax.Array, jax.Array],
                   obstacles: Obstacles, params: EnvParams, horizon: int) -> jax.Array:
    """The smallest clearance of the car's disc (distance to the nearest obstacle or wall, less
    car_radius) over `horizon` steps -- one step with the control `first`, then `hold` held -- and over
    the orbit it then keeps (`orbit`); less `UNCERTIFIED` where it has reached none."""

    def step(c, t):
        accel = jnp.where(t == 0, first[0], hold[0])
        steer = jnp.where(t == 0, first[1], hold[1])
        c, _, _ = dynamics.step_car(c, accel, steer, params.l_r, params.l_f, params.dt, params.v_min, params.v_max)
        return c, scene.clearance(c.x, c.y, obstacles, params)

    end, clear = jax.lax.scan(step, car, jnp.arange(horizon))
    path = jnp.min(clear) - params.car_radius
    cx, cy, radius, certified = orbit(end, hold[0], hold[1], params)
    return jnp.where(certified, jnp.minimum(path, orbit_clearance(cx, cy, radius, obstacles, params)),
                     path - UNCERTIFIED)


def margin(car: CarState, accel: jax.Array, steer: jax.Array, obstacles: Obstacles, params: EnvParams,
           horizon: int) -> jax.Array:
    """The best clearance over the backups after one step with (accel, steer) (`path_clearance`): the
    control is safe where this exceeds params.shield_margin."""
    ba, bs = to_physical(jnp.asarray(BACKUPS, jnp.float32), params)
    clear = jax.vmap(path_clearance, in_axes=(None, None, 0, None, None, None))(
        car, (accel, steer), (ba, bs), obstacles, params, horizon)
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
