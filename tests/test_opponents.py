"""Car B's scripted policies (opponents.py) as driven by PursuitEnv.step_env: kind drawn per b_mix, straight
line, circle of the drawn radius, smooth random maneuvering, and the avoidance layer."""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import jitted, small_env

from jaxpursuit.env import CarState, Obstacles, PursuitEnv, opponents
from jaxpursuit.env.params import B_CIRCLE, B_POLICY, B_RANDOM, B_STRAIGHT

N_ENVS = 64
N_STEPS = 300
BIG_ARENA = dict(x_min=-1000.0, x_max=1000.0, y_min=-1000.0, y_max=1000.0)
NO_OBSTACLES = dict(n_obstacles_min=0, n_obstacles_max=0)


# ---------------------------------------------------------------- helpers (jitted once per shape)
@functools.cache
def policy_env() -> PursuitEnv:
    """An env with a (dummy) policy opponent, so that make_params accepts weight on the policy kind."""
    return PursuitEnv(max_obstacles=4, opponent_apply=lambda p, obs: jnp.zeros(2) + p["b"],
                      opponent_params={"b": jnp.zeros(2)})


@functools.cache
def vsample():
    return jax.jit(jax.vmap(opponents.sample, in_axes=(0, None)))


@functools.cache
def rollout(env: PursuitEnv):
    """jit(vmap over envs) of N_STEPS step_env calls with A's action zero (no auto-reset): B's states
    after each step (N, T) and collision_B (N, T)."""

    def one(state, params):
        def body(s, _):
            _, s2, _, _, info = env.step_env(None, s, jnp.zeros(2), params)
            return s2, (s2.car_b, info["collision_B"])

        return jax.lax.scan(body, state, None, length=N_STEPS)[1]

    return jax.jit(jax.vmap(one, in_axes=(0, None)))


def start_states(env, params, seed):
    """N_ENVS fresh episodes with A stopped at its (obstacle-free) start, so A never ends an episode."""
    vreset = jitted(env)[3]
    _, s = vreset(jax.random.split(jax.random.key(seed), N_ENVS), params)
    return s.replace(car_a=s.car_a.replace(v=jnp.zeros_like(s.car_a.v)))


def run(params, seed=0):
    env = small_env()
    s0 = start_states(env, params, seed)
    car_b, collision_b = rollout(env)(s0, params)
    return s0, jax.tree.map(np.asarray, car_b), np.asarray(collision_b)


# ---------------------------------------------------------------- kind drawn from b_mix
@pytest.mark.parametrize("kind", [B_STRAIGHT, B_CIRCLE, B_RANDOM, B_POLICY])
def test_one_hot_mix_always_picks_that_kind(kind):
    """With b_mix one-hot, every draw (including u at 0 and just below 1) yields that kind."""
    mix = [0.0] * 4
    mix[kind] = 1.0
    p = policy_env().make_params(b_mix=mix)
    u = jax.random.uniform(jax.random.key(kind), (500, opponents.N_UNIFORMS))
    u = u.at[0, 0].set(0.0).at[1, 0].set(1.0 - 2.0**-24)
    kinds = np.asarray(vsample()(u, p).kind)
    assert kinds.dtype == np.int32
    assert np.all(kinds == kind)


@pytest.mark.parametrize("mix", [(0.1, 0.2, 0.3, 0.4), (0.5, 0.0, 0.25, 0.25), (2.0, 1.0, 1.0, 0.0)])
def test_kind_frequencies_follow_the_mix(mix):
    """Over 2000 uniform draws each kind's frequency is within 0.04 (> 3 sigma) of its normalised weight;
    kinds of zero weight never occur."""
    p = policy_env().make_params(b_mix=mix)
    u = jax.random.uniform(jax.random.key(7), (2000, opponents.N_UNIFORMS))
    kinds = np.asarray(vsample()(u, p).kind)
    freq = np.bincount(kinds, minlength=4) / len(kinds)
    want = np.asarray(mix) / np.sum(mix)
    np.testing.assert_allclose(freq, want, atol=0.04)
    assert np.all(freq[want == 0] == 0)


def test_zero_weight_trailing_kind_is_never_drawn_at_the_largest_uniform():
    """hashrng.uniforms can return 1 - 2^-24; with b_mix = (0.1, 0.3, 0.45, 0) that draw must still be random."""
    p = small_env().make_params(b_mix=(0.1, 0.3, 0.45, 0.0))
    u = jnp.full((1, opponents.N_UNIFORMS), 0.5).at[0, 0].set(1.0 - 2.0**-24)
    assert int(vsample()(u, p).kind[0]) == B_RANDOM


def test_reset_draws_the_kind_and_varying_speed_per_params():
    """reset stores the drawn kind in state.opponent; b_varying_prob = 0 gives straight/circle B a uniform
    speed (no speed harmonics), 1 gives all a varying one; random B always varies its speed."""
    env = small_env()
    vreset = jitted(env)[3]
    keys = jax.random.split(jax.random.key(3), N_ENVS)
    for kind in (B_STRAIGHT, B_CIRCLE, B_RANDOM):
        mix = [0.0] * 4
        mix[kind] = 1.0
        for prob in (0.0, 1.0):
            _, s = vreset(keys, env.make_params(b_mix=mix, b_varying_prob=prob))
            assert np.all(np.asarray(s.opponent.kind) == kind)
            varying = np.asarray(s.opponent.speed_amp).sum(-1) > 0
            assert np.all(varying == (prob == 1.0 or kind == B_RANDOM)), (kind, prob)


# ---------------------------------------------------------------- straight
def test_straight_b_keeps_heading_and_converges_to_cruise():
    """Straight B (no avoidance, nothing near) never changes phi, moves along phi, and its speed goes
    monotonically to the drawn cruise speed; with the avoidance layer on but nothing within reach the
    trajectory is exactly the same."""
    p = small_env().make_params(b_mix=(1.0, 0, 0, 0), b_avoid=0.0, b_varying_prob=0.0, **BIG_ARENA, **NO_OBSTACLES)
    s0, b, _ = run(p)
    phi0 = np.asarray(s0.car_b.phi)[:, None]
    np.testing.assert_allclose(b.phi, np.broadcast_to(phi0, b.phi.shape), atol=1e-6)
    assert np.all(b.delta == 0.0)
    dx = b.x[:, -1] - np.asarray(s0.car_b.x)
    dy = b.y[:, -1] - np.asarray(s0.car_b.y)
    along = dx * np.cos(phi0[:, 0]) + dy * np.sin(phi0[:, 0])
    across = -dx * np.sin(phi0[:, 0]) + dy * np.cos(phi0[:, 0])
    assert np.all(along > 50.0) and np.all(np.abs(across) < 1e-3 * along)
    cruise = np.asarray(s0.opponent.cruise)[:, None]
    p_ = jax.device_get(p)
    assert np.all((cruise >= p_.b_speed_min) & (cruise <= p_.b_speed_max))
    gap = np.abs(b.v - cruise)
    assert np.all(gap[:, -1] < 1e-3)
    assert np.all(np.diff(gap, axis=1) <= 1e-5)
    _, b_avoid_on, _ = run(p.replace(b_avoid=jnp.float32(1.0)))
    for name in ("x", "y", "phi", "v", "delta"):
        np.testing.assert_array_equal(getattr(b_avoid_on, name), getattr(b, name))


# ---------------------------------------------------------------- circle
def fit_circle(x, y):
    """Algebraic (Kasa) least-squares circle through points: (cx, cy, R)."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    a = np.stack([x, y, np.ones_like(x)], axis=1)
    sol = np.linalg.lstsq(a, x * x + y * y, rcond=None)[0]
    cx, cy = sol[0] / 2, sol[1] / 2
    return cx, cy, math.sqrt(sol[2] + cx * cx + cy * cy)


def test_circle_b_drives_the_circle_of_its_drawn_radius():
    """Circle B's settled trajectory lies on a circle whose radius is l_r / sin(beta(turn)) (within 1%),
    that radius lies in [b_circle_radius_min, b_circle_radius_max], and B turns the way turn's sign says."""
    p = small_env().make_params(b_mix=(0, 1.0, 0, 0), b_avoid=0.0, b_varying_prob=0.0, **BIG_ARENA, **NO_OBSTACLES)
    s0, b, _ = run(p)
    p_ = jax.device_get(p)
    l_r, l_f = float(p_.l_r), float(p_.l_f)
    r_min, r_max = float(p_.b_circle_radius_min), float(p_.b_circle_radius_max)
    turns = np.asarray(s0.opponent.turn)
    assert (turns > 0).any() and (turns < 0).any(), "both turning directions should be drawn"
    settled = slice(100, None)
    for i, turn in enumerate(turns):
        assert np.all(b.delta[i] == np.float32(turn))
        beta = math.atan(l_r / (l_r + l_f) * math.tan(abs(float(turn))))
        r_kin = l_r / math.sin(beta)
        assert r_min * (1 - 1e-3) <= r_kin <= r_max * (1 + 1e-3)
        cx, cy, r_fit = fit_circle(b.x[i, settled], b.y[i, settled])
        assert r_fit == pytest.approx(r_kin, rel=1e-2), i
        assert r_min * 0.99 <= r_fit <= r_max * 1.01
        resid = np.hypot(b.x[i, settled] - cx, b.y[i, settled] - cy) - r_fit
        assert np.max(np.abs(resid)) < 1e-2 * r_fit
        ux, uy = np.diff(b.x[i, settled]), np.diff(b.y[i, settled])
        cross = ux[:-1] * uy[1:] - uy[:-1] * ux[1:]
        assert np.all(np.sign(cross) == np.sign(turn))


# ---------------------------------------------------------------- random
def test_random_b_steering_is_smooth_varies_and_differs_between_episodes():
    """Random B's steering changes by at most 10% of the steering range per step (white noise would
    jump ~1/3 of it), sweeps at least 15% of the range in every episode, and episodes differ (from the first
step on)."""
    p = small_env().make_params(b_mix=(0, 0, 1.0, 0), b_avoid=0.0, **NO_OBSTACLES)
    _, b, _ = run(p)
    p_ = jax.device_get(p)
    span = float(p_.delta_max - p_.delta_min)
    delta = b.delta
    assert np.all(delta >= float(p_.delta_min)) and np.all(delta <= float(p_.delta_max))
    step = np.abs(np.diff(delta, axis=1))
    assert step.max() <= 0.1 * span
    assert np.ptp(delta, axis=1).min() >= 0.15 * span
    assert np.std(delta, axis=1).min() > 0.02 * span
    assert np.ptp(delta[:, 0]) > 0.2 * span, "random phases: episodes differ from the first step"
    for i in range(8):
        for j in range(i + 1, 8):
            assert np.abs(delta[i] - delta[j]).max() > 0.1 * span, (i, j)
    assert np.ptp(b.v[:, 50:], axis=1).min() > 0.1, "random B also varies its speed"


# ---------------------------------------------------------------- avoidance
@pytest.mark.parametrize("mix", [(0, 0.5, 0.5, 0), (0, 0, 1.0, 0)])
def test_avoidance_layer_lowers_b_collision_rate(mix):
    """Among 128 episodes of 30 s with 4 obstacles of size 3-6 (A stopped, so only B ends them), far fewer
    see B collide with the avoidance layer on than off."""
    rates = {}
    for avoid in (0.0, 1.0):
        p = small_env().make_params(b_mix=mix, b_avoid=avoid, n_obstacles_min=4, n_obstacles_max=4,
                                    obstacle_size_min=3.0, obstacle_size_max=6.0)
        hit = np.concatenate([run(p, seed)[2].any(axis=1) for seed in (0, 1)])
        rates[avoid] = hit.mean()
    assert rates[0.0] >= 0.3, rates  # without avoidance B crashes often: the test has teeth
    assert rates[1.0] <= 0.5 * rates[0.0], rates


def obstacle_in_path(env, params, seed):
    """B at the origin at 5 m/s heading phi (random), one obstacle of size 3-6 (circle or box) centred 20-35 m
    ahead with a lateral offset under its half-size, the other slots unused; A stopped far away."""
    s0 = start_states(env, params, seed)
    rng = np.random.default_rng(seed)
    n, k = N_ENVS, env.max_obstacles
    phi, dist, lat = rng.uniform(-np.pi, np.pi, n), rng.uniform(20.0, 35.0, n), rng.uniform(-1.5, 1.5, n)
    centers = np.full((n, k, 2), 500.0)
    centers[:, 0] = np.stack([dist * np.cos(phi) - lat * np.sin(phi), dist * np.sin(phi) + lat * np.cos(phi)], 1)
    mask = np.zeros((n, k), bool)
    mask[:, 0] = True
    obstacles = jax.vmap(Obstacles.make)(centers, rng.uniform(1.5, 3.0, (n, k, 2)), rng.uniform(-np.pi, np.pi, (n, k)),
                                         rng.integers(0, 2, (n, k)), mask)

    def cars(xy, phi, v):
        def full(c):
            return jnp.full(n, c, jnp.float32)
        phi = jnp.broadcast_to(jnp.asarray(phi, jnp.float32), (n,))
        return CarState(x=full(xy), y=full(xy), phi=phi, v=full(v), delta=full(0.0))

    s = s0.replace(car_a=cars(-500.0, 0.0, 0.0), car_b=cars(0.0, phi, 5.0), obstacles=obstacles)
    return jax.vmap(env.refresh, in_axes=(0, None))(s, params)


def test_avoidance_steers_straight_b_around_an_obstacle_in_its_path():
    """Far from any wall, straight B hits an obstacle placed in its path in every episode without the
    avoidance layer and (almost) never with it: the layer reacts to obstacles, not just walls."""
    env = small_env()
    rates = {}
    for avoid in (0.0, 1.0):
        p = env.make_params(b_mix=(1.0, 0, 0, 0), b_avoid=avoid, b_varying_prob=0.0, **BIG_ARENA, **NO_OBSTACLES)
        _, hit = rollout(env)(obstacle_in_path(env, p, 0), p)
        rates[avoid] = np.asarray(hit).any(axis=1).mean()
    assert rates[0.0] == 1.0 and rates[1.0] <= 0.05, rates
