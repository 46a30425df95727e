"""PursuitEnv: API, auto-reset (single env, small batch, compacted batch, overflow), flags, NaN safety,
compile-once, vmap == loop."""

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import K_SMALL, backend_compilations, jitted, small_env, tree_allclose

from jaxpursuit.env import CarState, EnvParams, PursuitEnv
from jaxpursuit.env.params import DEFAULTS
from jaxpursuit.env.scene import Obstacles

INFO_KEYS = {"I1_A", "I1_B", "I2_A", "lidar_A", "distance", "penalty", "collision_A", "collision_B", "in_sector_A",
             "in_sector_B", "capture_A", "capture_B", "speed_A", "speed_B", "clearance_A", "clearance_B",
             "shield_A", "shield_B", "accel_A", "steer_A", "accel_B", "steer_B", "terminated", "truncated"}


def test_api_shapes_and_info(env, params):
    reset, step_env, step, _, _ = jitted(env)
    obs, state = reset(jax.random.key(0), params)
    assert obs.shape == (env.obs_size,) and obs.dtype == jnp.float32
    assert state.obstacles.centers.shape == (K_SMALL, 2) and state.obstacles.sizes.shape == (K_SMALL, 2)
    for name in ("x", "y", "phi", "v", "delta"):
        assert getattr(state.car_a, name).shape == ()
    obs2, state2, reward, done, info = step_env(jax.random.key(1), state, jnp.array([0.2, -0.1]), params)
    assert set(info) == INFO_KEYS
    assert all(v.shape == () for v in info.values()) and reward.shape == () and done.shape == ()
    assert int(state2.time) == 1
    obs3, state3, reward3, done3, info3 = step(jax.random.key(1), state, jnp.array([0.2, -0.1]), params)
    assert tree_allclose((obs2, state2, reward, info), (obs3, state3, reward3, info3))  # not done: no reset


def test_default_env_and_params():
    env = PursuitEnv()
    p = env.default_params
    assert env.max_obstacles == 20 and env.n_rays == 9 and env.max_steps == 500
    assert p.d0.dtype == jnp.float32 and p.n_obstacles_max.dtype == jnp.int32 and p.b_mix.shape == (4,)
    obs, state = jax.jit(env.reset)(jax.random.key(0), p)
    assert obs.shape == (12 + 9,) and np.all(np.isfinite(np.asarray(obs)))


def put_cars(state, a=(0.0, 0.0, 0.0, 5.0), b=(10.0, 0.0, 0.0, 5.0)):
    def mk(c):
        return CarState(*(jnp.float32(x) for x in c), delta=jnp.float32(0.0))
    return state.replace(car_a=mk(a), car_b=mk(b))


def empty_obstacles(k=K_SMALL):
    return Obstacles.make(np.zeros((k, 2)), np.ones((k, 2)), np.zeros(k), np.zeros(k), np.zeros(k, bool))


def test_collision_terminates_and_truncation_at_max_steps(env, params):
    reset, step_env, _, _, _ = jitted(env)
    _, state = reset(jax.random.key(0), params)
    wall = put_cars(state.replace(obstacles=empty_obstacles()), a=(49.0, 0.0, 0.0, 5.0))
    _, s, r, done, info = step_env(jax.random.key(0), wall, jnp.zeros(2), params)
    assert bool(info["collision_A"]) and bool(info["terminated"]) and not bool(info["truncated"]) and bool(done)
    assert float(r) < -float(params.collision_penalty) + 2.0
    # B hitting an obstacle ends the episode too.
    obst = Obstacles.make([[12.0, 0.0]] + [[0.0, 40.0]] * 3, np.full((4, 2), 1.0), np.zeros(4), np.zeros(4),
                          [True, False, False, False])
    _, _, _, done, info = step_env(jax.random.key(0), put_cars(state.replace(obstacles=obst)), jnp.zeros(2), params)
    assert bool(info["collision_B"]) and not bool(info["collision_A"]) and bool(info["terminated"]) and bool(done)
    # Reaching M steps truncates without terminating.
    late = put_cars(state.replace(obstacles=empty_obstacles(), time=jnp.int32(env.max_steps - 1)))
    _, _, _, done, info = step_env(jax.random.key(0), late, jnp.zeros(2), params)
    assert bool(info["truncated"]) and not bool(info["terminated"]) and bool(done)


def hand_psi(car, p) -> float:
    """Movement direction psi = phi + beta, tan(beta) = l_r / (l_r + l_f) tan(delta), eq (5)."""
    return float(car.phi) + math.atan(float(p.l_r) / float(p.l_r + p.l_f) * math.tan(float(car.delta)))


def hand_wall_ray(x, y, psi, p) -> float:
    """Distance from (x, y) inside the empty arena along psi to its walls."""
    c, s = math.cos(psi), math.sin(psi)
    ts = [(float(p.x_max) - x) / c if c > 1e-9 else (float(p.x_min) - x) / c if c < -1e-9 else math.inf,
          (float(p.y_max) - y) / s if s > 1e-9 else (float(p.y_min) - y) / s if s < -1e-9 else math.inf]
    return min(ts)


def hand_reward(a, b, p) -> float:
    """r_A of eq (25) for the cars a, b after a step in an arena without obstacles, from the geometry alone:
    I1 (6), I2 (7) with the front ray to the walls, P (24), and collision_penalty when A's disc meets a wall."""
    f = {k: float(getattr(p, k)) for k in ("w1", "w2", "w4", "d0", "k1", "k2", "k3", "attack_dist", "lidar_range",
                                           "car_radius", "collision_penalty", "x_min", "x_max", "y_min", "y_max")}
    pa, pb = np.array([float(a.x), float(a.y)]), np.array([float(b.x), float(b.y)])
    psi_a, psi_b = hand_psi(a, p), hand_psi(b, p)
    ua, ub = np.array([math.cos(psi_a), math.sin(psi_a)]), np.array([math.cos(psi_b), math.sin(psi_b)])
    los = pb - pa
    p0_b = pb - f["attack_dist"] * ub
    i1 = (f["w1"] * ua @ ub + f["w2"] * ua @ los / np.linalg.norm(los)) / (np.linalg.norm(pa - p0_b) + f["d0"])
    d = hand_wall_ray(pa[0], pa[1], psi_a, p)
    i2 = -abs(float(a.v)) / (d + f["d0"]) if d <= f["lidar_range"] else 0.0
    half_diagonal = 0.5 * math.hypot(f["x_max"] - f["x_min"], f["y_max"] - f["y_min"])
    penalty = -f["w4"] if np.linalg.norm(los) > half_diagonal else 0.0
    wall = min(pa[0] - f["x_min"], f["x_max"] - pa[0], pa[1] - f["y_min"], f["y_max"] - pa[1])
    return f["k1"] * i1 + f["k2"] * i2 + f["k3"] * penalty - f["collision_penalty"] * (wall <= f["car_radius"])


@pytest.mark.parametrize("a,b,action", [
    ((-12.0, 3.0, 0.2, 6.0), (0.0, 0.0, 0.0, 4.0), (0.5, 0.8)),  # A behind B, steering: I1 > 0, psi != phi
    ((30.0, -5.0, 0.1, 8.0), (0.0, 10.0, 2.5, 5.0), (-0.3, -0.6)),  # A 20 m from the east wall: I2 < 0
    ((-45.0, -45.0, -2.0, 3.0), (45.0, 45.0, 1.0, 7.0), (0.0, 0.0)),  # farther than half the diagonal: P = -w4
    ((48.4, 0.0, 0.0, 5.0), (10.0, 0.0, 3.0, 5.0), (1.0, 0.0)),  # A hits the east wall
    ((5.0, 5.0, 2.0, 4.0), (0.0, -2.0, 2.0, 6.0), (0.2, -1.0)),  # A ahead of B: B has the advantage
])
def test_reward_is_eq25_of_the_geometry(env, params, a, b, action):
    """The step's reward equals eq (25) computed by hand from the cars the step reached (NumPy, float64)."""
    reset, step_env, _, _, _ = jitted(env)
    _, state = reset(jax.random.key(0), params)
    state = env.refresh(put_cars(state.replace(obstacles=empty_obstacles()), a=a, b=b), params)
    _, new, r, _, info = step_env(None, state, jnp.asarray(action, jnp.float32), params)
    expect = hand_reward(new.car_a, new.car_b, params)
    assert float(r) == pytest.approx(expect, rel=1e-4, abs=1e-4), (float(r), expect, info)


def test_external_b_action_drives_b(env, params):
    reset, step_env, _, _, _ = jitted(env)
    _, state = reset(jax.random.key(0), params)
    state = put_cars(state.replace(obstacles=empty_obstacles()), b=(10.0, 0.0, 0.0, 5.0))
    step_ext = jax.jit(lambda s, b: env.step_env(None, s, jnp.zeros(2), params, action_b=b))
    _, s_full, _, _, _ = step_ext(state, jnp.array([1.0, 0.0]))
    _, s_brake, _, _, _ = step_ext(state, jnp.array([-1.0, 1.0]))
    assert float(s_full.car_b.v) == pytest.approx(5.3) and float(s_brake.car_b.v) == pytest.approx(4.7)
    assert float(s_brake.car_b.delta) == pytest.approx(float(params.delta_max))


# ---------------------------------------------------------------- auto-reset
def loop_reference(env, params, keys, states, actions):
    """Per-env steps through the unbatched path (its own semantics, no custom batching rule): lax.map
    runs the single-env step inside a scan body, which is never batched."""
    return jax.lax.map(lambda args: env.step(args[0], args[1], args[2], params), (keys, states, actions))


def drive_into_wall(states, envs):
    """Car A of `envs` one step from the east wall, so those episodes end by collision now."""
    idx = jnp.asarray(envs, jnp.int32)
    car = states.car_a
    car = car.replace(x=car.x.at[idx].set(48.4), y=car.y.at[idx].set(0.0), phi=car.phi.at[idx].set(0.0),
                      v=car.v.at[idx].set(5.0))
    return states.replace(car_a=car)


@pytest.mark.parametrize("n,steps_left,crashes", [(8, 3, (1, 0, 3, 0)), (64, 40, (2, 0, 5, 1)),
                                                   (64, 1, (0, 0, 0, 0))])
def test_vmapped_step_equals_loop_over_envs(n, steps_left, crashes):
    """8 envs: a cap of 1 draw, so 3 crashes at once overflow into the full draw-and-select, and then all 8
    truncate at once (3 steps left); 64 envs: compacted draws (2 done, within the cap of 2, then 5, which
    overflows) and all envs truncating at once (every episode one step from the time limit). One compiled
    env for all three: the episodes start `steps_left` steps from its limit."""
    env = small_env()
    params = env.make_params(n_obstacles_min=1, n_obstacles_max=K_SMALL, obstacle_size_min=3.0,
                             obstacle_size_max=8.0, b_mix=(0.3, 0.3, 0.4, 0.0))
    _, _, _, vreset, vstep = jitted(env)
    _, states = vreset(jax.random.split(jax.random.key(1), n), params)
    states = states.replace(time=jnp.full(n, env.max_steps - steps_left, jnp.int32))
    key = jax.random.key(2)
    step_single = jax.jit(lambda k, s, a: loop_reference(env, params, k, s, a))
    saw_done = 0
    for t in range(4):
        key, k1, k2 = jax.random.split(key, 3)
        keys = jax.random.split(k1, n)
        actions = jax.random.uniform(k2, (n, 2), minval=-1, maxval=1)
        states = drive_into_wall(states, list(range(0, n, 7))[: crashes[t]])
        got = vstep(keys, states, actions, params)
        want = step_single(keys, states, actions)
        assert tree_allclose(got, want, atol=1e-5), f"step {t}"
        saw_done += int(got[3].sum())
        states = got[1]
    assert saw_done >= sum(crashes) and saw_done > 0, "the test must exercise resets"


def sub_jaxprs(eqn):
    for v in eqn.params.values():
        for x in v if isinstance(v, tuple | list) else (v,):
            if isinstance(x, jax.extend.core.ClosedJaxpr):
                yield x.jaxpr
            elif isinstance(x, jax.extend.core.Jaxpr):
                yield x


def all_eqns(jaxpr):
    for eqn in jaxpr.eqns:
        yield eqn
        for sub in sub_jaxprs(eqn):
            yield from all_eqns(sub)


def hash_ops(jaxpr) -> int:
    """uint32 multiplications: the counter hash (hashrng.lowbias32) that every episode draw runs."""
    return sum(e.primitive.name == "mul" and e.outvars[0].aval.dtype == jnp.uint32 for e in all_eqns(jaxpr))


def test_batched_auto_reset_skips_the_draw_when_no_env_is_done():
    """The batched step's conditional draws: each has a branch without the hash, so a step where no env
    is done (the predicate false) draws nothing, as pursuit.py's comment says."""
    env = small_env()
    params = env.make_params()
    n = 8
    _, states = jitted(env)[3](jax.random.split(jax.random.key(0), n), params)
    jaxpr = jax.make_jaxpr(jax.vmap(env.step, in_axes=(0, 0, 0, None)))(
        jax.random.split(jax.random.key(1), n), states, jnp.zeros((n, 2)), params).jaxpr
    draws = [[hash_ops(b.jaxpr) for b in e.params["branches"]] for e in all_eqns(jaxpr) if e.primitive.name == "cond"]
    draws = [d for d in draws if max(d) > 0]  # the safety filter's conds draw nothing
    assert len(draws) == 2, draws  # the compacted draw and the overflow
    assert all(min(d) == 0 for d in draws), f"a conditional draw draws in both branches: {draws}"


def test_reset_state_after_done_is_a_fresh_episode():
    env = small_env()
    params = env.make_params()
    _, _, _, vreset, vstep = jitted(env)
    n = 64
    _, states = vreset(jax.random.split(jax.random.key(0), n), params)
    states = states.replace(time=jnp.full(n, env.max_steps - 2, jnp.int32))  # two steps from the limit
    keys = jax.random.split(jax.random.key(5), n)
    _, states, _, _, _ = vstep(keys, states, jnp.zeros((n, 2)), params)
    obs, states2, _, done, info = vstep(keys, states, jnp.zeros((n, 2)), params)
    assert bool(done.all()) and bool(info["truncated"].all())
    obs_ref, state_ref = vreset(keys, params)
    assert tree_allclose((obs, states2), (obs_ref, state_ref))
    assert int(states2.time.max()) == 0


def test_step_transition_returns_pre_reset_observation():
    env = small_env()
    params = env.make_params()
    reset, step_env, _, _, _ = jitted(env)
    _, s = reset(jax.random.key(0), params)
    _, s, _, _, _ = step_env(jax.random.key(0), s, jnp.zeros(2), params)
    s = s.replace(time=jnp.asarray(env.max_steps - 1, jnp.int32))  # the next step reaches the limit
    trans = jax.jit(env.step_transition)
    obs, s2, _, done, _, final = trans(jax.random.key(9), s, jnp.zeros(2), params)
    obs_env, *_ = step_env(jax.random.key(9), s, jnp.zeros(2), params)
    assert bool(done)
    np.testing.assert_allclose(np.asarray(final), np.asarray(obs_env))
    np.testing.assert_allclose(np.asarray(obs), np.asarray(reset(jax.random.key(9), params)[0]))


# ---------------------------------------------------------------- compile once
def test_changing_param_values_never_recompiles():
    """Stages' values, and a .replace re-cast by validate, reuse one program: chex counts its traces
    (an error at a second one) and XLA's compile events its compilations."""
    env = small_env()
    step = jax.jit(jax.vmap(chex.assert_max_traces(env.step, n=1), in_axes=(0, 0, 0, None)))
    _, _, _, vreset, _ = jitted(env)
    stages = [
        dict(n_obstacles_min=1, n_obstacles_max=3, obstacle_size_min=1.0, obstacle_size_max=4.0,
             b_mix=(0.5, 0.5, 0, 0)),
        dict(n_obstacles_min=2, n_obstacles_max=4, obstacle_size_min=2.0, obstacle_size_max=5.0, b_mix=(0, 0, 1, 0),
             start_size=60.0),
        dict(n_obstacles_min=4, n_obstacles_max=4, obstacle_size_min=6.0, obstacle_size_max=20.0, d0=3.0,
             collision_penalty=0.0, b_avoid=0.0),
    ]
    with backend_compilations() as compiles:
        for st in stages:
            p = env.make_params(**st)
            _, states = vreset(jax.random.split(jax.random.key(0), 4), p)
            step(jax.random.split(jax.random.key(1), 4), states, jnp.zeros((4, 2)), p)
        # .replace with a Python float is re-cast by validate, keeping the signature.
        p = env.validate(env.make_params().replace(d0=3.0, n_obstacles_max=2))
        step(jax.random.split(jax.random.key(1), 4), states, jnp.zeros((4, 2)), p)
    assert [c for c in compiles if "step" in c] == ["jit(step)"]


def linear_actor(params, obs):
    return jnp.tanh(obs @ params["w"] + params["b"])


@pytest.fixture(scope="module")
def selfplay_env():
    template = {"w": jnp.zeros((13, 2)), "b": jnp.zeros(2)}
    return PursuitEnv(max_obstacles=K_SMALL, n_rays=1, max_steps=20, opponent_apply=linear_actor,
                      opponent_params=template)


def test_policy_opponent_follows_its_params_without_recompiling(selfplay_env):
    env = selfplay_env
    traces = []

    def counted(state, params):
        traces.append(1)
        return env.step_env(None, state, jnp.zeros(2), params)

    step = jax.jit(counted)
    p_full = env.make_params(b_mix=(0, 0, 0, 1.0),
                             opponent_params={"w": jnp.zeros((13, 2)), "b": jnp.array([3.0, 3.0])})
    p_brake = p_full.replace(opponent_params={"w": jnp.zeros((13, 2)), "b": jnp.array([-3.0, -3.0])})
    _, s = jax.jit(env.reset)(jax.random.key(0), p_full)
    assert int(s.opponent.kind) == 3
    s = put_cars(s.replace(obstacles=empty_obstacles()))
    v_full = float(step(s, p_full)[1].car_b.v)
    v_brake = float(step(s, p_brake)[1].car_b.v)
    assert v_full > 5.25 and v_brake < 4.75
    # A scripted mix with the same env and params structure reuses the compiled step.
    p_script = p_full.replace(b_mix=jnp.array([1.0, 0, 0, 0], jnp.float32))
    _, s2 = jax.jit(env.reset)(jax.random.key(0), p_script)
    step(s2, p_script)
    assert len(traces) == 1


@pytest.mark.parametrize("mode", ["egocentric", "paper", "egocentric_near"])
def test_b_observation_is_a_view_from_b(mode):
    """observe_b against values written out by hand: A at the origin facing east, B at (10, 20) facing
    north and steering left, so B sees A behind it on its left and its own lidar (30 m to the north wall,
    unlike A's 50 m) - a view from A, or A's lidar, gives other numbers."""
    env = small_env(obs_mode=mode)
    p = env.make_params(lidar_range=40.0)
    _, s = jitted(env)[0](jax.random.key(4), p)
    s = put_cars(s.replace(obstacles=empty_obstacles()), a=(0.0, 0.0, 0.0, 5.0), b=(10.0, 20.0, math.pi / 2, 3.0))
    s = s.replace(car_b=s.car_b.replace(delta=jnp.float32(0.2)))
    psi_b = math.pi / 2 + math.atan(0.5 * math.tan(0.2))  # eq (5), l_r = l_f
    c, sn = math.cos(psi_b), math.sin(psi_b)
    lidar_b = min(30.0 / sn, (-50.0 - 10.0) / c) / 40.0  # the north wall is nearer than the west wall

    def local(x, y):
        return c * x + sn * y, -sn * x + c * y

    if mode != "paper":
        diagonal = math.hypot(100.0, 100.0)
        rel = local(0.0 - 10.0, 0.0 - 20.0)
        p0 = local(0.0 - 5.0 - 10.0, 0.0 - 20.0)  # A's best attack point is 5 m behind A
        expect = [rel[0] / diagonal, rel[1] / diagonal, p0[0] / diagonal, p0[1] / diagonal, *local(1.0, 0.0),
                  3.0 / 10.0, 5.0 / 10.0, 10.0 / 50.0, 20.0 / 50.0, c, sn, lidar_b]
        if mode == "egocentric_near":  # B's nearest surface: the north wall, 30 m off, toward +y
            expect += [30.0 / 40.0, *local(0.0, 1.0)]
    else:
        expect = [10.0 / 50.0, 20.0 / 50.0, 0.5, 3.0 / 10.0, 0.0, 0.0, 0.0, 5.0 / 10.0, lidar_b]
    np.testing.assert_allclose(np.asarray(jax.jit(env.observe_b)(s, p)), expect, atol=1e-5)


# ---------------------------------------------------------------- NaN / inf safety
@pytest.mark.parametrize("mode", ["egocentric", "paper", "egocentric_near"])
def test_degenerate_states_stay_finite(mode):
    env = small_env(obs_mode=mode)
    params = env.make_params(n_obstacles_min=K_SMALL, n_obstacles_max=K_SMALL)
    reset, step_env, _, _, _ = jitted(env)
    _, base = reset(jax.random.key(0), params)
    on_edge = Obstacles.make([[2.0 + 1.5, 0.0], [0.0, 20.0], [20.0, 20.0], [-20.0, -20.0]], np.full((4, 2), 2.0),
                             [0.0, 0.3, 0.0, 0.0], [0, 1, 1, 0], np.ones(4, bool))
    cases = [
        put_cars(base, a=(0.0, 0.0, 0.0, 0.0), b=(0.0, 0.0, 0.0, 0.0)),  # v = 0, same point
        put_cars(base, a=(5.0, 5.0, 1.0, 10.0), b=(5.0, 5.0, -2.0, 10.0)),  # same point, moving
        put_cars(base.replace(obstacles=empty_obstacles()), a=(0.0, 0.0, 3.14159, 10.0)),  # zero obstacles
        put_cars(base.replace(obstacles=on_edge), a=(0.0, 0.0, 0.0, 3.0)),  # A's disc touches an edge
        put_cars(base.replace(obstacles=on_edge), a=(-20.0, -20.0, 0.0, 3.0)),  # at a circle's centre
        put_cars(base, a=(50.0, 50.0, 0.0, 10.0), b=(-50.0, -50.0, 0.0, 10.0)),  # on the walls, far apart
    ]
    for s in cases:
        nan, inf = float("nan"), float("inf")  # a diverged policy's actions count as 0
        for action in (jnp.zeros(2), jnp.array([1.0, -1.0]), jnp.array([-1.0, 1.0]), jnp.array([nan, inf]),
                       jnp.array([-inf, nan])):
            obs, _, r, _, info = step_env(None, s, action, params)
            assert np.all(np.isfinite(np.asarray(obs))) and np.isfinite(float(r))
            assert all(np.isfinite(float(v)) for k, v in info.items() if k != "lidar_A")
        np.testing.assert_array_equal(np.asarray(step_env(None, s, jnp.array([nan, -inf]), params)[0]),
                                      np.asarray(step_env(None, s, jnp.zeros(2), params)[0]))
        assert np.all(np.isfinite(np.asarray(env.observe(s, params))))


def test_zero_obstacle_env_runs_as_an_env_with_its_slots_empty():
    """max_obstacles = 0 (no obstacle arrays at all) steps exactly as an env whose slots are all unused."""
    env0, env = PursuitEnv(max_obstacles=0, n_rays=1, max_steps=50), small_env()
    p0, p = env0.make_params(n_obstacles_min=0, n_obstacles_max=0), env.make_params(n_obstacles_min=0)
    _, s0 = jax.jit(env0.reset)(jax.random.key(0), p0)
    _, s = jitted(env)[0](jax.random.key(0), p)
    s = s.replace(obstacles=empty_obstacles())
    for a, b in (((40.0, 0.0, 0.0, 9.0), (-40.0, 10.0, 3.0, 9.0)), ((0.0, 0.0, 0.0, 5.0), (8.0, 1.0, 0.3, 2.0))):
        # one maneuver for both envs' B (their resets draw different ones)
        cars = {"a": a, "b": b}
        s0 = env0.refresh(put_cars(s0, **cars).replace(opponent=s.opponent), p0)
        got = jax.jit(env0.step_env)(None, s0, jnp.array([0.7, -0.4]), p0)
        want = jitted(env)[1](None, env.refresh(put_cars(s, **cars), p), jnp.array([0.7, -0.4]), p)
        assert tree_allclose((got[0], got[1].car_a, got[1].car_b, got[2], got[4]),
                             (want[0], want[1].car_a, want[1].car_b, want[2], want[4]), atol=1e-5)


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "overrides,field",
    [
        (dict(n_obstacles_min=3, n_obstacles_max=2), "n_obstacles_min"),
        (dict(n_obstacles_max=K_SMALL + 1), "n_obstacles_max"),
        (dict(obstacle_size_min=0.0), "obstacle_size_min"),
        (dict(obstacle_size_min=5.0, obstacle_size_max=4.0), "obstacle_size_min"),
        (dict(dt=0.0), "dt"),
        (dict(l_r=-1.0), "l_r"),
        (dict(l_f=0.0), "l_f"),
        (dict(d0=0.0), "d0"),
        (dict(x_min=10.0, x_max=-10.0), "x_min"),
        (dict(y_min=1.0, y_max=1.0), "y_min"),
        (dict(a_min=2.0, a_max=1.0), "a_min"),
        (dict(delta_min=0.5, delta_max=0.1), "delta_min"),
        (dict(v_min=5.0, v_max=1.0), "v_min"),
        (dict(b_mix=(0.5, 0.5, 0.0, 0.5)), "b_mix"),
        (dict(b_mix=(0.0, 0.0, 0.0, 0.0)), "b_mix"),
        (dict(box_fraction=1.5), "box_fraction"),
        (dict(car_radius=float("nan")), "car_radius"),
        (dict(start_check=0.5), "start_check"),
    ],
)
def test_invalid_params_are_refused_naming_the_field(env, overrides, field):
    with pytest.raises(ValueError, match=field) as made:
        env.make_params(**overrides)
    with pytest.raises(ValueError, match=field) as checked:  # the host-only check (config's) says the same
        env.check_params(**overrides)
    assert str(checked.value) == str(made.value)


def test_the_host_check_passes_what_make_params_makes_and_builds_no_device_array(env):
    overrides = dict(n_obstacles_min=1, n_obstacles_max=K_SMALL, b_mix=(0.2, 0.3, 0.5, 0.0))
    env.make_params(**overrides)
    env.check_params(**overrides)
    host = EnvParams.create_host(**overrides)
    assert all(isinstance(getattr(host, k), np.ndarray) for k in DEFAULTS)
    made = EnvParams.create(**overrides)  # the same values and dtypes, as device arrays
    for k in DEFAULTS:
        assert isinstance(getattr(made, k), jax.Array) and getattr(made, k).dtype == getattr(host, k).dtype
        np.testing.assert_array_equal(np.asarray(getattr(made, k)), getattr(host, k))


def test_invalid_params_refused_by_validate_and_create(env):
    with pytest.raises(ValueError, match="d0"):
        env.validate(env.default_params.replace(d0=jnp.float32(-1.0)))
    with pytest.raises(ValueError, match="capture_reward must be >= 0"):
        env.validate(env.default_params.replace(capture_reward=jnp.float32(-1.0)))
    with pytest.raises(ValueError, match="unknown EnvParams"):
        EnvParams.create(not_a_field=1.0)
    with pytest.raises(ValueError, match="b_mix"):
        EnvParams.create(b_mix=(1.0, 0.0))
    with pytest.raises(ValueError, match="n_obstacles_min"):
        EnvParams.create(n_obstacles_min=1.5)
    with pytest.raises(ValueError, match="max_obstacles"):
        PursuitEnv(max_obstacles=-1)
    with pytest.raises(ValueError, match="obs_mode"):
        PursuitEnv(obs_mode="pixels")


def test_carried_b_push_matches_a_fresh_computation(env, params):
    """B's avoidance field kept in the state (from its collision check) equals the field recomputed at
    B's position, after reset and after steps: the next step's avoidance sees no stale value."""
    _, step_env, _, vreset, _ = jitted(env)
    _, states = vreset(jax.random.split(jax.random.key(7), 8), params)
    refresh = jax.jit(jax.vmap(env.refresh, in_axes=(0, None)))
    np.testing.assert_allclose(np.asarray(states.b_push), np.asarray(refresh(states, params).b_push), atol=1e-6)
    # B driven toward the east wall, so that the field is not zero; a hand edit needs env.refresh.
    b = states.car_b.replace(x=jnp.full(8, 46.0), phi=jnp.zeros(8))
    states = refresh(states.replace(car_b=b), params)
    assert float(states.b_push[:, 0].max()) < 0.0  # the wall 4 m east pushes west
    vstep_env = jax.jit(jax.vmap(env.step_env, in_axes=(None, 0, 0, None)))
    for _ in range(3):
        np.testing.assert_allclose(np.asarray(states.b_push), np.asarray(refresh(states, params).b_push), atol=1e-6)
        _, states, _, _, _ = vstep_env(None, states, jnp.full((8, 2), 0.5), params)


@pytest.mark.parametrize("a_x", [-4.0, 4.0])  # A 4 m behind B (A captures) or 4 m ahead of it (B captures)
def test_a_capture_ends_the_episode_with_its_reward_only_where_it_is_rewarded(a_x):
    """Two parked cars in line, both heading east: the one behind holds the other in its attack sector
    within attack_dist, and after capture_time (2 s = 20 steps) it has captured it. With capture_reward
    > 0 that step ends the episode and A's reward gains +capture_reward for A's capture, -capture_reward
    for B's; with 0 the episode goes on, the capture only reported, the rewards those minus the term."""
    env = small_env(max_steps=50)
    parked = dict(v_init_min=0.0, v_init_max=0.0, b_speed_min=0.0, b_speed_max=0.0, b_mix=(1.0, 0.0, 0.0, 0.0),
                  b_varying_prob=0.0, n_obstacles_min=0, n_obstacles_max=0)
    reset, step_env, _, _, _ = jitted(env)
    sign = 1.0 if a_x < 0 else -1.0
    rewards_by = {}
    for bonus in (0.0, 30.0):
        params = env.make_params(capture_reward=bonus, **parked)
        _, state = reset(jax.random.key(3), params)
        state = env.refresh(state.replace(car_a=state.car_a.replace(x=jnp.float32(a_x), y=jnp.float32(0.0),
                                                                    phi=jnp.float32(0.0)),
                                          car_b=state.car_b.replace(x=jnp.float32(0.0), y=jnp.float32(0.0),
                                                                    phi=jnp.float32(0.0))), params)
        got = []
        for t in range(1, 26):
            _, state, reward, done, info = step_env(None, state, jnp.array([-1.0, 0.0]), params)
            got.append(float(reward))
            captured = bool(info["capture_A"] if sign > 0 else info["capture_B"])
            assert not bool(info["capture_B"] if sign > 0 else info["capture_A"])
            assert captured == (t >= 20), t
            assert bool(done) == (bonus > 0 and t >= 20), t
            if done:
                break
        rewards_by[bonus] = got
    assert len(rewards_by[30.0]) == 20 and len(rewards_by[0.0]) == 25
    np.testing.assert_allclose(rewards_by[30.0][:19], rewards_by[0.0][:19], rtol=1e-6)
    np.testing.assert_allclose(rewards_by[30.0][19] - rewards_by[0.0][19], sign * 30.0, rtol=1e-5)


# Stage VI's scene and speeds (curriculum.yaml): large obstacles, starts at 1-5 m/s with a floor of 1 m/s,
# where a few starts have no way out.
VI_SCENE = dict(n_obstacles_min=12, n_obstacles_max=15, obstacle_size_min=6.0, obstacle_size_max=20.0,
                start_size=80.0, v_min=1.0, v_init_min=1.0, b_mix=(0.0, 0.0, 1.0, 0.0))


def test_start_check_gives_each_car_a_start_with_a_way_out():
    """With start_check, the starts the filter certifies are drawn as they were, and the others turn (or
    slow) to one it certifies: of 600 of VI's starts, 15 cars have no way out without the check and one
    with it (boxed in: no heading of the eight at either speed has one, and its draw is kept); switching
    it is a value (one compilation)."""
    from jaxpursuit.env import shield

    env = PursuitEnv(max_obstacles=17)
    keys = jax.random.split(jax.random.key(7), 600)

    def start(key, params):
        _, s = env.reset(key, params)
        margin = jax.vmap(lambda c: jnp.max(shield.grid_margins(c, s.obstacles, params, env.shield_horizon)))
        cars = jax.tree.map(lambda a, b: jnp.stack([a, b]), s.car_a, s.car_b)
        return s, margin(cars) > params.shield_margin

    run = jax.jit(jax.vmap(start, in_axes=(0, None)))
    with backend_compilations() as compiles:
        off, ok_off = run(keys, env.make_params(**VI_SCENE))
        on, ok_on = run(keys, env.make_params(**VI_SCENE, start_check=1.0))
    assert [c for c in compiles if "start" in c] == ["jit(start)"]
    ok_off, ok_on = np.asarray(ok_off), np.asarray(ok_on)
    assert (~ok_off).sum() == 15 and (~ok_on).sum() == 1
    for field in ("phi", "v"):  # (env, car), as ok_off and ok_on
        drawn, checked = (np.stack([getattr(s.car_a, field), getattr(s.car_b, field)], axis=1) for s in (off, on))
        np.testing.assert_array_equal(checked[ok_off | ~ok_on], drawn[ok_off | ~ok_on])  # certified draws kept
        if field == "phi":  # each of the 14 saved turned (at its drawn speed, here)
            assert np.all(checked[~ok_off & ok_on] != drawn[~ok_off & ok_on])
    for field in ("x", "y"):  # positions, obstacles and B's maneuver as drawn
        np.testing.assert_array_equal(getattr(on.car_b, field), getattr(off.car_b, field))
    chex.assert_trees_all_equal(on.obstacles, off.obstacles)
