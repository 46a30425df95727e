"""Evaluation: eqs (31) and (33) and the outcome measures (win, capture, standoff) from per-episode counts,
the batched evaluator against a one-env loop."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpursuit.env import CarState, EnvParams, Obstacles, PursuitEnv
from jaxpursuit.metrics import (
    RECORD_FIGURES,
    STANDOFF_SPEED,
    count_step,
    empty_counts,
    figure,
    finish_counts,
    make_evaluator,
    mean_sd,
    summarise,
    summarise_seeds,
)
from jaxpursuit.report.tables import results_markdown
from tests.conftest import jitted, small_env

PARAMS = EnvParams.create()  # dt 0.1 s, capture_time 2 s (20 steps), attack_dist 5 m


def counts(**given):
    """Per-episode counts as an evaluation returns them, with no captures or standoffs unless given."""
    n = len(next(iter(given.values())))
    none, far, zero = np.zeros(n, bool), np.full(n, 10.0), np.zeros(n, int)
    return {"capture_A": none, "capture_B": none, "standoff": none, "clearance_A": far, "clearance_B": far,
            "shield_A": zero, "shield_B": zero, **{k: np.asarray(v) for k, v in given.items()}}


def test_summarise_hand_values():
    per_episode = counts(steps=[10, 4], m1=[7, 1], m2=[1, 0], m3=[2, 3], advantage=[0.5, -0.25],
                         collision_A=[False, True], collision_B=[False, False], **{"return": [3.0, -1.0]})
    r = summarise(per_episode)
    assert r["A"]["time_ratio"] == pytest.approx((0.7 + 0.25) / 2)  # p1 per episode, then averaged
    assert r["B"]["time_ratio"] == pytest.approx((0.2 + 0.75) / 2)
    assert r["ties"]["time_ratio"] == pytest.approx(0.05)
    assert (r["A"]["episode_ratio"], r["B"]["episode_ratio"], r["ties"]["episode_ratio"]) == (0.5, 0.5, 0.0)
    assert r["A"]["collision_rate"] == 0.5 and r["B"]["collision_rate"] == 0.0
    assert r["A"]["mean_return"] == pytest.approx(1.0) and r["episodes"] == 2


def tally(deltas, alive=None, **info):
    """The eval record of hand-made sequences (Delta I1 and any other info field, one row per episode),
    through count_step: A's index carries Delta, B's is 0; by default the cars are apart and moving."""
    deltas = jnp.asarray(deltas, jnp.float32)
    shape = deltas.shape
    alive = jnp.ones(shape, bool) if alive is None else jnp.asarray(alive)
    no = jnp.zeros(shape, bool)
    steps = {"I1_A": deltas, "I1_B": jnp.zeros(shape), "collision_A": no, "collision_B": no, "in_sector_A": no,
             "in_sector_B": no, "distance": jnp.full(shape, 20.0), "speed_A": jnp.full(shape, 5.0),
             "speed_B": jnp.full(shape, 5.0), "clearance_A": jnp.full(shape, 10.0),
             "clearance_B": jnp.full(shape, 10.0), "shield_A": no, "shield_B": no}
    steps.update({k: jnp.asarray(v) for k, v in info.items()})
    acc = empty_counts(shape[0])
    for t in range(shape[1]):
        acc = count_step(acc, alive[:, t], {k: v[:, t] for k, v in steps.items()}, jnp.ones(shape[0]), PARAMS)
    acc = finish_counts(acc, PARAMS)
    return summarise(acc), jax.device_get(acc)


def test_hand_made_delta_sequences():
    ties, _ = tally([[0.0] * 5])
    assert ties["ties"] == {"time_ratio": 1.0, "episode_ratio": 1.0, "draw_rate": 1.0}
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


def test_win_draw_loss_follow_the_sign_and_the_crashes():
    """A win is P1's rule (sum Delta > 0) and no collision of the winner; the rest is a draw."""
    crash_a = [[False, False, True]]
    cases = [  # (Delta per step, A crashes at the end, B crashes at the end) -> (A wins, draw, B wins)
        ([[0.1, 0.1, 0.1]], None, None, (1, 0, 0)),
        ([[-0.1, -0.1, -0.1]], None, None, (0, 0, 1)),
        ([[0.1, 0.1, 0.1]], crash_a, None, (0, 1, 0)),  # P1 counts it as A's; it is no win
        ([[-0.1, -0.1, -0.1]], None, crash_a, (0, 1, 0)),
        ([[-0.1, -0.1, -0.1]], crash_a, None, (0, 0, 1)),
        ([[0.1, -0.1, 0.0]], None, None, (0, 1, 0)),  # a tie in the sum
    ]
    for deltas, hit_a, hit_b, want in cases:
        extra = {k: v for k, v in (("collision_A", hit_a), ("collision_B", hit_b)) if v is not None}
        rec, _ = tally(deltas, **extra)
        assert (rec["A"]["win_rate"], rec["ties"]["draw_rate"], rec["B"]["win_rate"]) == want, (deltas, extra)
    crashed, _ = tally([[0.1, 0.1, 0.1]], collision_A=crash_a)
    assert crashed["A"]["episode_ratio"] == 1.0 and crashed["A"]["collision_rate"] == 1.0


def test_capture_needs_capture_time_in_a_row_within_attack_dist():
    n = 25
    sector = np.ones((4, n), bool)
    sector[1, 10] = False  # a break at step 10: runs of 10 and 14, neither 20 long
    dist = np.full((4, n), 4.0)
    dist[2] = 6.0  # in the sector but beyond attack_dist = 5 m
    sector[3, :6] = False  # a run of exactly 19 steps from step 6 on
    rec, acc = tally(np.zeros((4, n)), in_sector_A=sector, distance=dist)
    np.testing.assert_array_equal(acc["capture_A"], [True, False, False, False])
    assert rec["A"]["capture_rate"] == 0.25 and rec["B"]["capture_rate"] == 0.0
    twenty = np.zeros((1, 30), bool)
    twenty[0, 5:25] = True  # exactly 20 steps = 2.0 s: a capture, and it stays one after the hold ends
    _, acc = tally(np.zeros((1, 30)), in_sector_B=twenty, distance=np.full((1, 30), 5.0))
    assert bool(acc["capture_B"][0]) and not bool(acc["capture_A"][0])


def test_standoff_is_both_slow_over_the_last_ten_seconds():
    n = 150
    slow, fast = np.full((1, n), 0.2), np.full((1, n), 3.0)
    both = {"speed_A": slow, "speed_B": slow}
    assert tally(np.zeros((1, n)), **both)[1]["standoff"][0]
    late = np.concatenate([fast[:, :50], slow[:, 50:]], axis=1)  # the last 100 steps = 10 s slow
    assert tally(np.zeros((1, n)), speed_A=late, speed_B=late)[1]["standoff"][0]
    short = np.concatenate([fast[:, :51], slow[:, 51:]], axis=1)  # 99 steps: not quite
    assert not tally(np.zeros((1, n)), speed_A=short, speed_B=short)[1]["standoff"][0]
    one_moves = {"speed_A": slow, "speed_B": np.full((1, n), STANDOFF_SPEED)}  # not under 0.5 m/s
    assert not tally(np.zeros((1, n)), **one_moves)[1]["standoff"][0]
    # Slow, then it moved: the episode did not end in a standoff.
    early = np.concatenate([slow[:, :120], fast[:, 120:]], axis=1)
    assert not tally(np.zeros((1, n)), speed_A=early, speed_B=early)[1]["standoff"][0]
    # The steps after an episode's end do not count: 100 slow steps, then it ended.
    alive = np.arange(n)[None] < 130
    ended = np.concatenate([fast[:, :30], slow[:, 30:]], axis=1)
    rec, acc = tally(np.zeros((1, n)), alive=alive, speed_A=ended, speed_B=ended)
    assert acc["standoff"][0] and rec["standoff_rate"] == 1.0 and acc["steps"][0] == 130


def test_summarise_seeds_gives_mean_and_spread():
    one = counts(steps=[10, 4], m1=[7, 1], m2=[1, 0], m3=[2, 3], advantage=[0.5, -0.25], collision_A=[False, True],
                 collision_B=[False, False], **{"return": [3.0, -1.0]})
    two = {**one, "m1": np.array([10, 4]), "m2": np.array([0, 0]), "m3": np.array([0, 0]),
           "advantage": np.array([1.0, 1.0])}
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
    base = counts(steps=[10], m1=[5], m2=[0], m3=[5], advantage=[0.0], collision_A=[False], collision_B=[False],
                  **{"return": [0.0]})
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
        hit_a = hit_b = captured = False
        steps = hold = slow = 0
        while steps < env.max_steps:
            steps += 1
            _, state, r, done, info = step_env(k, state, action, params)
            d = float(info["I1_A"] - info["I1_B"])
            m += [d > 0, d == 0, d < 0]
            adv, ret = adv + d, ret + float(r)
            hit_a, hit_b = hit_a or bool(info["collision_A"]), hit_b or bool(info["collision_B"])
            hold = hold + 1 if bool(info["in_sector_A"]) and float(info["distance"]) <= 5.0 else 0
            captured = captured or hold >= 20
            slow = slow + 1 if max(abs(float(state.car_a.v)), abs(float(state.car_b.v))) < 0.5 else 0
            if done:
                break
        assert got["steps"][i] == steps
        np.testing.assert_array_equal([got["m1"][i], got["m2"][i], got["m3"][i]], m)
        assert got["advantage"][i] == pytest.approx(adv, rel=1e-4, abs=1e-4)
        assert got["return"][i] == pytest.approx(ret, rel=1e-4, abs=1e-3)
        assert (bool(got["collision_A"][i]), bool(got["collision_B"][i])) == (hit_a, hit_b)
        assert (bool(got["capture_A"][i]), bool(got["standoff"][i])) == (captured, slow >= 100)
    assert np.any(got["steps"] < env.max_steps) and np.any(got["steps"] == env.max_steps)


def test_two_parked_cars_are_a_standoff_in_the_env():
    """Both cars start at rest and stay there (A brakes, B's cruise speed is 0): a standoff once the
    episode lasts 10 s, none in a 5 s episode."""
    brake = jnp.array([-1.0, 0.0])
    for max_steps, want in ((150, 1.0), (50, 0.0)):
        env = small_env(max_steps=max_steps)
        params = env.make_params(v_init_min=0.0, v_init_max=0.0, b_speed_min=0.0, b_speed_max=0.0,
                                 b_mix=(1.0, 0.0, 0.0, 0.0), b_varying_prob=0.0, n_obstacles_min=0,
                                 n_obstacles_max=0)
        rec = summarise(jax.jit(make_evaluator(env, constant_act, 8))(brake, params, jax.random.key(0)))
        assert rec["standoff_rate"] == want and rec["mean_length"] == max_steps


def test_results_markdown_has_a_row_per_car_and_stage():
    rec = {"A": {"time_ratio": 0.965, "episode_ratio": 1.0, "collision_rate": 0.02, "mean_return": 12.0},
           "B": {"time_ratio": 0.035, "episode_ratio": 0.0, "collision_rate": 0.1},
           "ties": {"time_ratio": 0.0, "episode_ratio": 0.0}}
    md = results_markdown([{"name": "I", "eval": rec}, {"name": "II", "eval": rec}]).splitlines()
    assert len(md) == 2 + 4 and "ties" not in "".join(md)
    assert md[2] == "| I | Car A | 96.5% | 100.0% | – | – | 2.0% | 12.0 | – |"  # made before the outcomes
    assert md[5] == "| II | Car B | 3.5% | 0.0% | – | – | 10.0% | | |"
    rec["A"].update(win_rate=0.9, capture_rate=0.4)
    rec["B"].update(win_rate=0.05, capture_rate=0.0)
    rec.update(ties={**rec["ties"], "draw_rate": 0.05}, standoff_rate=0.03)
    md = results_markdown([{"name": "VI", "eval": rec}]).splitlines()
    assert md[2:] == ["| VI | Car A | 96.5% | 100.0% | 90.0% | 40.0% | 2.0% | 12.0 | 3.0% |",
                      "| VI | Car B | 3.5% | 0.0% | 5.0% | 0.0% | 10.0% | | |",
                      "| VI | ties / draws | 0.0% | 0.0% | 5.0% | | | | |"]


def test_record_figures_are_the_paths_of_an_eval_record():
    """`until` criteria are checked against RECORD_FIGURES: it must list every figure summarise writes."""
    n = 3
    zeros, false = np.zeros(n, np.float32), np.zeros(n, bool)
    record = summarise(counts(steps=np.full(n, 5), advantage=np.array([1.0, -1.0, 0.0]), m1=zeros, m2=zeros,
                              m3=zeros, collision_A=false, collision_B=false, **{"return": zeros}))

    def paths(tree, prefix=""):
        return [p for k, v in tree.items() for p in (paths(v, f"{prefix}{k}.") if isinstance(v, dict)
                                                     else [f"{prefix}{k}"])]

    assert sorted(paths(record)) == sorted([*RECORD_FIGURES, "episodes"])
    assert figure(record, "A.episode_ratio") == pytest.approx(1 / 3)


def test_clearance_is_exact_on_a_hand_made_episode():
    """A at (0, 0) heading +y at 5 m/s, coasting past one circle at (10, 10): its smallest clearance is
    10 - r - car_radius, reached at y = 10 (step 20); B is parked far away. Two episodes, r = 2 and 4."""
    env = PursuitEnv(max_obstacles=1, max_steps=40)
    params = env.make_params(n_obstacles_min=1, n_obstacles_max=1)
    step = jax.jit(env.step_env)
    f = jnp.float32
    acc = empty_counts(2)
    for radius, episode in ((2.0, 0), (4.0, 1)):
        _, state = env.reset(jax.random.key(0), params)
        state = state.replace(
            car_a=CarState(x=f(0.0), y=f(0.0), phi=f(np.pi / 2), v=f(5.0), delta=f(0.0)),
            car_b=CarState(x=f(-30.0), y=f(-30.0), phi=f(0.0), v=f(0.0), delta=f(0.0)),
            obstacles=Obstacles.make(np.array([[10.0, 10.0]]), np.array([[radius, radius]]), np.zeros(1),
                                     np.zeros(1, int), np.ones(1, bool)))
        for _ in range(40):
            _, state, reward, done, info = step(jax.random.key(0), state, jnp.zeros(2), params,
                                                jnp.array([-1.0, 0.0]))
            one = {k: jnp.stack([v, v]) for k, v in info.items()}
            alive = jnp.arange(2) == episode
            acc = count_step(acc, alive, one, jnp.stack([reward, reward]), params)
            if bool(done):
                break
    record = summarise(jax.device_get(finish_counts(acc, params)))
    assert np.asarray(acc["clearance_A"]) == pytest.approx([6.5, 4.5], abs=1e-4)
    assert record["A"]["clearance"]["median"] == pytest.approx(5.5, abs=1e-4)
    assert record["A"]["clearance"]["p5"] == pytest.approx(4.5 + 0.05 * 2.0, abs=1e-4)
    assert record["A"]["intervention_rate"] == 0.0 and record["A"]["collision_rate"] == 0.0
