"""Evaluation: eqs (31) and (33) from per-episode counts, the batched evaluator against a one-env loop."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpursuit.metrics import count_step, empty_counts, make_evaluator, mean_sd, summarise, summarise_seeds
from jaxpursuit.report.tables import results_markdown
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


def tally(deltas, alive=None):
    """The eval record of hand-made Delta I1 sequences, one row per episode, through count_step."""
    deltas = jnp.asarray(deltas, jnp.float32)
    alive = jnp.ones(deltas.shape, bool) if alive is None else jnp.asarray(alive)
    acc = empty_counts(deltas.shape[0])
    no = jnp.zeros(deltas.shape[0], bool)
    for t in range(deltas.shape[1]):
        acc = count_step(acc, alive[:, t], deltas[:, t], jnp.ones(deltas.shape[0]), no, no)
    return summarise(acc), jax.device_get(acc)


def test_hand_made_delta_sequences():
    ties, _ = tally([[0.0] * 5])
    assert ties["ties"] == {"time_ratio": 1.0, "episode_ratio": 1.0}
    assert ties["A"]["time_ratio"] == ties["B"]["time_ratio"] == ties["A"]["episode_ratio"] == 0.0
    ahead, _ = tally([[0.1, 0.2, 0.05, 0.3]])
    assert (ahead["A"]["time_ratio"], ahead["A"]["episode_ratio"], ahead["B"]["episode_ratio"]) == (1.0, 1.0, 0.0)
    behind, _ = tally([[-0.1, -0.2, -0.05, -0.3]])
    assert (behind["B"]["time_ratio"], behind["B"]["episode_ratio"], behind["A"]["time_ratio"]) == (1.0, 1.0, 0.0)
    # More steps ahead, but a larger advantage behind: p1 counts steps (31), P1 sums Delta (32), (33).
    mixed, acc = tally([[0.1, 0.1, 0.1, -0.5]])
    assert mixed["A"]["time_ratio"] == 0.75 and mixed["B"]["episode_ratio"] == 1.0
    assert acc["advantage"][0] == pytest.approx(-0.2)
    # An episode that ends after 2 steps: later steps do not count, M = 2.
    cut, acc = tally([[0.1, -0.1, -0.9, -0.9]], alive=[[True, True, False, False]])
    assert acc["steps"][0] == 2 and cut["A"]["time_ratio"] == 0.5 and cut["A"]["mean_return"] == 2.0
    assert acc["advantage"][0] == pytest.approx(0.0) and cut["ties"]["episode_ratio"] == 1.0
    # Two episodes at once, and their records per seed.
    both, _ = tally([[0.1, 0.1], [-0.1, 0.0]])
    assert both["A"]["time_ratio"] == 0.5 and both["ties"]["time_ratio"] == 0.25
    assert (both["A"]["episode_ratio"], both["B"]["episode_ratio"]) == (0.5, 0.5)


def test_summarise_seeds_gives_mean_and_spread():
    one = {"steps": [10, 4], "m1": [7, 1], "m2": [1, 0], "m3": [2, 3], "advantage": [0.5, -0.25],
           "return": [3.0, -1.0], "collision_A": [False, True], "collision_B": [False, False]}
    two = {**one, "m1": [10, 4], "m2": [0, 0], "m3": [0, 0], "advantage": [1.0, 1.0]}
    stacked = {k: np.stack([np.asarray(one[k]), np.asarray(two[k])]) for k in one}
    rec = summarise_seeds(stacked)
    assert rec["seeds"] == 2 and rec["episodes"] == 2
    assert rec["per_seed"] == [summarise(one), summarise(two)]
    assert rec["A"]["time_ratio"] == pytest.approx((0.475 + 1.0) / 2)
    # the sample sd (ddof=1): of two values, |a - b| / sqrt(2); the population sd would give |a - b| / 2
    assert rec["spread"]["A"]["time_ratio"] == pytest.approx((1.0 - 0.475) / np.sqrt(2))
    assert rec["A"]["episode_ratio"] == 0.75 and rec["spread"]["A"]["collision_rate"] == 0.0
    assert summarise_seeds({k: v[:1] for k, v in stacked.items()}) == summarise(one)


def test_three_seeds_spread_is_the_sample_sd():
    base = {"steps": [10], "m1": [5], "m2": [0], "m3": [5], "advantage": [0.0], "return": [0.0],
            "collision_A": [False], "collision_B": [False]}
    stacked = {k: np.stack([np.asarray(v) for _ in range(3)]) for k, v in base.items()}
    stacked["return"] = np.array([[1.0], [2.0], [6.0]])
    rec = summarise_seeds(stacked)
    assert rec["A"]["mean_return"] == pytest.approx(3.0)
    assert rec["spread"]["A"]["mean_return"] == pytest.approx(np.sqrt(((1 - 3) ** 2 + (2 - 3) ** 2 + 3**2) / 2))
    mean, sd = mean_sd([1.0, 2.0, 6.0])
    assert mean == pytest.approx(3.0) and sd == pytest.approx(np.sqrt(7.0))
    assert mean_sd([4.0])[1] == 0.0  # one seed: no spread, not NaN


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
