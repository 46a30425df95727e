"""The paper's indices and reward: I1 (6), I2 (7), I_T (8), the distance penalty (24), reward (25).

A car is given by its position (x, y) and the unit vector (ux, uy) of its movement direction psi,
whatever the sign of v; components are passed separately so XLA vectorises over envs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp

if TYPE_CHECKING:
    from jaxpursuit.env.params import EnvParams

_EPS = 1e-6


def _cos_to(ux, uy, vx, vy) -> jax.Array:
    """cos of the angle between unit vector u and v; 0 where v vanishes (the cars coincide)."""
    n = jnp.sqrt(vx * vx + vy * vy)
    return jnp.where(n > _EPS, (ux * vx + uy * vy) / jnp.maximum(n, _EPS), 0.0)


def attack_index(px, py, ux, uy, qx, qy, wx, wy, params: EnvParams) -> jax.Array:
    """I1 of the car (p, u) on the car (q, w), eq (6):
    (w1 cos<v_p, v_q> + w2 cos<v_p, q - p>) / (|p - p0_q| + d0), with p0_q = q - attack_dist * w."""
    cos_heading = ux * wx + uy * wy
    cos_los = _cos_to(ux, uy, qx - px, qy - py)
    gx = px - (qx - params.attack_dist * wx)
    gy = py - (qy - params.attack_dist * wy)
    return (params.w1 * cos_heading + params.w2 * cos_los) / (jnp.sqrt(gx * gx + gy * gy) + params.d0)


def obstacle_index(v: jax.Array, front_lidar: jax.Array, d0: jax.Array) -> jax.Array:
    """I2, eq (7): -|v| / (d + d0), and 0 where the front ray detects nothing (d = inf)."""
    finite = jnp.isfinite(front_lidar)
    return jnp.where(finite, -jnp.abs(v) / (jnp.where(finite, front_lidar, 0.0) + d0), 0.0)


def total_index(i1: jax.Array, i2: jax.Array, params: EnvParams) -> jax.Array:
    """I_T = k1 I1 + k2 I2, eq (8)."""
    return params.k1 * i1 + params.k2 * i2


def distance_penalty(distance: jax.Array, params: EnvParams) -> jax.Array:
    """P_A, eq (24): -w4 when the cars are farther apart than half the arena's diagonal, else 0."""
    return jnp.where(distance > 0.5 * params.diagonal, -params.w4, 0.0)


def stall(v: jax.Array, params: EnvParams) -> jax.Array:
    """The stall cost's share at speed v: 1 at standstill, falling linearly to 0 at stall_speed."""
    return jnp.clip(1.0 - jnp.abs(v) / params.stall_speed, 0.0, 1.0)


def reward(i1: jax.Array, i2: jax.Array, penalty: jax.Array, collided: jax.Array, params: EnvParams,
           i1_other: jax.Array | float = 0.0, v: jax.Array | float = 1e9,
           capture: jax.Array | float = 0.0) -> jax.Array:
    """r = k1 I1 + k2 I2 + k3 P, eqs (8), (25), minus `collision_penalty` when A collides; minus
    k_rel k1 I1 of the other car on A (its attack index) and stall_cost times `stall(v)`; plus
    capture_reward times `capture` (+1 when A captures B, -1 when B captures A). With
    collision_penalty = k_rel = stall_cost = capture_reward = 0 this is the paper's (25)."""
    return (total_index(i1, i2, params) + params.k3 * penalty - params.collision_penalty * collided
            - params.k_rel * params.k1 * i1_other - params.stall_cost * stall(v, params)
            + params.capture_reward * capture)


def steps_of(seconds: jax.Array, params: EnvParams) -> jax.Array:
    """The whole number of steps that last at least `seconds`."""
    return jnp.ceil(seconds / params.dt - 1e-4).astype(jnp.int32)


def holding(in_sector: jax.Array, distance: jax.Array, params: EnvParams) -> jax.Array:
    """Whether a car in the other's attack sector (`in_attack_sector`) is also within attack_dist of it."""
    return in_sector & (distance <= params.attack_dist)


def captured(held: jax.Array, params: EnvParams) -> jax.Array:
    """Whether a car that has held the other for `held` steps in a row has captured it (capture_time)."""
    return held >= steps_of(params.capture_time, params)


def in_attack_sector(px, py, ux, uy, qx, qy, wx, wy, params: EnvParams) -> jax.Array:
    """Whether the car (p, u) is in the rear attack sector of the car (q, w) - apex at q, half-angle
    attack_angle about -w - and points at it within attack_angle (the paper's <v_A, p_B - p_A> <= alpha)."""
    cos_a = jnp.cos(params.attack_angle)
    behind = _cos_to(-wx, -wy, px - qx, py - qy) >= cos_a
    aimed = _cos_to(ux, uy, qx - px, qy - py) >= cos_a
    return behind & aimed
