"""A safety filter on the env's own geometry: action replacement with certified backup maneuvers.

A proposed control (acceleration, steering) is *safe* when, after one step with it, at least one backup
maneuver -- full braking, straight for k steps (k in `PROPOSAL_STEPS`) and then at full left or right
lock, or straight on to a stop -- keeps the car's disc clear of every obstacle and wall by more than
``shield_margin`` at each of the ``horizon`` steps, *and* ends in a state that stays clear for ever:

- stopped (speed 0, where ``v_min <= 0``), or
- at a constant speed (``v_min``, the speed floor) at full lock: the env's Euler steps (eqs (1)-(5)) then
  put the car on the vertices of a regular polygon, inscribed in a circle whose centre and radius follow
  from the state in closed form (`orbit`); that circle's clearance is in closed form too
  (`orbit_clearance`).

The prediction runs the env's own kinematic bicycle (`dynamics.step_car`) and distances
(`scene.clearance`), the very functions with which the env decides a collision. A backup that has not
stopped or reached its constant-speed orbit within the horizon certifies nothing: the horizon must cover
braking from v_max (34 steps at the defaults, 30 in stage VI), or the filter, still sound, brakes more
than it needs to.

Where the proposed control is not safe the filter replaces it (action replacement, which beat
projection and masking in a comparison of provably safe RL methods, arXiv 2205.06750):

- ``nearest``: the safe control of a fixed grid (3 accelerations x 5 steering angles) nearest to the
  proposed one in the normalised action space; where none is safe, the grid's control whose best backup
  keeps the largest clearance. The grid's straight braking is checked with every k from 0 to
  `STRAIGHT_STEPS`, its other fourteen controls with the three backups that lock or stop at once
  (`QUICK`), and where that leaves none safe (a start with no way out, say) every control with every
  backup;
- ``backup``: the first control of the backup maneuver that keeps the largest clearance.

The certificate is recursive: the backup that certified the last step's control goes on, from the next
state, as one of the grid's controls and a backup that the grid checks it with -- straight braking and
the backup with k - 1 (where k > 0; the stop: straight braking and the stop), or braking at its lock and
the same k = 0 backup -- the same path and the same end. So once a safe control exists one exists at
every later step, and the car never hits an obstacle or a wall (obstacles do not move; the other car is
no obstacle). That is why the proposal can be checked with a sparse set of k and the grid's other
controls with `QUICK` alone, at a fraction of the work of every backup for every control.

Clearances count alike above ``shield_margin + CLEAR_CAP``: no choice turns on how far clear a path is
beyond that. What that buys is an exact broad phase: an obstacle farther from the car than any path can
reach (`reach`: braking from the fastest first step, over the horizon, plus the orbit's diameter) by more
than that cap changes no clearance. So `filter_controls` sorts the car's obstacles by distance into
groups of `NEAR_SLOTS` (`grouped`) and checks each path on the groups whose nearest obstacle is within
that bound: the first group for most cars, more for the car in a cluttered corner. A path's clearance is
a min over the obstacles, so over the groups it is the min of the groups' (`path_parts`, exact in
floating point too), and the filter's decisions are taken on the combined clearances. The (car, group)
pairs that are needed form one work list (`subbatch.min_over_groups`), so each check is compiled once,
however many groups a car needs.

Everything is a pure function of one car (vmap it over envs); under a vmap the grid search runs only
for the envs whose proposed control is unsafe, a quarter of the batch at a time (`subbatch.in_rounds`,
which compiles its function once).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
from flax import struct

from jaxpursuit.env import dynamics, geometry, scene, subbatch
from jaxpursuit.env.dynamics import CarState
from jaxpursuit.env.scene import Obstacles

if TYPE_CHECKING:
    from jaxpursuit.env.params import EnvParams

MODES = ("nearest", "backup")
# Backup maneuvers after the first step: full braking, straight for k steps, then at a lock (normalised
# steering -1: full right, 0: straight on to a stop, 1: full left), as (k, steering). Every k from 0 up,
# with which the grid's straight braking is checked: the backup that certified one step's control is, a
# step later, the grid's straight braking and k - 1.
STRAIGHT_STEPS = 12
BACKUPS = tuple((k, s) for k in range(STRAIGHT_STEPS + 1) for s in (-1.0, 1.0)) + ((0, 0.0),)
DEFAULT_HORIZON = 40  # steps (4 s): covers braking from 10 m/s at 3 m/s^2 (the defaults' v_max, a_min)
# Subtracted from the clearance of a backup that does not end in a clear invariant state (stopped, or on
# an orbit that keeps clear): it certifies nothing, yet the fallback (no safe control at all) still ranks
# such backups by their paths, the longest way clear first.
UNCERTIFIED = 1.0e3
# The replacement grid of mode "nearest", normalised.
GRID = tuple((a, s) for a in (-1.0, 0.0, 1.0) for s in (-1.0, -0.5, 0.0, 0.5, 1.0))
# The backups that lock or straighten at once (k = 0): a family closed under dropping a step of its own,
# with which the grid's non-braking controls are checked.
QUICK = tuple(i for i, (k, _) in enumerate(BACKUPS) if k == 0)
# The backups with which a proposed control is checked: a sparse set of k (the grid's straight braking,
# checked with every k, carries any of them on).
PROPOSAL_STEPS = (0, 4, 8, 12)
PROPOSAL = tuple(i for i, (k, _) in enumerate(BACKUPS) if k in PROPOSAL_STEPS)
# The grid's straight braking control: checked with every backup.
BRAKING = tuple(i for i, (a, s) in enumerate(GRID) if a == -1.0 and s == 0.0)
CLEAR_CAP = 2.0  # m above shield_margin beyond which clearances count alike
NEAR_SLOTS = 4  # obstacles per group of the broad phase (`grouped`)
GROUP_ROUNDS = 4  # (car, group) items per round of the broad phase: a quarter of the batch
REACH_SLACK = 0.01  # m added to the reach: float rounding of the distances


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
    """The clearance of the car's disc anywhere on the circle (cx, cy, radius), in closed form: a convex
    obstacle lies outside the circle's disc (clearance: its distance from the centre less the radius),
    inside it (the radius less its farthest point's distance) or across the circle (negative), and the
    circle must keep inside the walls. Exact for circles and walls, a lower bound for boxes."""
    o = obstacles
    walls = jnp.minimum(jnp.minimum(cx - params.x_min, params.x_max - cx),
                        jnp.minimum(cy - params.y_min, params.y_max - cy)) - radius
    if o.count == 0:
        return walls - params.car_radius
    lx, ly = geometry.to_local(cx - o.cx, cy - o.cy, o.cos, o.sin)
    qx, qy = jnp.abs(lx) - o.ex, jnp.abs(ly) - o.ey
    near = jnp.maximum(jnp.hypot(jnp.maximum(qx, 0.0), jnp.maximum(qy, 0.0)) - o.er, 0.0)
    far = jnp.hypot(jnp.abs(lx) + o.ex, jnp.abs(ly) + o.ey) + o.er
    clear = jnp.maximum(near - radius, radius - far)  # an unused slot (er = -1e30): about 1e30
    return jnp.minimum(walls, jnp.min(clear)) - params.car_radius


def backup_controls(params: EnvParams) -> tuple[jax.Array, jax.Array]:
    """(straight steps k (int), final steering (physical)) of each of `BACKUPS`."""
    return (jnp.asarray([k for k, _ in BACKUPS], jnp.int32),
            to_physical(jnp.asarray([(-1.0, s) for _, s in BACKUPS], jnp.float32), params)[1])


def path_parts(car: CarState, first: tuple[jax.Array, jax.Array], straight: jax.Array, steer: jax.Array,
               obstacles: Obstacles, params: EnvParams, horizon: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(path, ring, certified) of the path of `path_clearance`: its steps' smallest clearance to the
    obstacles and walls less car_radius, its orbit's (`orbit_clearance`) and whether it reaches an orbit
    (1.0 or 0.0). The first two are mins over the obstacles, so over a partition of them they are the
    min of the parts'."""
    hold = (params.a_min, steer)
    ahead = dynamics.scale_action(jnp.float32(0.0), params.delta_min, params.delta_max)

    def step(c, t):
        accel = jnp.where(t == 0, first[0], params.a_min)
        delta = jnp.where(t == 0, first[1], jnp.where(t <= straight, ahead, hold[1]))
        c, _, _ = dynamics.step_car(c, accel, delta, params.l_r, params.l_f, params.dt, params.v_min, params.v_max)
        return c, scene.clearance(c.x, c.y, obstacles, params)

    end, clear = jax.lax.scan(step, car, jnp.arange(horizon))
    cx, cy, radius, certified = orbit(end, hold[0], hold[1], params)
    ring = orbit_clearance(cx, cy, radius, obstacles, params)
    return jnp.min(clear) - params.car_radius, ring, certified.astype(jnp.float32)


def combine(path: jax.Array, ring: jax.Array, certified: jax.Array, params: EnvParams) -> jax.Array:
    """`path_clearance` from its `path_parts`."""
    path = jnp.minimum(path, params.shield_margin + CLEAR_CAP)
    # an end that is not a clear invariant state certifies nothing: the fallback ranks it by its path alone
    return jnp.where((certified > 0.5) & (ring > params.shield_margin), jnp.minimum(path, ring), path - UNCERTIFIED)


def path_clearance(car: CarState, first: tuple[jax.Array, jax.Array], straight: jax.Array, steer: jax.Array,
                   obstacles: Obstacles, params: EnvParams, horizon: int) -> jax.Array:
    """The smallest clearance of the car's disc (distance to the nearest obstacle or wall, less
    car_radius) over `horizon` steps -- one step with the control `first`, then full braking, for
    `straight` steps straight and then at the steering `steer` -- and over the orbit it then keeps
    (`orbit`), at most shield_margin + `CLEAR_CAP`; where it reaches no orbit, or one that does not keep
    clear, its path's less `UNCERTIFIED`."""
    return combine(*path_parts(car, first, straight, steer, obstacles, params, horizon), params)


@struct.dataclass
class Groups:
    """A car's obstacles for the broad phase: in groups of equal size, nearest first (leaves (G, K)), and
    which groups count (`needed`, (G,)): the first, and each whose nearest obstacle lies within the
    `reach` bound, so that the groups not needed change no clearance the filter computes."""

    obstacles: Obstacles
    needed: jax.Array


def grouped(car: CarState, obstacles: Obstacles, params: EnvParams, horizon: int, slots: int | None = None
            ) -> Groups:
    """The car's `Groups` of `slots` obstacles each (one group of all of them where None, or where there
    are no more than `slots`); a last group is padded with unused slots."""
    if slots is None or obstacles.count <= slots:
        return Groups(jax.tree.map(lambda x: x[None], obstacles), jnp.ones(1, bool))
    n = -(-obstacles.count // slots)
    pad = n * slots - obstacles.count
    sdf = scene.obstacle_sdf(car.x, car.y, obstacles)
    order = jnp.argsort(sdf)
    empty = scene.from_parts(*(jnp.zeros(pad, jnp.float32),) * 4, jnp.ones(pad, jnp.float32),
                             jnp.zeros(pad, jnp.float32), jnp.zeros(pad, jnp.int32), jnp.zeros(pad, bool))
    ordered = jax.tree.map(lambda x, e: jnp.concatenate([x[order], e]).reshape(n, slots), obstacles, empty)
    nearest = jnp.concatenate([sdf[order], jnp.full(pad, jnp.inf, sdf.dtype)]).reshape(n, slots)[:, 0]
    bound = reach(car, params, horizon) + params.car_radius + params.shield_margin + CLEAR_CAP + REACH_SLACK
    return Groups(ordered, (nearest <= bound).at[0].set(True))


def pair_clearances(car: CarState, first: tuple[jax.Array, jax.Array], straight: jax.Array, steer: jax.Array,
                    groups: Obstacles | Groups, params: EnvParams, horizon: int) -> jax.Array:
    """(m,) `path_clearance` of m paths, the i-th with first control (first[0][i], first[1][i]) and
    backup (straight[i], steer[i]), on every obstacle or on the needed `Groups` (the same answer)."""
    if isinstance(groups, Obstacles):
        groups = grouped(car, groups, params, horizon)

    def parts(group, op):
        car, first, straight, steer, params = op
        return jax.vmap(path_parts, in_axes=(None, (0, 0), 0, 0, None, None, None))(
            car, first, straight, steer, group, params, horizon)

    path, ring, cert = subbatch.min_over_groups(groups.needed, parts, groups.obstacles,
                                                (car, first, straight, steer, params), GROUP_ROUNDS)
    return combine(path, ring, cert, params)


def margin(car: CarState, accel: jax.Array, steer: jax.Array, obstacles: Obstacles | Groups, params: EnvParams,
           horizon: int, backups: tuple[int, ...] | None = None) -> jax.Array:
    """The best clearance over the backups (all, or those of `BACKUPS` indexed by `backups`) after one step
    with (accel, steer) (`path_clearance`): the control is safe where this exceeds params.shield_margin."""
    straight, turn = backup_controls(params)
    if backups is not None:
        straight, turn = straight[jnp.asarray(backups)], turn[jnp.asarray(backups)]
    first = (jnp.broadcast_to(accel, straight.shape), jnp.broadcast_to(steer, straight.shape))
    return jnp.max(pair_clearances(car, first, straight, turn, obstacles, params, horizon))


def grid_margins(car: CarState, obstacles: Obstacles | Groups, params: EnvParams, horizon: int) -> jax.Array:
    """(len(GRID),) each grid control's `margin`: straight braking's over every backup, the others' over
    `QUICK`'s (see the module's docstring), all in one batch of paths."""
    ga, gs = to_physical(jnp.asarray(GRID, jnp.float32), params)
    straight, turn = backup_controls(params)
    braking = jnp.asarray(BRAKING)
    rest = jnp.asarray([i for i in range(len(GRID)) if i not in BRAKING])
    quick = jnp.asarray(QUICK)
    n_every, n_rest = len(BACKUPS), len(GRID) - len(BRAKING)
    first = (jnp.concatenate([jnp.repeat(ga[braking], n_every), jnp.repeat(ga[rest], len(QUICK))]),
             jnp.concatenate([jnp.repeat(gs[braking], n_every), jnp.repeat(gs[rest], len(QUICK))]))
    backup = (jnp.concatenate([jnp.tile(straight, len(BRAKING)), jnp.tile(straight[quick], n_rest)]),
              jnp.concatenate([jnp.tile(turn, len(BRAKING)), jnp.tile(turn[quick], n_rest)]))
    clear = pair_clearances(car, first, *backup, obstacles, params, horizon)
    every = jnp.max(clear[:len(BRAKING) * n_every].reshape(len(BRAKING), n_every), axis=1)
    others = jnp.max(clear[len(BRAKING) * n_every:].reshape(n_rest, len(QUICK)), axis=1)
    return jnp.zeros(len(GRID), jnp.float32).at[braking].set(every).at[rest].set(others)


def reach(car: CarState, params: EnvParams, horizon: int) -> jax.Array:
    """How far from the car any point of a backup's path or orbit can lie, whatever the first control:
    the distance the horizon's steps cover (the first at the car's speed, then full braking from the
    fastest or slowest speed a first step leaves) plus the diameter of the orbit at the end's speed;
    inf where the orbit's turn per step reaches a half turn (no bound)."""
    def speed(v1, t):
        return jnp.abs(jnp.clip(v1 + params.a_min * params.dt * t, params.v_min, params.v_max))

    t = jnp.arange(horizon - 1, dtype=jnp.float32)
    v_hi = jnp.clip(car.v + params.dt * params.a_max, params.v_min, params.v_max)
    v_lo = jnp.clip(car.v + params.dt * params.a_min, params.v_min, params.v_max)
    travel = params.dt * (jnp.abs(car.v) + jnp.sum(jnp.maximum(speed(v_hi, t), speed(v_lo, t))))
    end = jnp.maximum(speed(v_hi, horizon - 1.0), speed(v_lo, horizon - 1.0))
    # the orbit's radius dt v / (2 sin(dt v sin(beta) / (2 l_r))) grows with v and shrinks with |beta|
    sin_beta = jnp.minimum(jnp.abs(jnp.sin(dynamics.slip_angle(params.delta_min, params.l_r, params.l_f))),
                           jnp.abs(jnp.sin(dynamics.slip_angle(params.delta_max, params.l_r, params.l_f))))
    half = 0.5 * params.dt * end * sin_beta / params.l_r
    bounded = (half < 0.5 * jnp.pi) & ((half > 1e-6) | (end <= 1e-6))
    radius = jnp.where(end <= 1e-6, 0.0, 0.5 * params.dt * end / jnp.sin(jnp.maximum(half, 1e-6)))
    return jnp.where(bounded, travel + 2.0 * radius, jnp.inf)


def is_safe(car: CarState, accel: jax.Array, steer: jax.Array, obstacles: Obstacles | Groups, params: EnvParams,
            horizon: int) -> jax.Array:
    """Whether (accel, steer) is safe by the filter's rule (see the module's docstring)."""
    return margin(car, accel, steer, obstacles, params, horizon, PROPOSAL) > params.shield_margin


def replacement(car: CarState, accel: jax.Array, steer: jax.Array, obstacles: Obstacles | Groups, params: EnvParams,
                horizon: int, mode: str) -> tuple[jax.Array, jax.Array]:
    """The control that replaces an unsafe (accel, steer) in `mode` (see the module's docstring)."""
    if mode not in MODES:
        raise ValueError(f"env.shield_mode must be one of {MODES}, got {mode!r}")
    if mode == "backup":
        straight, turn = backup_controls(params)
        ahead = dynamics.scale_action(jnp.float32(0.0), params.delta_min, params.delta_max)
        first_steer = jnp.where(straight > 0, ahead, turn)  # each backup's own first control
        clear = pair_clearances(car, (jnp.full(straight.shape, params.a_min), first_steer),
                                jnp.maximum(straight - 1, 0), turn, obstacles, params, horizon)
        best = jnp.argmax(clear)
        return params.a_min, first_steer[best]
    grid = jnp.asarray(GRID, jnp.float32)
    ga, gs = to_physical(grid, params)
    m = grid_margins(car, obstacles, params, horizon)

    def every_backup(op):
        car, obstacles, params = op
        ga, gs = to_physical(jnp.asarray(GRID, jnp.float32), params)
        straight, turn = backup_controls(params)
        first = (jnp.repeat(ga, len(BACKUPS)), jnp.repeat(gs, len(BACKUPS)))
        clear = pair_clearances(car, first, jnp.tile(straight, len(GRID)), jnp.tile(turn, len(GRID)), obstacles,
                                params, horizon)
        return jnp.max(clear.reshape(len(GRID), len(BACKUPS)), axis=1)

    # where no grid control is safe by its own backups, every control gets every backup before the fallback
    m = subbatch.in_rounds(~jnp.any(m > params.shield_margin), every_backup, m, (car, obstacles, params))
    distance = jnp.sum((grid - to_normalised(accel, steer, params)) ** 2, axis=-1)
    safe = m > params.shield_margin
    best = jnp.where(jnp.any(safe), jnp.argmin(jnp.where(safe, distance, jnp.inf)), jnp.argmax(m))
    return ga[best], gs[best]


def filter_controls(car: CarState, accel: jax.Array, steer: jax.Array, obstacles: Obstacles, params: EnvParams,
                    horizon: int, mode: str, slots: int | None = NEAR_SLOTS) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(accel, steer, intervened): the proposed physical control where it is safe, else its `replacement`.
    `accel` and `steer` are taken as they will be applied (clipped to the limits). With `slots`, the
    paths are checked on the `grouped` obstacles that can matter, `slots` at a time (None: all at once);
    the answer is the same."""
    accel = jnp.clip(accel, params.a_min, params.a_max)
    steer = jnp.clip(steer, params.delta_min, params.delta_max)
    groups = grouped(car, obstacles, params, horizon, slots)
    unsafe = ~is_safe(car, accel, steer, groups, params, horizon)

    def replace(op):
        return replacement(*op, horizon, mode)

    new_a, new_s = subbatch.in_rounds(unsafe, replace, (accel, steer), (car, accel, steer, groups, params))
    return jnp.where(unsafe, new_a, accel), jnp.where(unsafe, new_s, steer), unsafe
