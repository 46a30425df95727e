"""Export to .npz and the NumPy actor: the same deterministic action as the JAX actor, on real
observations, without importing JAX."""

import subprocess
import sys

import jax
import numpy as np
import pytest

from jaxpursuit import export
from jaxpursuit.agents import numpy_actor
from jaxpursuit.runs import loading


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    out = export.main(["run=shipped", f"out={tmp_path_factory.mktemp('export') / 'policy.npz'}"])
    loaded = loading.load_actor("shipped")
    setup, env_params, actor = loaded.setup, loaded.env_params, loaded.actor
    return out, setup, env_params, jax.tree.map(lambda x: x[0], actor)


def test_numpy_actor_matches_the_jax_actor_on_env_observations(shipped):
    path, setup, env_params, actor = shipped
    keys = jax.random.split(jax.random.key(0), 256)
    obs, _ = jax.jit(jax.vmap(setup.env.reset, in_axes=(0, None)))(keys, env_params)
    want = np.asarray(jax.jit(setup.agent.deterministic_action)(actor, obs))
    got = numpy_actor.load(path).act(np.asarray(obs))
    assert got.dtype == np.float32 and got.shape == want.shape == (256, 2)
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert np.std(want, axis=0).min() > 0.01  # the observations drive the actions: not a trivial match


def test_numpy_actor_maps_to_physical_units_and_checks_the_obs_size(shipped):
    pol = numpy_actor.load(shipped[0])
    accel, steer = pol.physical(np.array([[-1.0, 1.0], [1.0, -1.0], [0.0, 0.0]]))
    env_params = shipped[2]
    np.testing.assert_allclose(accel, [env_params.a_min, env_params.a_max, 0.5 * (env_params.a_min + env_params.a_max)])
    np.testing.assert_allclose(steer, [env_params.delta_max, env_params.delta_min, 0.0], atol=1e-7)
    assert pol.meta["obs_mode"] == "egocentric" and pol.meta["n_rays"] == "9"
    with pytest.raises(ValueError, match="last axis must be 21"):
        pol.act(np.zeros((3, 20)))
    with pytest.raises(SystemExit, match="seed: .* has 1 seed"):
        export.main(["run=shipped", f"out={shipped[0].parent / 'x.npz'}", "seed=4"])


def test_numpy_actor_runs_without_jax(shipped):
    code = ("import sys, numpy as np; from jaxpursuit.agents import numpy_actor as m; "
            f"p = m.load({str(shipped[0])!r}); a = p.act(np.zeros((4, p.obs_size))); "
            "assert a.shape == (4, 2); assert 'jax' not in sys.modules, 'jax was imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def car(state_car, i: int) -> dict:
    return {k: float(getattr(state_car, k)[i]) for k in ("x", "y", "phi", "v", "delta")}


def obstacles(o, i: int) -> dict:
    used = np.asarray(o.mask[i])
    return {"centers": np.asarray(o.centers[i])[used], "sizes": np.asarray(o.sizes[i])[used],
            "angles": np.asarray(o.angles[i])[used], "kinds": np.asarray(o.kinds[i])[used]}


@pytest.mark.parametrize("mode", ["egocentric", "paper", "egocentric_near"])
def test_the_exported_observation_is_the_envs_from_the_raw_world_state(shipped, mode, tmp_path):
    """NumPy alone, from car poses, speeds, steering and the obstacles (circles and rotated boxes of VI's
    scene), gives the env's own observation of A and of B, over random states after random driving."""
    from jaxpursuit.agents import numpy_observation
    from jaxpursuit.env import PursuitEnv

    _, setup, env_params, _ = shipped
    env = PursuitEnv(max_obstacles=setup.env.max_obstacles, n_rays=setup.env.n_rays, obs_mode=mode)
    params = env.validate(env_params.replace(opponent_params=None, b_pool=np.ones((1,), np.float32),
                                             b_mix=np.array([0.0, 0.0, 1.0, 0.0], np.float32)))
    n = 48
    _, state = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(jax.random.split(jax.random.key(3), n), params)
    step = jax.jit(jax.vmap(env.step_env, in_axes=(None, 0, 0, None)))
    for t in range(12):  # some speed, steering and turned headings; no auto-reset, so a crashed car stays put
        actions = jax.random.uniform(jax.random.key(t), (n, 2), minval=-1.0, maxval=1.0)
        _, state, _, _, _ = step(None, state, actions, params)
    want_a = np.asarray(jax.jit(jax.vmap(env.observe, in_axes=(0, None)))(state, params))
    want_b = np.asarray(jax.jit(jax.vmap(env.observe_b, in_axes=(0, None)))(state, params))
    constants = {k: float(getattr(params, k)) for k in numpy_observation.CONSTANTS}
    for i in range(n):
        a, b, o = car(state.car_a, i), car(state.car_b, i), obstacles(state.obstacles, i)
        np.testing.assert_allclose(numpy_observation.observe(mode, env.n_rays, constants, a, b, o), want_a[i],
                                   atol=2e-5, err_msg=f"A, state {i}")
        np.testing.assert_allclose(numpy_observation.observe(mode, env.n_rays, constants, b, a, o), want_b[i],
                                   atol=2e-5, err_msg=f"B, state {i}")
    at = 8 if mode == "paper" else 12
    assert (want_a[:, at:at + env.n_rays] < 1.0).mean() > 0.2  # the lidar sees obstacles and walls: not all empty
    if mode == "egocentric_near":  # the nearest surface is seen from most states, in every direction
        assert (want_a[:, -3] < 1.0).mean() > 0.5 and (want_a[:, -2] < -0.2).any() and (want_a[:, -1] < -0.2).any()


def test_an_exported_policy_observes_and_acts_as_the_jax_actor_and_refuses_another_env(shipped, tmp_path):
    from jaxpursuit.jobs import export_actor

    path, setup, env_params, actor = shipped
    policy = numpy_actor.load(path)
    assert policy.format == numpy_actor.FORMAT and policy.obs_spec == "jaxpursuit-obs-v1"
    _, state = jax.jit(setup.env.reset)(jax.random.key(5), env_params)
    obs = policy.observe(car(jax.tree.map(lambda x: x[None], state.car_a), 0),
                         car(jax.tree.map(lambda x: x[None], state.car_b), 0),
                         obstacles(jax.tree.map(lambda x: x[None], state.obstacles), 0))
    np.testing.assert_allclose(obs, np.asarray(jax.jit(setup.env.observe)(state, env_params)), atol=2e-5)
    want = np.asarray(jax.jit(setup.agent.deterministic_action)(actor, obs))
    np.testing.assert_allclose(policy.act(obs), want, atol=1e-5)
    export_actor.check_matches(policy, setup.env, env_params)
    with pytest.raises(ValueError, match=r"^obs/lidar_range: the policy file was exported with 25, the env has 30"):
        export_actor.check_matches(policy, setup.env, env_params.replace(lidar_range=np.float32(30.0)))
    # An older file (v1: no observation constants) still loads and acts, and says why it cannot observe.
    with np.load(path) as z:
        entries = {k: z[k] for k in z.files if not k.startswith("obs/")}
    np.savez(tmp_path / "v1.npz", **{**entries, "format": np.array("jaxpursuit-actor-v1")})
    old = numpy_actor.load(tmp_path / "v1.npz")
    np.testing.assert_array_equal(old.act(np.asarray(obs)), policy.act(obs))
    with pytest.raises(ValueError, match="holds no constants of the jaxpursuit-obs-v1 observation; export it again"):
        old.observe({}, {}, {})
    np.savez(tmp_path / "v0.npz", **{**entries, "obs/spec": np.array("jaxpursuit-obs-v0")})
    with pytest.raises(ValueError, match="observation spec jaxpursuit-obs-v0 is not this version's"):
        numpy_actor.load(tmp_path / "v0.npz")


def test_the_exported_safety_filter_is_the_envs(shipped, tmp_path):
    from jaxpursuit.env import shield

    path, setup, env_params, _ = shipped
    policy = numpy_actor.load(path)
    assert policy.shield_horizon == setup.env.shield_horizon and policy.shield_mode == setup.env.shield_mode
    keys = jax.random.split(jax.random.key(7), 24)
    _, states = jax.jit(jax.vmap(setup.env.reset, in_axes=(0, None)))(keys, env_params)
    # A at full speed 1.5 to 5 m off its nearest obstacle, aimed at it, asks for full throttle: work for the filter
    o = states.obstacles
    pos = np.stack([np.asarray(states.car_a.x), np.asarray(states.car_a.y)], -1)
    d = np.where(np.asarray(o.mask), np.linalg.norm(np.asarray(o.centers) - pos[:, None], axis=-1), np.inf)
    k = np.argmin(d, axis=1)
    centre, size = np.asarray(o.centers)[np.arange(24), k], np.asarray(o.sizes)[np.arange(24), k].max(-1)
    away = (pos - centre) / np.linalg.norm(pos - centre, axis=-1, keepdims=True)
    pos = centre + away * (size + float(env_params.car_radius) + 1.5 + 0.5 * (np.arange(24) % 8))[:, None]
    cars = states.car_a.replace(x=pos[:, 0].astype(np.float32), y=pos[:, 1].astype(np.float32),
                                phi=np.arctan2(-away[:, 1], -away[:, 0]).astype(np.float32),
                                v=np.full(24, float(env_params.v_max), np.float32))
    u = np.tile(np.array([1.0, 0.1], np.float32), (24, 1))  # a little left: no tie between the locks
    accel, steer = shield.to_physical(u, env_params)
    h, mode = setup.env.shield_horizon, setup.env.shield_mode
    a, s, intervened = jax.jit(jax.vmap(lambda c, a, s, ob: shield.filter_controls(c, a, s, ob, env_params, h, mode)))(
        cars, accel, steer, o)
    margins = np.asarray(jax.jit(jax.vmap(lambda c, ob: shield.grid_margins(c, ob, env_params, h)))(cars, o))
    compared = 0
    for i in range(24):
        safe = margins[i] > float(env_params.shield_margin)
        best = (np.sort(np.sum((np.asarray(shield.GRID)[safe] - u[i]) ** 2, -1))[:2] if safe.any()
                else np.sort(margins[i])[-2:])
        if np.min(np.abs(margins[i] - float(env_params.shield_margin))) < 1e-3 or np.ptp(best) < 1e-4 < len(best) - 1:
            continue  # float32 against float64 within rounding of the threshold or of a tie: either way is right
        got, flag = policy.shield(u[i], car(cars, i), obstacles(o, i))
        assert flag == bool(intervened[i])
        np.testing.assert_allclose(got, np.asarray(shield.to_normalised(a[i], s[i], env_params)), atol=1e-5)
        compared += 1
    assert compared >= 16 and int(np.sum(np.asarray(intervened))) >= 4
    with np.load(path) as z:
        entries = {k: z[k] for k in z.files if not k.startswith("shield/")}
    np.savez(tmp_path / "old.npz", **entries)
    with pytest.raises(ValueError, match=r"holds no safety-filter constants \(shield/\*\); export it again"):
        numpy_actor.load(tmp_path / "old.npz").shield(u[0], car(cars, 0), obstacles(o, 0))
