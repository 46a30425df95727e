"""The safety filter (jaxpursuit/env/shield.py and its NumPy twin agents/numpy_shield.py)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from jaxpursuit.agents import numpy_shield
from jaxpursuit.env import CarState, Obstacles, PursuitEnv, shield
from jaxpursuit.experiment.compile_counter import CompileCounter, named

ENV = PursuitEnv(max_obstacles=4, max_steps=200)
PARAMS = ENV.make_params(n_obstacles_min=0, n_obstacles_max=4)
H = 36  # covers braking from 10 m/s to a stop (34 steps)


def car(x, y, phi, v):
    f = jnp.float32
    return CarState(x=f(x), y=f(y), phi=f(phi), v=f(v), delta=f(0.0))


def scene(obs):
    """Up to 4 obstacles (cx, cy, hx, hy, angle, kind), padded with unused slots."""
    rows = list(obs) + [(0.0, 0.0, 1.0, 1.0, 0.0, 0)] * (4 - len(obs))
    a = np.asarray(rows, np.float64)
    mask = np.arange(4) < len(obs)
    return Obstacles.make(a[:, :2], a[:, 2:4], a[:, 4], a[:, 5].astype(int), mask), {
        "centers": a[mask, :2], "sizes": a[mask, 2:4], "angles": a[mask, 4], "kinds": a[mask, 5].astype(int)}


obstacle = st.tuples(st.floats(-12, 12), st.floats(-12, 12), st.floats(0.5, 5), st.floats(0.5, 5),
                     st.floats(-3.1, 3.1), st.integers(0, 1))
situation = st.fixed_dictionaries({
    "x": st.floats(-4, 4), "y": st.floats(-4, 4), "phi": st.floats(-3.1, 3.1), "v": st.floats(0, 10),
    "obstacles": st.lists(obstacle, min_size=1, max_size=4),
    "action": st.tuples(st.floats(-1, 1), st.floats(-1, 1))})

filter_jit = jax.jit(lambda c, a, s, o: shield.filter_controls(c, a, s, o, PARAMS, H, "nearest"))
safe_jit = jax.jit(lambda c, a, s, o: shield.is_safe(c, a, s, o, PARAMS, H))
grid_margins_jit = jax.jit(lambda c, o: shield.grid_margins(c, o, PARAMS, H))
proposal_margin_jit = jax.jit(lambda c, a, s, o: shield.margin(c, a, s, o, PARAMS, H, shield.PROPOSAL))
filter_modes_jit = {m: jax.jit(lambda c, a, s, o, m=m: shield.filter_controls(c, a, s, o, PARAMS, H, m))
                    for m in shield.MODES}


@jax.jit
def backup_scores_jit(c, o):
    """What mode "backup" ranks: each backup from its own first control."""
    straight, turn = shield.backup_controls(PARAMS)
    ahead = shield.dynamics.scale_action(jnp.float32(0.0), PARAMS.delta_min, PARAMS.delta_max)
    first = jnp.where(straight > 0, ahead, turn)
    return jax.vmap(shield.path_clearance, in_axes=(None, (None, 0), 0, 0, None, None, None))(
        c, (PARAMS.a_min, first), jnp.maximum(straight - 1, 0), turn, o, PARAMS, H)


def clear_start(c, obstacles):
    return float(shield.scene.clearance(c.x, c.y, obstacles, PARAMS)) > float(PARAMS.car_radius)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(situation)
def test_filter_returns_a_safe_action_where_one_exists(s):
    c = car(s["x"], s["y"], s["phi"], s["v"])
    obstacles, _ = scene(s["obstacles"])
    assume(clear_start(c, obstacles))
    u = jnp.asarray(s["action"], jnp.float32)
    accel, steer = shield.to_physical(u, PARAMS)
    grid = np.asarray(grid_margins_jit(c, obstacles)) > float(PARAMS.shield_margin)
    proposed_safe = bool(safe_jit(c, accel, steer, obstacles))
    new_a, new_s, intervened = filter_jit(c, accel, steer, obstacles)
    if proposed_safe:  # a safe proposal comes back unchanged
        assert not bool(intervened)
        assert float(new_a) == float(accel) and float(new_s) == float(steer)
        return
    assert bool(intervened)
    if grid.any():  # the replacement is a grid control that its backups certify
        ga, gs = shield.to_physical(jnp.asarray(shield.GRID, jnp.float32), PARAMS)
        index = int(np.argmin(np.abs(np.asarray(ga) - float(new_a)) + np.abs(np.asarray(gs) - float(new_s))))
        assert grid[index]
        # and its first step is clear: exactly the env's own collision check
        moved, _, _ = shield.dynamics.step_car(c, new_a, new_s, PARAMS.l_r, PARAMS.l_f, PARAMS.dt, PARAMS.v_min,
                                               PARAMS.v_max)
        assert float(shield.scene.clearance(moved.x, moved.y, obstacles, PARAMS)) > float(PARAMS.car_radius)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(situation)
def test_a_certified_control_leaves_a_certified_grid_control_at_the_next_step(s):
    """The certificate is recursive: whatever certified this step's control, proposed or replaced, the
    grid has a safe control from the state it leads to (so the filter never runs out of safe controls)."""
    c = car(s["x"], s["y"], s["phi"], s["v"])
    obstacles, _ = scene(s["obstacles"])
    u = jnp.asarray(s["action"], jnp.float32)
    accel, steer = shield.to_physical(u, PARAMS)
    certified = bool(safe_jit(c, accel, steer, obstacles)) or bool(
        np.any(np.asarray(grid_margins_jit(c, obstacles)) > float(PARAMS.shield_margin)))
    assume(certified)
    # margins within float rounding of the threshold may go either way one step on
    assume(abs(float(proposal_margin_jit(c, accel, steer, obstacles)) - float(PARAMS.shield_margin)) > 1e-3)
    new_a, new_s, _ = filter_jit(c, accel, steer, obstacles)
    for _ in range(3):
        c, _, _ = shield.dynamics.step_car(c, new_a, new_s, PARAMS.l_r, PARAMS.l_f, PARAMS.dt, PARAMS.v_min,
                                           PARAMS.v_max)
        m = np.asarray(grid_margins_jit(c, obstacles))
        assume(np.all(np.abs(m - float(PARAMS.shield_margin)) > 1e-3))
        assert np.any(m > float(PARAMS.shield_margin))
        new_a, new_s, _ = filter_jit(c, new_a, new_s, obstacles)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(situation, st.sampled_from(shield.MODES))
def test_numpy_filter_equals_jax(s, mode):
    c = car(s["x"], s["y"], s["phi"], s["v"])
    obstacles, np_obstacles = scene(s["obstacles"])
    u = jnp.asarray(s["action"], jnp.float32)
    accel, steer = shield.to_physical(u, PARAMS)
    margins = np.append(np.asarray(grid_margins_jit(c, obstacles)), float(proposal_margin_jit(c, accel, steer,
                                                                                               obstacles)))
    held = np.asarray(backup_scores_jit(c, obstacles))
    # float32 against float64: a case within rounding of a threshold or a tie may go either way
    assume(np.all(np.abs(margins - float(PARAMS.shield_margin)) > 1e-3))
    grid = np.asarray(shield.GRID)
    safe = margins[:-1] > float(PARAMS.shield_margin)
    if mode == "backup":  # the best backup, unambiguous
        best = np.sort(held)[-2:]
    elif safe.any():  # the nearest safe grid control, unambiguous
        best = -np.sort(np.sum((grid[safe] - np.asarray(u)) ** 2, -1))[:2][::-1]
    else:  # the grid control with the best backup
        best = np.sort(margins[:-1])[-2:]
    assume(len(best) < 2 or best[1] - best[0] > 1e-4)
    a, s_, intervened = filter_modes_jit[mode](c, accel, steer, obstacles)
    constants = {k: float(getattr(PARAMS, k)) for k in numpy_shield.CONSTANTS}
    me = {"x": s["x"], "y": s["y"], "phi": s["phi"], "v": s["v"], "delta": 0.0}
    np_action, np_intervened = numpy_shield.filter_action(np.asarray(u), me, np_obstacles, constants, H, mode)
    assert bool(intervened) == np_intervened
    np.testing.assert_allclose(np.asarray(shield.to_normalised(a, s_, PARAMS)), np_action, atol=1e-5)


@settings(max_examples=40, deadline=None)
@given(st.floats(-30, 30), st.floats(-30, 30), st.floats(0.0, 12.0), st.lists(obstacle, min_size=0, max_size=4))
def test_the_orbit_clearance_in_closed_form_is_the_sampled_circles(cx, cy, radius, obs):
    obstacles, _ = scene(obs)
    theta = np.linspace(0.0, 2.0 * np.pi, 4096, endpoint=False)
    sampled = np.min(np.asarray(jax.vmap(lambda x, y: shield.scene.clearance(x, y, obstacles, PARAMS))(
        jnp.asarray(cx + radius * np.cos(theta), jnp.float32), jnp.asarray(cy + radius * np.sin(theta), jnp.float32))))
    closed = float(shield.orbit_clearance(jnp.float32(cx), jnp.float32(cy), jnp.float32(radius), obstacles, PARAMS))
    closed += float(PARAMS.car_radius)  # the circle's own clearance, without the car's disc
    if closed > 0.0:  # it keeps clear: exactly what its points give (up to their spacing)
        assert closed == pytest.approx(sampled, abs=2e-3 + radius * 2 * np.pi / 4096)
    if sampled <= 0.0:  # it touches or crosses an obstacle or a wall: never certified
        assert closed <= 1e-3


def drive(env, params, state, action, steps):
    """Step the env with a constant action for A and B parked (action_b = brake); the info of each step."""
    step = jax.jit(env.step_env)
    infos = []
    for _ in range(steps):
        _, state, _, done, info = step(jax.random.key(0), state, action, params, jnp.array([-1.0, 0.0]))
        infos.append(info)
        if bool(done):
            break
    return infos


def straight_at_box(env, params):
    _, state = env.reset(jax.random.key(0), params)
    obstacles, _ = scene([(20.0, 0.0, 3.0, 8.0, 0.0, 1)])
    return state.replace(car_a=car(0.0, 0.0, 0.0, 8.0), car_b=car(-40.0, -40.0, 0.0, 0.0),
                         obstacles=obstacles)


def test_a_car_driven_into_a_box_is_stopped_by_the_filter():
    crashed = drive(ENV, PARAMS, straight_at_box(ENV, PARAMS), jnp.array([1.0, 0.0]), 100)
    assert bool(crashed[-1]["collision_A"]), "without the filter the scripted car hits the box"
    on = PARAMS.replace(shield=jnp.float32(1.0), shield_penalty=jnp.float32(0.5))
    infos = drive(ENV, on, straight_at_box(ENV, on), jnp.array([1.0, 0.0]), 100)
    assert len(infos) == 100 and not any(bool(i["collision_A"]) for i in infos)
    assert any(bool(i["shield_A"]) for i in infos)
    assert min(float(i["clearance_A"]) for i in infos) > float(on.shield_margin)


def test_a_car_turned_into_a_wall_is_kept_off_it():
    _, state = ENV.reset(jax.random.key(0), PARAMS)
    obstacles, _ = scene([])
    state = state.replace(car_a=car(40.0, 0.0, 0.0, 9.0), car_b=car(-40.0, -40.0, 0.0, 0.0), obstacles=obstacles)
    crashed = drive(ENV, PARAMS, state, jnp.array([1.0, 0.2]), 60)
    assert bool(crashed[-1]["collision_A"])
    on = PARAMS.replace(shield=jnp.float32(1.0))
    infos = drive(ENV, on, state, jnp.array([1.0, 0.2]), 60)
    assert not any(bool(i["collision_A"]) for i in infos)


def test_filter_on_car_b_and_penalty_reach_the_reward():
    state = straight_at_box(ENV, PARAMS)
    state = state.replace(car_a=car(-40.0, -40.0, 0.0, 0.0), car_b=car(0.0, 0.0, 0.0, 8.0))
    step = jax.jit(ENV.step_env)
    on_b = PARAMS.replace(shield_b=jnp.float32(1.0))
    collided, filtered = False, False
    for _ in range(60):
        _, state, _, done, info = step(jax.random.key(0), state, jnp.array([-1.0, 0.0]), on_b, jnp.array([1.0, 0.0]))
        collided |= bool(info["collision_B"])
        filtered |= bool(info["shield_B"])
    assert filtered and not collided
    a_state = straight_at_box(ENV, PARAMS)
    off = PARAMS.replace(shield=jnp.float32(1.0))
    pen = PARAMS.replace(shield=jnp.float32(1.0), shield_penalty=jnp.float32(2.0))
    for _ in range(40):  # until the filter steps in
        _, nxt, r_off, _, info = step(jax.random.key(0), a_state, jnp.array([1.0, 0.0]), off, jnp.array([-1.0, 0.0]))
        _, _, r_pen, _, _ = step(jax.random.key(0), a_state, jnp.array([1.0, 0.0]), pen, jnp.array([-1.0, 0.0]))
        if bool(info["shield_A"]):
            assert float(r_off) - float(r_pen) == pytest.approx(2.0, abs=1e-5)
            break
        a_state = nxt
    else:
        raise AssertionError("the filter never stepped in")


def test_switching_the_filter_on_by_value_adds_no_compilation():
    keys = jax.random.split(jax.random.key(3), 8)
    vreset = jax.vmap(ENV.reset, in_axes=(0, None))
    vstep = jax.vmap(ENV.step_env, in_axes=(0, 0, 0, None))

    def program(params, keys):
        obs, state = vreset(keys, params)
        return vstep(keys, state, jnp.ones((keys.shape[0], 2)), params)[2]

    run = jax.jit(named(program, "shield_probe"))
    with CompileCounter(("shield_probe",)) as counter:
        run(PARAMS, keys)
        run(PARAMS.replace(shield=jnp.float32(1.0), shield_b=jnp.float32(1.0)), keys)
        run(PARAMS.replace(shield=jnp.float32(1.0), shield_penalty=jnp.float32(3.0)), keys)
    assert counter.counts["shield_probe"] == 1


@pytest.mark.parametrize("kwargs, key", [({"shield_horizon": 0}, "shield_horizon"),
                                         ({"shield_horizon": 501}, "shield_horizon"),
                                         ({"shield_mode": "project"}, "shield_mode")])
def test_bad_static_options_are_refused_naming_the_key(kwargs, key):
    with pytest.raises(ValueError, match=key):
        PursuitEnv(**kwargs)


@pytest.mark.parametrize("field, value", [("shield_penalty", -1.0), ("shield_margin", -0.1), ("shield", 0.5)])
def test_bad_values_are_refused_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        PursuitEnv().make_params(**{field: value})


DENSE = PursuitEnv()  # 20 obstacle slots: the broad phase applies


def dense_cases(v_min: float, n: int = 192):
    """n cars in stage-VI-sized scenes (12-15 obstacles of 6-20 m), 0.5 to 8 m off their nearest obstacle
    at random headings and speeds, with random proposals."""
    params = DENSE.make_params(n_obstacles_min=12, n_obstacles_max=15, obstacle_size_min=6.0, obstacle_size_max=20.0,
                               v_min=v_min, v_init_min=v_min)
    k_reset, k_pos, k_u = jax.random.split(jax.random.key(11), 3)
    _, states = jax.vmap(DENSE.reset, in_axes=(0, None))(jax.random.split(k_reset, n), params)
    o = states.obstacles
    r = jax.random.uniform(k_pos, (n, 4))
    pick = jnp.argmax(o.mask, axis=1)  # each scene's first obstacle
    cx, cy = o.cx[jnp.arange(n), pick], o.cy[jnp.arange(n), pick]
    bound = jnp.hypot(o.ex, o.ey)[jnp.arange(n), pick] + jnp.maximum(o.er[jnp.arange(n), pick], 0.0)
    angle = 2.0 * jnp.pi * r[:, 0]
    dist = bound + params.car_radius + 0.5 + 7.5 * r[:, 1]
    cars = states.car_a.replace(x=jnp.clip(cx + dist * jnp.cos(angle), -48.0, 48.0),
                                y=jnp.clip(cy + dist * jnp.sin(angle), -48.0, 48.0),
                                phi=jnp.pi * (2.0 * r[:, 2] - 1.0), v=jnp.maximum(v_min, 10.0 * r[:, 3]))
    u = jax.random.uniform(k_u, (n, 2), minval=-1.0, maxval=1.0)
    return params, cars, o, u


@functools.partial(jax.jit, static_argnums=5)  # params traced: both v_min cases share each slots' program
def filtered_by_slots(cars, accel, steer, o, params, slots):
    return jax.vmap(lambda c, a, s, ob: shield.filter_controls(c, a, s, ob, params, DENSE.shield_horizon, "nearest",
                                                               slots))(cars, accel, steer, o)


@pytest.mark.parametrize("v_min", [0.0, 1.0])
def test_the_broad_phase_gives_the_answer_of_every_obstacle(v_min):
    params, cars, o, u = dense_cases(v_min)
    accel, steer = shield.to_physical(u, params)
    h = DENSE.shield_horizon

    def run(slots):
        return filtered_by_slots(cars, accel, steer, o, params, slots)

    every = [np.asarray(x) for x in run(None)]
    assert 0.05 < every[2].mean() < 0.95  # both safe and replaced proposals are compared
    for slots in (shield.NEAR_SLOTS, 2):
        needed = np.asarray(jax.vmap(lambda c, ob, n=slots: shield.grouped(c, ob, params, h, n).needed)(cars, o))
        if slots == 2:  # envs that need more groups than the nearest are exercised too
            assert 0.05 < needed[:, 1:].any(axis=1).mean() < 0.95
        for got, want in zip(run(slots), every, strict=True):
            np.testing.assert_array_equal(np.asarray(got), want)


@pytest.mark.parametrize("v_min", [0.0, 1.0])
def test_no_backup_path_or_orbit_leaves_the_reach(v_min):
    """`reach` bounds how far from the car every grid control, then every backup, and its orbit can go."""
    params, cars, o, _ = dense_cases(v_min, n=64)
    h = DENSE.shield_horizon
    ga, gs = shield.to_physical(jnp.asarray(shield.GRID, jnp.float32), params)
    straight, turn = shield.backup_controls(params)
    ahead = shield.dynamics.scale_action(jnp.float32(0.0), params.delta_min, params.delta_max)

    def farthest(c, a0, s0, k, lock):
        def step(x, t):
            a = jnp.where(t == 0, a0, params.a_min)
            d = jnp.where(t == 0, s0, jnp.where(t <= k, ahead, lock))
            x, _, _ = shield.dynamics.step_car(x, a, d, params.l_r, params.l_f, params.dt, params.v_min, params.v_max)
            return x, jnp.hypot(x.x - c.x, x.y - c.y)

        end, dist = jax.lax.scan(step, c, jnp.arange(h))
        cx, cy, radius, certified = shield.orbit(end, params.a_min, lock, params)
        ring = jnp.where(certified, jnp.hypot(cx - c.x, cy - c.y) + radius, 0.0)
        return jnp.maximum(jnp.max(dist), ring)

    per_backup = jax.vmap(farthest, in_axes=(None, None, None, 0, 0))
    per_control = jax.vmap(per_backup, in_axes=(None, 0, 0, None, None))
    far = jax.jit(jax.vmap(lambda c: jnp.max(per_control(c, ga, gs, straight, turn))))(cars)
    bound = jax.vmap(lambda c: shield.reach(c, params, h))(cars)
    assert np.all(np.asarray(far) <= np.asarray(bound) + 1e-4)
    assert np.all(np.isfinite(np.asarray(bound)))
