"""Classical controllers on the same egocentric observation the learned actor sees, usable as A or as B.

`act(params, obs) -> action in [-1, 1]^2` has the actor's signature, so a controller drives A in
`metrics.make_evaluator(env, act, ...)` and B through `PursuitEnv(opponent_apply=act,
opponent_params=make(...))`. The kind is a traced value: one compiled program serves all three.

- pure pursuit (kind 0): steer along the arc to the other car's best attack point p0 (eq 6),
  delta = atan(2 L sin(alpha) / l_d), speed from the distance to p0;
- proportional navigation (kind 1): yaw rate N * (line-of-sight rate to p0) plus a heading term that
  turns the car round when p0 is behind;
- evasive (kind 2), a harder scripted B: with the pursuer behind it, a break turn towards the
  pursuer's side at 70% of full speed (the pursuer overshoots); with the pursuer in front, pure
  pursuit of the pursuer's own attack point; obstacles first.

Every kind adds artificial-potential-field avoidance from its lidar: each ray closer than
`avoid_dist` pushes the steering away from its side with weight 1/d - 1/avoid_dist, and the front
ray slows the car down as it closes on an obstacle.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxpursuit.env import PursuitEnv
from jaxpursuit.env.observation import EGOCENTRIC
from jaxpursuit.env.params import EnvParams
from jaxpursuit.env.scene import ray_offsets

KINDS = ("pure_pursuit", "proportional_navigation", "evasive")
TURN_SPEED = 0.3  # of v_max: the least speed of a pursuer not yet at p0
EVASIVE_SPEED = 0.7  # of v_max: fast enough to outrun a slow pursuer, slow enough to steer round obstacles


@struct.dataclass
class ControllerParams:
    kind: jax.Array  # int32 index into KINDS
    nav_gain: jax.Array  # N of proportional navigation
    heading_gain: jax.Array  # 1/s, yaw rate per rad of bearing to p0 (PN's turn-round term)
    speed_gain: jax.Array  # 1/s, target speed per m of distance to p0
    avoid_gain: jax.Array  # rad of steering per unit of potential; 0 switches avoidance off
    avoid_dist: jax.Array  # m, rays closer than this repel
    # What decoding the observation and mapping the action need (copied from EnvParams).
    diagonal: jax.Array
    v_max: jax.Array
    lidar_range: jax.Array
    wheelbase: jax.Array
    a_min: jax.Array
    a_max: jax.Array
    delta_min: jax.Array
    delta_max: jax.Array
    offsets: jax.Array  # (n_rays,) ray angles about psi


def make(env: PursuitEnv, env_params: EnvParams, kind: str = "pure_pursuit", nav_gain: float = 3.0,
         heading_gain: float = 1.5, speed_gain: float = 0.5, avoid_gain: float = 2.0,
         avoid_dist: float = 10.0) -> ControllerParams:
    """Controller values for `env` (egocentric observations only); a bad value names the field."""
    if env.obs_mode not in EGOCENTRIC:
        raise ValueError(f"obs_mode: the controllers read egocentric observations {EGOCENTRIC}, the env has "
                         f"{env.obs_mode!r}")
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    for name, value in (("nav_gain", nav_gain), ("heading_gain", heading_gain), ("speed_gain", speed_gain),
                        ("avoid_gain", avoid_gain), ("avoid_dist", avoid_dist)):
        if not value >= 0:
            raise ValueError(f"{name} must be >= 0, got {value!r}")
    f = jnp.float32
    p = env_params
    return ControllerParams(
        kind=jnp.int32(KINDS.index(kind)), nav_gain=f(nav_gain), heading_gain=f(heading_gain),
        speed_gain=f(speed_gain), avoid_gain=f(avoid_gain), avoid_dist=f(max(avoid_dist, 1e-3)),
        diagonal=f(p.diagonal), v_max=f(p.v_max), lidar_range=f(p.lidar_range), wheelbase=f(p.l_r + p.l_f),
        a_min=f(p.a_min), a_max=f(p.a_max), delta_min=f(p.delta_min), delta_max=f(p.delta_max),
        offsets=jnp.asarray(ray_offsets(env.n_rays, p.lidar_fov), jnp.float32))


def _normalise(x: jax.Array, lo: jax.Array, hi: jax.Array) -> jax.Array:
    return jnp.clip(2.0 * (x - lo) / (hi - lo) - 1.0, -1.0, 1.0)


def act(cp: ControllerParams, obs: jax.Array) -> jax.Array:
    """(..., obs_size) egocentric observations -> (..., 2) normalised (acceleration, steering)."""
    rel = obs[..., 0:2] * cp.diagonal  # the other car, in my frame (x ahead, y left)
    p0 = obs[..., 2:4] * cp.diagonal  # its best attack point
    c_o, s_o = obs[..., 4], obs[..., 5]  # its heading relative to mine
    v_me, v_o = obs[..., 6] * cp.v_max, obs[..., 7] * cp.v_max
    lidar = obs[..., 12:12 + cp.offsets.shape[-1]] * cp.lidar_range  # what follows (egocentric_near's) unread
    L = cp.wheelbase

    dist_p0 = jnp.maximum(jnp.hypot(p0[..., 0], p0[..., 1]), 1e-3)
    bearing = jnp.arctan2(p0[..., 1], p0[..., 0])
    # Pure pursuit: the arc through p0 tangent to my heading.
    steer_pp = jnp.arctan(2.0 * L * jnp.sin(bearing) / jnp.maximum(dist_p0, 2.0 * L))
    # With p0 behind, sin(bearing) fades to 0 and the arc would lead away: turn round at full lock.
    steer_pp = jnp.where(jnp.cos(bearing) < 0, jnp.where(bearing >= 0, cp.delta_max, cp.delta_min), steer_pp)
    # Proportional navigation: p0 moves with the other car; my velocity is (v_me, 0) in my frame.
    vx, vy = v_o * c_o - v_me, v_o * s_o
    los_rate = (p0[..., 0] * vy - p0[..., 1] * vx) / (dist_p0 * dist_p0)
    yaw_rate = cp.nav_gain * los_rate + cp.heading_gain * bearing * (jnp.abs(bearing) > 0.5 * jnp.pi)
    steer_pn = jnp.arctan(L * yaw_rate / jnp.maximum(v_me, 1.0))
    # A car turns only while it moves: keep a turning speed until p0 is reached.
    floor = jnp.where(dist_p0 > 2.0 * L, TURN_SPEED * cp.v_max, 0.0)
    speed_chase = jnp.clip(v_o + cp.speed_gain * dist_p0 * jnp.cos(bearing), floor, cp.v_max)
    # Evasive: with the pursuer behind, a break turn towards its side (its bearing swings forward and
    # it overshoots); with it in front, turn on it and pursue its attack point (fight back).
    threat = jnp.arctan2(rel[..., 1], rel[..., 0])
    behind = jnp.abs(threat) > 0.5 * jnp.pi
    steer_ev = jnp.where(behind, jnp.where(threat >= 0, cp.delta_max, cp.delta_min), steer_pp)

    steer = jnp.select([cp.kind == 0, cp.kind == 1], [steer_pp, steer_pn], steer_ev)
    speed = jnp.where((cp.kind == 2) & behind, EVASIVE_SPEED * cp.v_max, speed_chase)

    # Artificial potential field on the lidar: rays on the left push right and vice versa; an
    # obstacle dead ahead pushes towards the side with more room.
    near = jnp.clip(1.0 / jnp.maximum(lidar, 0.1) - 1.0 / cp.avoid_dist, 0.0, None)
    side = jnp.sin(cp.offsets)
    room = jnp.sum(side * lidar, axis=-1)
    front = near[..., 0] * jnp.where(room >= 0, 1.0, -1.0)
    push = cp.avoid_gain * (front - jnp.sum(near * side, axis=-1))
    # Near an obstacle the push overrides the evader's goal: it has no target to give up.
    steer = jnp.where((cp.kind == 2) & (jnp.abs(push) > 0.05), 0.0, steer) + push
    speed = jnp.minimum(speed, cp.v_max * jnp.clip(lidar[..., 0] / cp.avoid_dist, 0.2, 1.0)
                        + cp.v_max * (cp.avoid_gain == 0))
    accel = jnp.clip(2.0 * (speed - v_me), cp.a_min, cp.a_max)
    return jnp.stack([_normalise(accel, cp.a_min, cp.a_max), _normalise(steer, cp.delta_min, cp.delta_max)], -1)
