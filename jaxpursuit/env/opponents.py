"""Car B's policies (Table 1): straight line and circle at uniform or varying speed, random
maneuvering, a frozen actor network (self-play) and external control; plus the avoidance layer
that keeps scripted and random B from ending episodes by its own blunders.

Scripted speeds are tracked by a proportional controller a = k (v_target - v). Random maneuvering is a
sum of sinusoids with per-episode random periods, phases and weights in both the steering and the
target speed: smooth, different every episode, and needing no per-step random numbers. Varying speed
(curriculum I) uses the same sinusoids on the target speed.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
from flax import struct

from jaxpursuit.env import fastmath, geometry, scene
from jaxpursuit.env.params import B_CIRCLE, B_POLICY, B_RANDOM, B_STRAIGHT

if TYPE_CHECKING:
    from jaxpursuit.env.dynamics import CarState
    from jaxpursuit.env.params import EnvParams

N_HARMONICS = 2  # sinusoids per channel (speed, steering)
SPEED_GAIN = 1.0  # 1/s, proportional speed tracking


@struct.dataclass
class OpponentState:
    """B's maneuver for the episode, drawn at reset. Arrays of shape (H,) are per harmonic."""

    kind: jax.Array  # int32 index into params.b_mix: 0 straight, 1 circle, 2 random, 3 policy
    member: jax.Array  # int32 index into params.b_pool: the pool member a policy B plays (0 otherwise)
    cruise: jax.Array  # mean target speed (m/s)
    speed_amp: jax.Array  # (H,) m/s; all 0 for a uniform speed
    speed_omega: jax.Array  # (H,) rad/s
    speed_phase: jax.Array  # (H,) rad
    turn: jax.Array  # signed steering of the circle (rad)
    steer_amp: jax.Array  # (H,) fractions of the steering limit, summing to 1
    steer_omega: jax.Array  # (H,)
    steer_phase: jax.Array  # (H,)


N_UNIFORMS = 1 + 8 * N_HARMONICS


def categorical(u: jax.Array, weights: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(index drawn with probabilities proportional to `weights` from u in [0, 1), u rescaled to [0, 1)
    within the drawn index's interval: a second uniform, independent of the index)."""
    total = jnp.sum(weights)
    cdf = jnp.cumsum(weights) / jnp.where(total > 0, total, 1.0)
    # In float32 the cdf may end just below 1; from the last index of positive weight on it is set to
    # exactly 1 so that no u < 1 reaches an index of zero weight.
    idx = jnp.arange(cdf.shape[0])
    last = jnp.max(jnp.where(weights > 0, idx, 0))
    cdf = jnp.where(idx >= last, 1.0, cdf)
    k = jnp.sum(u >= cdf[:-1]).astype(jnp.int32)
    lo = jnp.where(k > 0, cdf[jnp.maximum(k - 1, 0)], 0.0)
    rest = (u - lo) / jnp.maximum(cdf[k] - lo, 1e-30)
    return k, jnp.clip(rest, 0.0, 1.0 - 2.0**-24)


def sample(u: jax.Array, params: EnvParams) -> OpponentState:
    """Draw B's kind from b_mix (and a policy B's pool member from b_pool, with the same uniform
    rescaled) and its maneuver's parameters from N_UNIFORMS uniforms."""
    h = N_HARMONICS
    kind, rest = categorical(u[0], params.b_mix)
    member = jnp.where(kind == B_POLICY, categorical(rest, params.b_pool)[0], 0)
    u = u[1:].reshape(8, h)
    cruise = params.b_speed_min + u[0, 0] * (params.b_speed_max - params.b_speed_min)
    varying = u[0, 1] < params.b_varying_prob
    # Let the target speed swing over the whole allowed range; the controller clips it there.
    swing = 0.5 * (params.b_speed_max - params.b_speed_min)
    speed_amp = jnp.where(varying | (kind == B_RANDOM), swing * u[1] / jnp.sum(u[1]), 0.0)
    # Circle of radius R: sin(beta) = l_r / R (eq (3) at steady state), then eq (5) for the steering.
    radius = params.b_circle_radius_min + u[2, 0] * (params.b_circle_radius_max - params.b_circle_radius_min)
    beta = jnp.arcsin(jnp.clip(params.l_r / radius, -1.0, 1.0))
    delta = jnp.arctan(jnp.tan(beta) * (params.l_r + params.l_f) / params.l_r)
    delta = jnp.clip(delta, 0.0, jnp.minimum(-params.delta_min, params.delta_max))
    turn = jnp.where(u[2, 1] < 0.5, delta, -delta)
    period = params.b_maneuver_period_max - params.b_maneuver_period_min

    def omega(w):
        return 2.0 * jnp.pi / (params.b_maneuver_period_min + w * period)

    return OpponentState(
        kind=kind, member=member, cruise=cruise, speed_amp=speed_amp, speed_omega=omega(u[3]),
        speed_phase=2.0 * jnp.pi * u[4],
        turn=turn, steer_amp=u[5] / jnp.sum(u[5]), steer_omega=omega(u[6]), steer_phase=2.0 * jnp.pi * u[7],
    )


def scripted_controls(
    opp: OpponentState, car: CarState, t: jax.Array, params: EnvParams
) -> tuple[jax.Array, jax.Array]:
    """Physical (accel, steering) of the straight / circle / random maneuvers at time t (s)."""
    v_target = opp.cruise + jnp.sum(opp.speed_amp * fastmath.sin(opp.speed_omega * t + opp.speed_phase), axis=-1)
    v_target = jnp.clip(v_target, params.b_speed_min, params.b_speed_max)
    steer_max = jnp.minimum(-params.delta_min, params.delta_max)
    wander = steer_max * jnp.sum(opp.steer_amp * fastmath.sin(opp.steer_omega * t + opp.steer_phase), axis=-1)
    steer = jnp.where(opp.kind == B_STRAIGHT, 0.0, jnp.where(opp.kind == B_CIRCLE, opp.turn, wander))
    return SPEED_GAIN * (v_target - car.v), steer


def _push(
    px, py, obstacles: scene.Obstacles, params: EnvParams, dist: jax.Array
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Repulsive field (x, y) at a point: every wall and obstacle closer than `dist` pushes along its
    outward normal with weight (dist - clearance) / dist; also the point's clearance, from the same
    distances (XLA drops it where unused)."""

    def weight(clear):
        return jnp.clip((dist - clear) / dist, 0.0, None)

    push_x = weight(px - params.x_min) - weight(params.x_max - px)
    push_y = weight(py - params.y_min) - weight(params.y_max - py)
    d = None
    if obstacles.count > 0:
        o = obstacles
        d, nx, ny = geometry.rounded_box_sdf_normal(px, py, o.cx, o.cy, o.ex, o.ey, o.er, o.cos, o.sin)
        w = weight(d)  # 0 for unused slots (distance ~1e30)
        # Both components in one reduction over a stacked (2, K) array.
        push = jnp.sum(jnp.stack([w * nx, w * ny], axis=-2), axis=-1)
        push_x, push_y = push_x + push[..., 0], push_y + push[..., 1]
    return push_x, push_y, scene.clearance(px, py, obstacles, params, sdf=d)


def body_range(params: EnvParams) -> jax.Array:
    """How far from B an obstacle can still count in `body_sense` (its collision check included)."""
    return params.car_radius + 0.5 * params.b_avoid_dist


def body_sense(px, py, obstacles: scene.Obstacles, params: EnvParams) -> tuple[jax.Array, jax.Array]:
    """B's clearance at its position (for the collision check) and the avoidance field there, (2,),
    from one pass over the obstacles. The env keeps the field in `EnvState.b_push` for B's next step,
    whose start is this position, so the avoidance layer needs no second pass at the car."""
    push_x, push_y, clear = _push(px, py, obstacles, params, body_range(params))
    return clear, jnp.stack([push_x, push_y], axis=-1)


def _ahead(car: CarState, params: EnvParams) -> jax.Array:
    return params.car_radius + jnp.abs(car.v) * params.b_avoid_lookahead


def avoid(
    accel: jax.Array, steer: jax.Array, car: CarState, cos_phi: jax.Array, sin_phi: jax.Array,
    obstacles: scene.Obstacles, params: EnvParams, body_push: jax.Array,
) -> tuple[jax.Array, jax.Array]:
    """Blend a maneuver with a repulsive field sensed at the car and at a look-ahead point.

    Walls and obstacles push (see `_push`) at q = p + (car_radius + |v| lookahead) u, u the body
    direction, within `b_avoid_dist`, and at the car's own position p within car_radius plus half of
    it (`body_push`, from `body_sense`); with strength s = min(2 |push|, 1) b_avoid, B blends its
    maneuver's steering toward u + 2 push and brakes, both in proportion to s (b_avoid = 0 switches
    the layer off). Share of 50 s episodes that B ends by colliding, A parked
    (`python -m bench.b_avoidance`), without / with the layer:
    Table 1 stage I 73% / 2%, III 93% / 7%, IV 97% / 12%, stage VI's scene 98% / 32%.
    """
    ux, uy = cos_phi, sin_phi
    ahead = _ahead(car, params)
    qx, qy = car.x + ahead * ux, car.y + ahead * uy
    ahead_x, ahead_y, _ = _push(qx, qy, obstacles, params, params.b_avoid_dist)
    # Sensing at the car too catches what it is passing, which the look-ahead point has left behind.
    push_x, push_y = ahead_x + body_push[..., 0], ahead_y + body_push[..., 1]
    strength = jnp.minimum(2.0 * jnp.sqrt(push_x * push_x + push_y * push_y), 1.0) * params.b_avoid
    want_x, want_y = ux + 2.0 * push_x, uy + 2.0 * push_y
    cross = ux * want_y - uy * want_x
    dot = ux * want_x + uy * want_y
    # A monotone stand-in for the turn angle atan2(cross, dot) in [-2, 2] (no atan2: it is the
    # costliest op of the step): sin of the angle ahead, and 2 - |sin| past 90 degrees.
    sin_turn = cross * jax.lax.rsqrt(jnp.maximum(cross * cross + dot * dot, 1e-12))
    side = jnp.where(cross >= 0.0, 1.0, -1.0)
    turn = jnp.where(dot >= 0.0, sin_turn, side * (2.0 - jnp.abs(sin_turn)))
    steer_avoid = jnp.clip(turn, params.delta_min, params.delta_max)
    steer = (1.0 - strength) * steer + strength * steer_avoid
    brake = params.a_min * strength * (car.v > 0.5 * params.b_speed_min)
    accel = (1.0 - strength) * accel + brake
    return accel, steer
