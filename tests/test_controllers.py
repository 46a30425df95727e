"""Classical controllers: pursuit of a straight-line B in an open arena, obstacle avoidance that works,
an evasive B that is harder than random, one compiled program for every kind, clear errors."""

import functools

import jax
import numpy as np
import pytest

from jaxpursuit import metrics
from jaxpursuit.baselines import controllers as C
from jaxpursuit.env import PursuitEnv
from jaxpursuit.report import record

ENV = PursuitEnv(max_steps=200)
CLUTTER = {"n_obstacles_min": 8, "n_obstacles_max": 15, "obstacle_size_min": 4.0, "obstacle_size_max": 8.0,
           "start_size": 60.0}


@functools.cache
def evaluator(env):
    return jax.jit(metrics.make_evaluator(env, C.act, 40))  # one compilation per env for all its calls


def summary(env, cp, params):
    return metrics.summarise(evaluator(env)(cp, params, jax.random.key(0)))


def test_pursuers_close_on_a_straight_line_b_in_an_open_arena():
    # Walls 200 m out, so that B's straight line does not end on one within the episode.
    params = ENV.make_params(n_obstacles_min=0, n_obstacles_max=0, b_mix=(1.0, 0.0, 0.0, 0.0), x_min=-200.0,
                             x_max=200.0, y_min=-200.0, y_max=200.0)
    play = jax.jit(record.make_recorder(ENV, C.act))
    for kind in ("pure_pursuit", "proportional_navigation"):
        stacked = play(C.make(ENV, params, kind), params, record.episode_keys(jax.random.key(1), 20, 20))
        for ep in record.to_episodes(stacked, params, ENV.n_rays):
            assert ep.steps == ENV.max_steps and ep.collided == (False, False), kind
            gap = np.linalg.norm(ep.pos[0] - ep.best_attack_point(1), axis=-1)
            assert gap[-1] < min(gap[0], 6.0), kind  # within a car length or two of p0 at the end
            assert np.mean(ep.delta_i1[-50:] > 0) > 0.9, kind  # and ahead on the advantage


def test_potential_field_avoidance_cuts_collisions():
    params = ENV.make_params(**CLUTTER, b_mix=(0.0, 0.0, 1.0, 0.0))
    with_field = summary(ENV, C.make(ENV, params, "pure_pursuit"), params)
    without = summary(ENV, C.make(ENV, params, "pure_pursuit", avoid_gain=0.0), params)
    assert with_field["A"]["collision_rate"] <= 0.1 < without["A"]["collision_rate"]


def test_evasive_b_is_harder_than_random_b():
    pursuer = C.make(ENV, ENV.make_params(**CLUTTER), "pure_pursuit")
    env_b = PursuitEnv(max_steps=200, opponent_apply=C.act, opponent_params=C.make(ENV, ENV.make_params(), "evasive"))
    evasive = env_b.make_params(**CLUTTER, b_mix=(0.0, 0.0, 0.0, 1.0))
    random_b = env_b.make_params(**CLUTTER, b_mix=(0.0, 0.0, 1.0, 0.0))
    vs_evasive, vs_random = summary(env_b, pursuer, evasive), summary(env_b, pursuer, random_b)
    assert vs_evasive["A"]["episode_ratio"] < vs_random["A"]["episode_ratio"] - 0.2
    assert vs_evasive["B"]["collision_rate"] <= 0.2  # it evades without crashing itself


def test_every_kind_runs_in_one_compiled_program():
    params = ENV.make_params(**CLUTTER, b_mix=(0.0, 0.0, 1.0, 0.0))
    run = jax.jit(metrics.make_evaluator(ENV, C.act, 8))
    compiled = run.lower(C.make(ENV, params, C.KINDS[0]), params, jax.random.key(0)).compile()
    results = {kind: compiled(C.make(ENV, params, kind, nav_gain=4.0), params, jax.random.key(0))["m1"].sum()
               for kind in C.KINDS}  # a Compiled refuses, never retraces, a different structure
    assert len(set(map(int, results.values()))) > 1


def test_bad_values_name_the_field():
    params = ENV.make_params()
    with pytest.raises(ValueError, match="kind must be one of"):
        C.make(ENV, params, "magic")
    with pytest.raises(ValueError, match="avoid_gain must be >= 0"):
        C.make(ENV, params, avoid_gain=-1.0)
    with pytest.raises(ValueError, match="obs_mode"):
        C.make(PursuitEnv(obs_mode="paper"), params)


def test_controllers_read_egocentric_near_as_egocentric():
    """The nearest surface that "egocentric_near" appends is not read as lidar: every kind acts the same on
    both observations of the same cluttered states."""
    near = PursuitEnv(max_steps=200, obs_mode="egocentric_near")
    params = ENV.make_params(**CLUTTER)
    _, state = jax.vmap(ENV.reset, in_axes=(0, None))(jax.random.split(jax.random.key(2), 64), params)
    obs, obs_near = (jax.vmap(e.observe, in_axes=(0, None))(state, params) for e in (ENV, near))
    assert obs_near.shape[-1] == obs.shape[-1] + 3
    for kind in C.KINDS:
        np.testing.assert_array_equal(np.asarray(C.act(C.make(near, params, kind), obs_near)),
                                      np.asarray(C.act(C.make(ENV, params, kind), obs)), err_msg=kind)
