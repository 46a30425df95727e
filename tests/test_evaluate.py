"""Evaluation: eqs (31) and (33) from per-episode counts, the batched evaluator against a one-env loop."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpursuit.evaluate import make_evaluator, results_markdown, summarise
from tests.conftest import jitted, small_env


def test_summarise_hand_values():
    per_episode = {
        "steps": np.array([10, 4]), "m1": np.array([7, 1]), "m2": np.array([1, 0]), "m3": np.array([2, 3]),
        "advantage": np.array([0.5, -0.25]), "return": np.array([3.0, -1.0]),
        "collision_A": np.array([False, True]), "collision_B": np.array([False, False]),
    }
    r = summarise(per_episode)
    assert r["A"]["time_ratio"] == pytest.approx((0.7 + 0.25) / 2)  # p1 per episode, then averaged
    assert r["B"]["time_ratio"] == pytest.approx((0.2 + 0.75) / 2)
    assert r["ties"]["time_ratio"] == pytest.approx(0.05)
    assert (r["A"]["episode_ratio"], r["B"]["episode_ratio"], r["ties"]["episode_ratio"]) == (0.5, 0.5, 0.0)
    assert r["A"]["collision_rate"] == 0.5 and r["B"]["collision_rate"] == 0.0
    assert r["A"]["mean_return"] == pytest.approx(1.0) and r["episodes"] == 2


def constant_act(action, obs):
    return jnp.broadcast_to(action, (obs.shape[0], 2))


def test_batched_evaluator_equals_one_env_loop():
    env = small_env()  # max_steps 50
    params = env.make_params(n_obstacles_min=4, n_obstacles_max=4, obstacle_size_min=4.0, obstacle_size_max=8.0,
                             b_mix=(0.3, 0.3, 0.4, 0.0))
    action = jnp.array([1.0, 0.0])  # full speed ahead: some episodes crash, some run to M
    episodes = 10
    key = jax.random.key(4)
    got = jax.device_get(jax.jit(make_evaluator(env, constant_act, episodes))(action, params, key))
    reset, step_env, *_ = jitted(env)
    for i, k in enumerate(jax.random.split(key, episodes)):
        _, state = reset(k, params)
        m = np.zeros(3, int)
        adv = ret = 0.0
        hit_a = hit_b = False
        steps = 0
        while steps < env.max_steps:
            steps += 1
            _, state, r, done, info = step_env(k, state, action, params)
            d = float(info["I1_A"] - info["I1_B"])
            m += [d > 0, d == 0, d < 0]
            adv, ret = adv + d, ret + float(r)
            hit_a, hit_b = hit_a or bool(info["collision_A"]), hit_b or bool(info["collision_B"])
            if done:
                break
        assert got["steps"][i] == steps
        np.testing.assert_array_equal([got["m1"][i], got["m2"][i], got["m3"][i]], m)
        assert got["advantage"][i] == pytest.approx(adv, rel=1e-4, abs=1e-4)
        assert got["return"][i] == pytest.approx(ret, rel=1e-4, abs=1e-3)
        assert (bool(got["collision_A"][i]), bool(got["collision_B"][i])) == (hit_a, hit_b)
    assert np.any(got["steps"] < env.max_steps) and np.any(got["steps"] == env.max_steps)


def test_results_markdown_has_a_row_per_car_and_stage():
    rec = {"A": {"time_ratio": 0.965, "episode_ratio": 1.0, "collision_rate": 0.02, "mean_return": 12.0},
           "B": {"time_ratio": 0.035, "episode_ratio": 0.0, "collision_rate": 0.1},
           "ties": {"time_ratio": 0.0, "episode_ratio": 0.0}}
    md = results_markdown([{"name": "I", "eval": rec}, {"name": "II", "eval": rec}]).splitlines()
    assert len(md) == 2 + 4 and "ties" not in "".join(md)
    assert md[2] == "| I | Car A | 96.5% | 100.0% | 2.0% | 12.0 |"
    assert md[5] == "| II | Car B | 3.5% | 0.0% | 10.0% | |"
