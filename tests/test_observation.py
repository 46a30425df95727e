"""Observations (observation.py): exact paper-mode values of eq (22), egocentric values and invariance to
rotating and translating the encounter, finiteness, dtype and sizes."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxpursuit.env import CarState, PursuitEnv, observation, scene

observe = jax.jit(observation.observe, static_argnums=0)


def car(x=0.0, y=0.0, phi=0.0, v=0.0, delta=0.0):
    def f(a):
        return jnp.asarray(a, jnp.float32)
    return CarState(x=f(x), y=f(y), phi=f(phi), v=f(v), delta=f(delta))


def unit(psi):
    return jnp.float32(math.cos(psi)), jnp.float32(math.sin(psi))


def lidar(*d):
    return jnp.asarray(d, jnp.float32)


@pytest.fixture(scope="module")
def params():
    return PursuitEnv().make_params()


@pytest.fixture(scope="module")
def offset_params():
    """An arena not centred on the origin and not square, so scaling by centre and half-widths shows."""
    return PursuitEnv().make_params(x_min=-20.0, x_max=80.0, y_min=-10.0, y_max=30.0, lidar_range=25.0, v_max=10.0)


# ---------------------------------------------------------------- paper mode, eq (22)
def test_paper_mode_exact_values(offset_params):
    """[x, y, phi/pi, v/v_max] of self then other, positions mapped to [-1, 1] by the arena, then
    min(d, range)/range per ray (inf and beyond-range rays read 1)."""
    me = car(55.0, 0.0, 1.0, 4.0, 0.3)
    other = car(5.0, 30.0, -3.0, 10.0, -0.2)
    got = np.asarray(observe("paper", me, unit(1.1), other, unit(-2.9), lidar(12.5, np.inf, 40.0), offset_params))
    # arena centre (30, 10), half-widths (50, 20)
    want = [0.5, -0.5, 1.0 / math.pi, 0.4, -0.5, 1.0, -3.0 / math.pi, 1.0, 0.5, 1.0, 1.0]
    assert got.shape == (observation.obs_size("paper", 3),) == (11,)
    np.testing.assert_allclose(got, want, atol=1e-6)
    one_ray = observe("paper", me, unit(1.1), other, unit(-2.9), lidar(5.0), offset_params)
    assert one_ray.shape == (9,)  # exactly eq (22) with n_rays = 1
    np.testing.assert_allclose(np.asarray(one_ray)[8], 0.2, atol=1e-7)


def test_paper_mode_corners_map_to_unit_square(offset_params):
    """The arena's corners map to (+-1, +-1)."""
    other = car(80.0, 30.0)
    got = np.asarray(observe("paper", car(-20.0, -10.0), unit(0.0), other, unit(0.0), lidar(1.0), offset_params))
    np.testing.assert_allclose(got[[0, 1, 4, 5]], [-1.0, -1.0, 1.0, 1.0], atol=1e-6)


# ---------------------------------------------------------------- egocentric mode
def test_egocentric_exact_values_other_straight_ahead(params):
    """Other car straight ahead at distance d: rel = (d/diag, 0); p0 = other - attack_dist u_other in my
    frame; relative heading (cos, sin); speeds / v_max; own pose scaled; (cos psi, sin psi); lidar."""
    psi, dpsi, d = math.pi / 3, 0.5, 20.0
    mx, my = 10.0, 5.0
    me = car(mx, my, psi - 0.05, 6.0, 0.1)
    other = car(mx + d * math.cos(psi), my + d * math.sin(psi), psi + dpsi, 3.0, 0.0)
    got = np.asarray(observe("egocentric", me, unit(psi), other, unit(psi + dpsi), lidar(10.0, np.inf), params))
    diag = math.hypot(100.0, 100.0)
    a = 5.0  # attack_dist
    want = [d / diag, 0.0, (d - a * math.cos(dpsi)) / diag, -a * math.sin(dpsi) / diag, math.cos(dpsi),
            math.sin(dpsi), 0.6, 0.3, mx / 50.0, my / 50.0, math.cos(psi), math.sin(psi), 0.4, 1.0]
    assert got.shape == (observation.obs_size("egocentric", 2),) == (14,)
    np.testing.assert_allclose(got, want, atol=1e-6)


coord = st.floats(-45.0, 45.0, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)
speed = st.floats(0.0, 10.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(ax=coord, ay=coord, apsi=angle, av=speed, bx=coord, by=coord, bpsi=angle, bv=speed, theta=angle,
       tx=coord, ty=coord)
def test_egocentric_head_invariant_to_rigid_motion(params, ax, ay, apsi, av, bx, by, bpsi, bv, theta, tx, ty):
    """Rotating both cars by theta about the origin and translating by t leaves the first 8 components
    (relative position, p0, relative heading, speeds) unchanged."""
    c, s = math.cos(theta), math.sin(theta)

    def moved(x, y, psi, v):
        return car(c * x - s * y + tx, s * x + c * y + ty, psi + theta, v), unit(psi + theta)

    li = lidar(7.0)
    base = observe("egocentric", car(ax, ay, apsi, av), unit(apsi), car(bx, by, bpsi, bv), unit(bpsi), li, params)
    (me2, u_me2), (other2, u_other2) = moved(ax, ay, apsi, av), moved(bx, by, bpsi, bv)
    got = observe("egocentric", me2, u_me2, other2, u_other2, li, params)
    np.testing.assert_allclose(np.asarray(got)[:8], np.asarray(base)[:8], atol=2e-5)


def test_egocentric_pose_part_is_not_invariant(params):
    """Sanity check of the split: the own-pose components (8..11) do move with the encounter."""
    base = observe("egocentric", car(1.0, 2.0), unit(0.3), car(9.0, 4.0), unit(1.0), lidar(3.0), params)
    shifted = observe("egocentric", car(21.0, 2.0), unit(0.3), car(29.0, 4.0), unit(1.0), lidar(3.0), params)
    np.testing.assert_allclose(np.asarray(shifted)[:8], np.asarray(base)[:8], atol=1e-6)
    assert float(shifted[8] - base[8]) == pytest.approx(0.4, abs=1e-6)


# ---------------------------------------------------------------- finiteness, dtype, sizes
@pytest.mark.parametrize("mode", ["egocentric", "paper"])
@pytest.mark.parametrize("n_rays", [1, 3])
def test_finite_float32_for_inf_lidar_and_coincident_stopped_cars(params, mode, n_rays):
    """All-inf lidar, and both cars at one point with v = 0, give a finite float32 vector of obs_size."""
    same = car(0.0, 0.0, 0.0, 0.0)
    inf = jnp.full((n_rays,), jnp.inf, jnp.float32)
    for me, other, li in ((car(3.0, -4.0, 2.0, 5.0), car(-10.0, 8.0, -1.0, 2.0), inf), (same, same, inf),
                          (same, same, jnp.zeros((n_rays,), jnp.float32))):
        obs = observe(mode, me, unit(0.0), other, unit(0.0), li, params)
        assert obs.dtype == jnp.float32
        assert obs.shape == (observation.obs_size(mode, n_rays),)
        assert np.all(np.isfinite(np.asarray(obs)))
    obs = np.asarray(observe(mode, same, unit(0.0), same, unit(0.0), inf, params))
    np.testing.assert_array_equal(obs[-n_rays:], 1.0)


def test_obs_size_values_and_unknown_mode():
    """obs_size is 8 + n_rays (paper) or 12 + n_rays (egocentric); any other mode is a ValueError."""
    assert observation.obs_size("paper", 1) == 9 and observation.obs_size("paper", 5) == 13
    assert observation.obs_size("egocentric", 1) == 13 and observation.obs_size("egocentric", 4) == 16
    for bad in ("pixels", "Paper", ""):
        with pytest.raises(ValueError, match="obs_mode"):
            observation.obs_size(bad, 1)


def test_egocentric_near_appends_the_nearest_surface_in_my_frame(params):
    """egocentric's entries, then the nearest surface (distance / lidar_range, the unit vector toward it in
    my frame): a circle of radius 2 centred 10 m along +y is 8 m away, on the left of a car heading +x and
    ahead of one heading +y; out of lidar_range (25 m) the three read (1, 0, 0)."""
    circle = scene.Obstacles.make([[0.0, 10.0]], [[2.0, 2.0]], [0.0], [0], [True])
    other, li = car(20.0, -20.0, 0.0, 3.0), lidar(7.0, np.inf)

    def both(me, psi, obstacles):
        near = scene.nearest_surface(me.x, me.y, obstacles, params)
        got = np.asarray(observe("egocentric_near", me, unit(psi), other, unit(0.0), li, params, near))
        base = np.asarray(observe("egocentric", me, unit(psi), other, unit(0.0), li, params))
        return got, base

    got, base = both(car(0.0, 0.0), 0.0, circle)
    assert got.shape == (observation.obs_size("egocentric_near", 2),) == (17,)
    np.testing.assert_array_equal(got[:14], base)
    np.testing.assert_allclose(got[14:], [8.0 / 25.0, 0.0, 1.0], atol=1e-6)
    got, _ = both(car(0.0, 0.0, math.pi / 2), math.pi / 2, circle)
    np.testing.assert_allclose(got[14:], [8.0 / 25.0, 1.0, 0.0], atol=1e-6)
    far = scene.Obstacles.make([[0.0, 40.0]], [[2.0, 2.0]], [0.0], [0], [True])  # 38 m off; the walls 50 m
    got, _ = both(car(0.0, 0.0), 0.0, far)
    np.testing.assert_allclose(got[14:], [1.0, 0.0, 0.0], atol=1e-6)
    got, _ = both(car(0.0, 9.0), 0.0, circle)  # the centre 1 m inside: its surface lies 1 m to the right
    np.testing.assert_allclose(got[14:], [0.0, 0.0, -1.0], atol=1e-6)


def test_observe_refuses_an_unknown_mode():
    """observe itself names the bad mode rather than silently returning the egocentric vector."""
    p = PursuitEnv().make_params()
    car = CarState(*(jnp.float32(v) for v in (0.0, 0.0, 0.0, 1.0, 0.0)))
    u = (jnp.float32(1.0), jnp.float32(0.0))
    with pytest.raises(ValueError, match="obs_mode"):
        observation.observe("pixels", car, u, car, u, jnp.full((1,), jnp.inf), p)


@pytest.mark.parametrize("mode", observation.OBS_MODES)
def test_bounds_hold_for_every_observation_of_random_rollouts(mode):
    """observation.bounds (the wrappers' Box spaces) contains every observation of bang-bang random
    driving, collisions with walls and obstacles included, in an off-centre, non-square arena."""
    env = PursuitEnv(max_obstacles=4, n_rays=3, max_steps=80, obs_mode=mode)
    params = env.make_params(x_min=-20.0, x_max=80.0, y_min=-10.0, y_max=30.0, start_size=35.0,
                             n_obstacles_min=2, n_obstacles_max=4, v_init_max=10.0, b_mix=(0.3, 0.3, 0.4, 0.0))
    low, high = observation.bounds(mode, env.n_rays, params)

    @jax.jit
    def extremes(key):
        keys = jax.random.split(key, 128)
        obs, state = jax.vmap(env.reset, in_axes=(0, None))(keys, params)

        def step(carry, k):
            obs, state, lo, hi = carry
            act = jnp.sign(jax.random.uniform(k, (128, 2), minval=-1.0, maxval=1.0))  # bang-bang
            obs, state, _, _, _, final = jax.vmap(env.step_transition, in_axes=(0, 0, 0, None))(
                jax.random.split(k, 128), state, act, params)
            lo = jnp.minimum(lo, jnp.minimum(obs, final).min(0))
            hi = jnp.maximum(hi, jnp.maximum(obs, final).max(0))
            return (obs, state, lo, hi), None

        init = (obs, state, obs.min(0), obs.max(0))
        (_, _, lo, hi), _ = jax.lax.scan(step, init, jax.random.split(key, 300))
        return lo, hi

    lo, hi = (np.asarray(x) for x in extremes(jax.random.key(3)))
    assert np.all(lo >= low) and np.all(hi <= high), (lo - low, high - hi)
    assert lo[-3:].min() < 0.2  # rays did see obstacles and walls up close
    assert np.all(high - low < 3.0)  # finite and of the order of the normalised values
