"""Broad phase: its bound, its guard, and an env that keeps M obstacles per car stepping exactly as
the full pass over all K does, on hypothesis-generated scenes over many steps (refreshes, crowded
scenes and auto-resets included)."""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxpursuit.env import PursuitEnv, broadphase, opponents, scene
from jaxpursuit.env.scene import Obstacles

K = 8
SCENE = st.fixed_dictionaries({
    "cx": st.lists(st.floats(-45, 45), min_size=K, max_size=K),
    "cy": st.lists(st.floats(-45, 45), min_size=K, max_size=K),
    "hx": st.lists(st.floats(0.3, 10), min_size=K, max_size=K),
    "hy": st.lists(st.floats(0.3, 10), min_size=K, max_size=K),
    "ang": st.lists(st.floats(-math.pi, math.pi), min_size=K, max_size=K),
    "kinds": st.lists(st.integers(0, 1), min_size=K, max_size=K),
    "used": st.lists(st.booleans(), min_size=K, max_size=K),
    "anchor": st.tuples(st.floats(-49, 49), st.floats(-49, 49)),
    "moves": st.lists(st.tuples(st.floats(-30, 30), st.floats(-30, 30)), min_size=1, max_size=6),
    "m": st.integers(1, K - 1),
})


def obstacles_of(s) -> Obstacles:
    return Obstacles.make(np.stack([s["cx"], s["cy"]], -1), np.stack([s["hx"], s["hy"]], -1), s["ang"],
                          s["kinds"], s["used"])


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(SCENE)
def test_obstacles_left_out_are_beyond_the_guard_wherever_the_car_goes(s):
    o = obstacles_of(s)
    x0, y0 = (jnp.float32(v) for v in s["anchor"])
    near = broadphase.select(o, x0, y0, s["m"])
    bounds = np.asarray(broadphase.lower_bounds(o, x0, y0))
    order = np.argsort(bounds, kind="stable")
    kept = np.asarray(near.obstacles.cx)
    assert sorted(kept.tolist()) == sorted(np.asarray(o.cx)[order[: s["m"]]].tolist())
    assert float(near.guard) == pytest.approx(float(bounds[order[s["m"]]]), rel=1e-6)
    left_out = np.ones(K, bool)
    left_out[order[: s["m"]]] = False
    for dx, dy in s["moves"]:
        px, py = x0 + jnp.float32(dx), y0 + jnp.float32(dy)
        sdf = np.asarray(scene.obstacle_sdf(px, py, o))
        assert np.all(np.asarray(broadphase.lower_bounds(o, px, py)) <= sdf + 1e-4), "a bound above the distance"
        moved = math.hypot(dx, dy)
        assert np.all(sdf[left_out] >= float(near.guard) - moved - 1e-3), "an obstacle left out inside the guard"
        # what `covers` promises: nothing left out within the reach
        for reach in (1.5, 10.0, 25.0):
            if bool(broadphase.covers(near, px, py, jnp.float32(reach))):
                assert np.all(sdf[left_out] > reach)


N, T = 16, 60  # 16 envs: a sub-batch of 2, so refreshes and crowded envs also take the overflow pass
ENVS = {m: PursuitEnv(max_obstacles=K, n_rays=3, max_steps=40, near_obstacles=m) for m in (0, 2)}


@functools.cache
def rollout(m: int):
    env = ENVS[m]

    def run(key, params):
        k0, k1 = jax.random.split(key)
        _, s = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k0, N), params)

        def body(s, k):
            ka, ks = jax.random.split(k)
            a = jax.random.uniform(ka, (N, 2), minval=-1.0, maxval=1.0)
            obs, s2, r, d, info = jax.vmap(env.step, in_axes=(0, 0, 0, None))(jax.random.split(ks, N), s, a, params)
            extra = () if m == 0 else (s2.near_a.x0 != s.near_a.x0, s2.near_b.x0 != s.near_b.x0,
                                       ~broadphase.covers(s2.near_b, s2.car_b.x, s2.car_b.y,
                                                          opponents.reach(s2.car_b, params)))
            return s2, (obs, r, d, info, s2.car_a, s2.car_b, s2.b_push, extra)

        return jax.lax.scan(body, s, jax.random.split(k1, T))[1]

    return jax.jit(run)


def compare(seed: int, params) -> tuple:
    full = rollout(0)(jax.random.key(seed), params)
    near = rollout(2)(jax.random.key(seed), params)
    obs, r, d, info, car_a, car_b, push, _ = full
    obs2, r2, d2, info2, car_a2, car_b2, push2, extra = near
    np.testing.assert_array_equal(np.asarray(d), np.asarray(d2))
    for name in ("collision_A", "collision_B", "terminated", "truncated", "capture_A", "capture_B"):
        np.testing.assert_array_equal(np.asarray(info[name]), np.asarray(info2[name]), err_msg=name)
    for a, b in ((obs, obs2), (r, r2), (push, push2), (car_a, car_a2), (car_b, car_b2)):
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-4, atol=1e-4)
    return tuple(int(np.sum(np.asarray(e))) for e in extra)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), n=st.tuples(st.integers(0, K), st.integers(0, K)),
       size=st.tuples(st.floats(0.5, 20.0), st.floats(0.5, 20.0)), start=st.floats(10.0, 100.0),
       b_kind=st.integers(0, 2))
def test_broad_phase_env_steps_as_the_full_pass(seed, n, size, start, b_kind):
    b_mix = [0.0, 0.0, 0.0, 0.0]
    b_mix[b_kind] = 1.0
    params = ENVS[0].make_params(n_obstacles_min=min(n), n_obstacles_max=max(n), obstacle_size_min=min(size),
                                 obstacle_size_max=max(size), start_size=start, b_mix=b_mix)
    compare(seed, params)


def test_the_check_covers_refreshes_and_crowded_scenes():
    # many large obstacles among cars that start spread out: both kinds of event happen, and agree
    params = ENVS[0].make_params(n_obstacles_min=K, n_obstacles_max=K, obstacle_size_min=4.0, obstacle_size_max=12.0,
                                 start_size=90.0, b_mix=[0.0, 0.0, 1.0, 0.0])
    refresh_a, refresh_b, crowded_b = compare(3, params)
    assert refresh_a > 0 and refresh_b > 0 and crowded_b > 0
    # and a sparse scene is mostly served by the kept sets alone
    sparse = ENVS[0].make_params(n_obstacles_min=3, n_obstacles_max=3, obstacle_size_min=1.0, obstacle_size_max=3.0)
    refresh_a, refresh_b, crowded_b = compare(4, sparse)
    assert crowded_b == 0 and refresh_b < N * T // 10


def test_near_obstacles_option():
    assert PursuitEnv(max_obstacles=8, near_obstacles=8).near_obstacles == 0  # nothing to leave out
    assert PursuitEnv(max_obstacles=8, near_obstacles=0).near_obstacles == 0
    env = PursuitEnv(max_obstacles=8, near_obstacles=3)
    _, state = jax.eval_shape(env.reset, jax.random.key(0), env.default_params)
    assert state.near_a.obstacles.cx.shape == (3,) and state.near_b.obstacles.cx.shape == (3,)
    assert jax.eval_shape(PursuitEnv(max_obstacles=8).reset, jax.random.key(0), env.default_params)[1].near_a is None
    with pytest.raises(ValueError, match="near_obstacles"):
        PursuitEnv(near_obstacles=-1)
