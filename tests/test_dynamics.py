import math

import jax.numpy as jnp
import numpy as np
import pytest

from jaxpursuit.env import dynamics
from jaxpursuit.env.dynamics import CarState


def car(x=0.0, y=0.0, phi=0.0, v=0.0, delta=0.0):
    def f(a):
        return jnp.asarray(a, jnp.float32)
    return CarState(x=f(x), y=f(y), phi=f(phi), v=f(v), delta=f(delta))


def reference_step(x, y, phi, v, a, delta, l_r, l_f, dt, v_min, v_max):
    """Eqs (1)-(5) exactly as the paper writes them, explicit Euler, in float64."""
    beta = math.atan(l_r / (l_r + l_f) * math.tan(delta))
    x2 = x + dt * v * math.cos(phi + beta)
    y2 = y + dt * v * math.sin(phi + beta)
    phi2 = phi + dt * v * math.sin(beta) / l_r
    phi2 = math.atan2(math.sin(phi2), math.cos(phi2))
    v2 = min(max(v + dt * a, v_min), v_max)
    return x2, y2, phi2, v2, phi2 + beta


@pytest.mark.parametrize(
    "state,a,delta",
    [((1.0, -2.0, 0.3, 5.0), 1.0, 0.4), ((0.0, 0.0, 3.1, 9.5), 3.0, -0.6), ((5.0, 5.0, -3.0, 0.0), -2.0, 0.2),
     ((0.0, 0.0, 1.0, -2.0), 0.5, 0.5)],
)
def test_step_matches_equations_1_to_5(state, a, delta):
    x, y, phi, v = state
    l_r, l_f, dt = 1.25, 1.5, 0.1
    new, cos_psi, sin_psi = dynamics.step_car(car(x, y, phi, v), a, delta, l_r, l_f, dt, -3.0, 10.0)
    x2, y2, phi2, v2, psi2 = reference_step(x, y, phi, v, a, delta, l_r, l_f, dt, -3.0, 10.0)
    np.testing.assert_allclose([float(new.x), float(new.y), float(new.v)], [x2, y2, v2], atol=2e-6)
    assert abs(math.remainder(float(new.phi) - phi2, 2 * math.pi)) < 2e-6
    np.testing.assert_allclose([float(cos_psi), float(sin_psi)], [math.cos(psi2), math.sin(psi2)], atol=2e-6)
    assert float(new.delta) == pytest.approx(delta)


def test_speed_is_clipped_and_heading_wrapped():
    new, _, _ = dynamics.step_car(car(v=9.9), 3.0, 0.0, 1.25, 1.25, 0.1, 0.0, 10.0)
    assert float(new.v) == pytest.approx(10.0)
    new, _, _ = dynamics.step_car(car(v=0.1), -3.0, 0.0, 1.25, 1.25, 0.1, 0.0, 10.0)
    assert float(new.v) == 0.0
    # A hard left turn past +pi wraps into (-pi, pi].
    new, _, _ = dynamics.step_car(car(phi=3.1, v=10.0), 0.0, 0.6, 1.25, 1.25, 0.1, 0.0, 10.0)
    assert -math.pi < float(new.phi) <= math.pi and float(new.phi) < 0


def test_wrap_angle_range():
    a = jnp.array([-math.pi, math.pi, 3 * math.pi, -3 * math.pi, 0.0, 7.0, -7.0], jnp.float32)
    w = np.asarray(dynamics.wrap_angle(a))
    assert np.all(w > -math.pi - 1e-6) and np.all(w <= math.pi + 1e-6)
    np.testing.assert_allclose(np.cos(w), np.cos(np.asarray(a)), atol=1e-5)
    assert w[0] == pytest.approx(math.pi)


def test_scale_action_linear_and_clipped():
    lo, hi = jnp.float32(-3.0), jnp.float32(5.0)
    out = dynamics.scale_action(jnp.array([-1.0, 0.0, 1.0, 2.0, -7.0]), lo, hi)
    np.testing.assert_allclose(np.asarray(out), [-3.0, 1.0, 5.0, 5.0, -3.0])


def test_reversing_moves_against_psi_but_psi_stays_the_heading():
    new, cos_psi, sin_psi = dynamics.step_car(car(phi=0.5, v=-2.0), 0.0, 0.0, 1.25, 1.25, 0.1, -5.0, 10.0)
    assert float(new.x) < 0 and float(new.y) < 0  # moved backwards
    assert float(cos_psi) == pytest.approx(math.cos(0.5), abs=1e-6)  # psi is phi + beta, not flipped
    assert float(sin_psi) == pytest.approx(math.sin(0.5), abs=1e-6)


def test_heading_vector_matches_step_output():
    c = car(phi=1.0, v=4.0, delta=0.3)
    cos_psi, sin_psi = dynamics.heading_vector(c, 1.25, 1.25)
    beta = math.atan(0.5 * math.tan(0.3))
    assert float(cos_psi) == pytest.approx(math.cos(1.0 + beta), abs=1e-6)
    assert float(sin_psi) == pytest.approx(math.sin(1.0 + beta), abs=1e-6)
