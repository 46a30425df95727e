"""bench/numpy_reference.py is the same step as PursuitEnv.step_env: the throughput ratio compares like
with like."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import K_SMALL, jitted, small_env

from bench.numpy_reference import NumpyEnv, from_jax_state

OVERRIDES = dict(n_obstacles_min=2, n_obstacles_max=K_SMALL, obstacle_size_min=2.0, obstacle_size_max=8.0,
                 b_mix=(0.3, 0.3, 0.4, 0.0), lidar_fov=2.0)


@pytest.mark.parametrize("n_rays", [1, 5])
def test_numpy_step_matches_jax_step_env(n_rays):
    env = small_env(n_rays=n_rays)
    params = env.make_params(**OVERRIDES)
    ref = NumpyEnv(max_obstacles=K_SMALL, n_rays=n_rays, max_steps=env.max_steps, params=OVERRIDES)
    _, _, _, vreset, _ = jitted(env)
    vstep_env = jax.jit(jax.vmap(env.step_env, in_axes=(None, 0, 0, None)))
    n = 64
    _, states = vreset(jax.random.split(jax.random.key(0), n), params)
    rng = np.random.default_rng(0)
    compared = 0
    for t in range(6):
        actions = rng.uniform(-1.2, 1.2, (n, 2)).astype(np.float32)
        obs, new, reward, done, info = vstep_env(None, states, jnp.asarray(actions), params)
        obs_np, new_np, reward_np, done_np, info_np = ref.step_env(from_jax_state(states), actions)
        np.testing.assert_allclose(np.asarray(obs), obs_np, atol=2e-4, rtol=1e-4, err_msg=f"obs, step {t}")
        np.testing.assert_allclose(np.asarray(reward), reward_np, atol=2e-4, rtol=1e-4, err_msg=f"reward {t}")
        np.testing.assert_array_equal(np.asarray(done), done_np)
        for k, v in info_np.items():
            np.testing.assert_allclose(np.asarray(info[k]), v, atol=2e-4, rtol=1e-4, err_msg=f"{k}, step {t}")
        for k, v in from_jax_state(new).items():
            np.testing.assert_allclose(v, new_np[k], atol=2e-4, rtol=1e-4, err_msg=f"state {k}, step {t}")
        compared += n
        states = new
    assert compared == 6 * n


def test_numpy_reset_and_auto_reset():
    ref = NumpyEnv(max_obstacles=K_SMALL, n_rays=1, max_steps=3, params=OVERRIDES)
    rng = np.random.default_rng(1)
    s = ref.reset(rng, 200)
    assert s["o_mask"].sum(1).min() >= 2 and s["o_mask"].sum(1).max() <= K_SMALL
    clearance = np.minimum(ref._clearance(s, s["a_x"], s["a_y"]), ref._clearance(s, s["b_x"], s["b_y"]))
    assert clearance.min() > float(ref.p["car_radius"])  # obstacles never cover a start
    for _ in range(3):
        obs, s, r, done, info = ref.step(rng, s, np.zeros((200, 2), np.float32))
    assert done.all() and (s["time"] == 0).all() and np.isfinite(obs).all()
