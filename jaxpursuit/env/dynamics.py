"""Kinematic bicycle model of both cars, eqs (1)-(5) of the paper, explicit Euler."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxpursuit.env import fastmath


@struct.dataclass
class CarState:
    """One car: position (m), body angle phi (rad, in (-pi, pi]), speed v (m/s), steering delta (rad)."""

    x: jax.Array
    y: jax.Array
    phi: jax.Array
    v: jax.Array
    delta: jax.Array

    @property
    def position(self) -> jax.Array:
        return jnp.stack([self.x, self.y], axis=-1)


def wrap_angle(a: jax.Array) -> jax.Array:
    """Wrap an angle into (-pi, pi]."""
    two_pi = 2.0 * jnp.pi
    return a - two_pi * jnp.ceil((a - jnp.pi) / two_pi)


def slip_angle(delta: jax.Array, l_r: jax.Array, l_f: jax.Array) -> jax.Array:
    """beta = atan(l_r / (l_r + l_f) * tan(delta)), eq (5)."""
    return jnp.arctan(l_r / (l_r + l_f) * jnp.tan(delta))


def heading(car: CarState, l_r: jax.Array, l_f: jax.Array) -> jax.Array:
    """Movement direction psi = phi + beta; used by the indices and the lidar whatever the sign of v."""
    return car.phi + slip_angle(car.delta, l_r, l_f)


def heading_vector(car: CarState, l_r: jax.Array, l_f: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(cos psi, sin psi) of the movement direction."""
    sin, cos = fastmath.sincos(heading(car, l_r, l_f))
    return cos, sin


def scale_action(action: jax.Array, lo: jax.Array, hi: jax.Array) -> jax.Array:
    """Map a normalised action in [-1, 1] linearly onto [lo, hi]; values outside are clipped."""
    u = jnp.clip(action, -1.0, 1.0)
    return lo + 0.5 * (u + 1.0) * (hi - lo)


def step_car(
    car: CarState,
    accel: jax.Array,
    delta: jax.Array,
    l_r: jax.Array,
    l_f: jax.Array,
    dt: jax.Array,
    v_min: jax.Array,
    v_max: jax.Array,
) -> tuple[CarState, jax.Array, jax.Array]:
    """One Euler step of eqs (1)-(4) with this step's steering `delta` (physical units).

    Returns the new car and (cos, sin) of its movement direction psi = phi_new + beta. The slip angle
    enters only through cos(beta) = 1 / sqrt(1 + tan(beta)^2) and sin(beta) = tan(beta) cos(beta), with
    tan(beta) = l_r / (l_r + l_f) tan(delta) from eq (5): the same numbers as the arctan form at a
    third of the transcendental cost, which dominates the step on CPU.
    """
    sin_d, cos_d = fastmath.sincos(delta)
    tan_beta = l_r / (l_r + l_f) * sin_d / cos_d
    cos_beta = jax.lax.rsqrt(1.0 + tan_beta * tan_beta)
    sin_beta = tan_beta * cos_beta
    sin_phi, cos_phi = fastmath.sincos(car.phi)
    x = car.x + dt * car.v * (cos_phi * cos_beta - sin_phi * sin_beta)
    y = car.y + dt * car.v * (sin_phi * cos_beta + cos_phi * sin_beta)
    phi = wrap_angle(car.phi + dt * car.v * sin_beta / l_r)
    v = jnp.clip(car.v + dt * accel, v_min, v_max)
    sin_phi, cos_phi = fastmath.sincos(phi)
    new = CarState(x=x, y=y, phi=phi, v=v, delta=delta)
    return new, cos_phi * cos_beta - sin_phi * sin_beta, sin_phi * cos_beta + cos_phi * sin_beta
