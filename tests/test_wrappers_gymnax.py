"""The gymnax env: a real gymnax `Environment` under gymnax's own wrappers, jitted and vmapped; the same
steps as `PursuitEnv`; the installed gymnax's step convention and registry; rejax's SAC learning on it."""

import importlib.util
import os
import subprocess
import sys

import jax
import numpy as np
import pytest

gymnax = pytest.importorskip("gymnax")  # the `gymnax` extra; dev installs it

from gymnax.environments import environment, spaces  # noqa: E402
from gymnax.wrappers.purerl import FlattenObservationWrapper, LogWrapper  # noqa: E402

from jaxpursuit.env import PursuitEnv  # noqa: E402
from jaxpursuit.wrappers import gymnax as pursuit_gymnax  # noqa: E402
from jaxpursuit.wrappers.gymnax import ENV_ID, SPLIT_DONE, PursuitGymnax, PursuitGymnaxParams  # noqa: E402
from tests.conftest import import_without, run_at_defaults  # noqa: E402

ENV = PursuitEnv(max_obstacles=4, n_rays=3, max_steps=25)
PARAMS = ENV.make_params(n_obstacles_min=2, n_obstacles_max=4, b_mix=(0.3, 0.3, 0.4, 0.0))
N, STEPS = 8, 80


def unpack(out: tuple) -> tuple:
    """(obs, state, reward, done, info) from either gymnax convention."""
    if SPLIT_DONE:
        obs, state, reward, terminated, truncated, info = out
        return obs, state, reward, terminated | truncated, info
    return out


def test_is_a_gymnax_environment_with_gymnax_spaces_and_registration():
    env = PursuitGymnax(ENV, PARAMS)
    assert isinstance(env, environment.Environment) and env.name == ENV_ID
    params = env.default_params
    assert isinstance(params, PursuitGymnaxParams) and params.max_steps_in_episode == ENV.max_steps
    obs_space, act_space = env.observation_space(params), env.action_space(params)
    assert isinstance(obs_space, spaces.Box) and isinstance(act_space, spaces.Box)
    assert obs_space.shape == (ENV.obs_size,) and act_space.shape == (2,) and env.num_actions == 2
    obs, state = env.reset(jax.random.key(0), params)
    assert bool(obs_space.contains(obs)) and bool(act_space.contains(act_space.sample(jax.random.key(1))))
    if hasattr(gymnax, "register"):  # gymnax >= 1.0 has a registry
        made, made_params = gymnax.make(ENV_ID)
        assert ENV_ID in gymnax.registered_envs
    else:
        made, made_params = pursuit_gymnax.make(ENV_ID)
        assert ENV_ID not in gymnax.registered_envs
    assert isinstance(made, PursuitGymnax) and made_params.max_steps_in_episode == made.env.max_steps
    with pytest.raises(ValueError, match="env_id"):
        pursuit_gymnax.make("CartPole-v1")
    with pytest.raises(ValueError, match="max_steps_in_episode"):
        PursuitGymnax(PursuitEnv(max_steps=10), params)


def test_stage_params_and_a_trained_b_refused():
    _, params = pursuit_gymnax.make(stage="I")
    assert float(params.b_mix[3]) == 0.0
    with pytest.raises(ValueError, match="self_play"):
        PursuitGymnax(stage="V")  # B is A's frozen copy there
    with pytest.raises(ValueError, match="stage must be one of"):
        PursuitGymnax(stage="VII")


def test_steps_as_pursuit_env_under_gymnax_wrappers_jitted_and_vmapped():
    """gymnax's LogWrapper over its FlattenObservationWrapper over the env, under jit(vmap): the steps of
    `PursuitEnv.step_transition` in the installed gymnax's convention, and each returned episode return
    the sum of that episode's rewards."""
    env = LogWrapper(FlattenObservationWrapper(PursuitGymnax(ENV, PARAMS)))
    params = env.default_params
    keys = jax.random.split(jax.random.key(3), N)
    obs, state = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, params)
    ours = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))
    theirs = jax.jit(jax.vmap(ENV.step_transition, in_axes=(0, 0, 0, None)))
    ref_state, running, finished = state.env_state, np.zeros(N), 0
    for t in range(STEPS):
        k = jax.random.split(jax.random.key(100 + t), N)
        action = jax.random.uniform(jax.random.key(t), (N, 2), minval=-1, maxval=1)
        out = ours(k, state, action, params)
        assert len(out) == (6 if SPLIT_DONE else 5)
        obs, state, reward, done, info = unpack(out)
        r_obs, ref_state, r_reward, r_done, r_info, final_obs = theirs(k, ref_state, action, PARAMS)
        for a, b in ((obs, r_obs), (reward, r_reward), (done, r_done)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        for a, b in zip(jax.tree.leaves(state.env_state), jax.tree.leaves(ref_state), strict=True):
            np.testing.assert_array_equal(a, b)
        if SPLIT_DONE:  # gymnax 1.x: the time limit apart from terminated, the pre-reset obs in info
            np.testing.assert_array_equal(out[3], r_info["terminated"])
            np.testing.assert_array_equal(out[4], r_info["truncated"])
            np.testing.assert_array_equal(info["final_observation"], final_obs)
        running += np.asarray(reward)
        done = np.asarray(done)
        np.testing.assert_array_equal(info["returned_episode"], done)
        for i in np.flatnonzero(done):
            assert float(info["returned_episode_returns"][i]) == pytest.approx(running[i], rel=1e-4, abs=1e-3)
            assert 1 <= int(info["returned_episode_lengths"][i]) <= ENV.max_steps
            finished += 1
        running[done] = 0.0
    assert obs.shape == (N, ENV.obs_size) and finished >= N  # every env reached at least one auto-reset


REJAX_SAC = """
import json
import jax
import rejax
from rejax.evaluate import evaluate
from jaxpursuit.wrappers import gymnax as pursuit_gymnax

env, params = pursuit_gymnax.make(stage="I")
algo = rejax.SAC.create(env=env, env_params=params, num_envs=1, total_timesteps=4000, fill_buffer=1000,
                        eval_freq=4000, batch_size=256, hidden_layer_sizes=(64, 64), learning_rate=1e-3)
_, (lengths, returns) = jax.jit(algo.train)(jax.random.key(0))


def random_act(obs, key):
    return jax.random.uniform(key, (2,), minval=-1.0, maxval=1.0)


_, random_returns = evaluate(random_act, jax.random.key(1), env, params, 128, params.max_steps_in_episode)
print(json.dumps([float(returns[-1].mean()), float(random_returns.mean())]))
"""


def test_rejax_sac_trains_on_it_and_beats_random_actions():
    """rejax's own SAC, 4000 env steps, then its own evaluation (128 episodes of its deterministic actor)
    against uniform random actions. Its time goes on running (3000 updates, 384 episodes), not compiling, so
    it runs in a process of its own at XLA's default optimisation level (98 CPU s at the suite's level 0,
    69 there)."""
    if importlib.util.find_spec("rejax") is None:  # found, not imported: the subprocess imports it
        pytest.skip("rejax, the bench extra's peer (installed with dev), is not installed")
    if SPLIT_DONE:  # dev pins gymnax < 1.0, so this runs in the suite; with gymnax 1.x rejax itself cannot step
        pytest.skip("rejax 0.1.3 unpacks the five-value step of gymnax < 1.0")
    trained, random_return = run_at_defaults(REJAX_SAC, timeout=600)
    assert trained > random_return + 10.0, (trained, random_return)


def test_missing_gymnax_names_the_extra(monkeypatch):
    assert 'pip install -e ".[gymnax]"' in str(import_without(monkeypatch, "jaxpursuit.wrappers.gymnax", "gymnax"))
    with pytest.raises(ImportError, match=r"\[gymnax\]"):
        from jaxpursuit import wrappers

        _ = wrappers.PursuitGymnax


GYMNAX_1 = "1.0.1"  # the gymnax that a fresh `pip install -e ".[gymnax]"` resolves to (dev pins < 1.0 for rejax)
MAKE_BY_NAME = """
import jax, gymnax
from jaxpursuit.wrappers import gymnax as pursuit_gymnax
assert gymnax.__file__.startswith({target!r}), gymnax.__file__
env, params = gymnax.make("Pursuit-v0")  # as README.md and docs/interop.md show it, for gymnax >= 1.0
obs, state = env.reset(jax.random.key(0), params)
out = env.step(jax.random.key(1), state, env.action_space(params).sample(jax.random.key(2)), params)
assert isinstance(env, pursuit_gymnax.PursuitGymnax) and obs.shape == (21,) and len(out) == 6, (env, obs.shape)
"""


def test_gymnax_1_makes_it_by_name_as_the_readme_shows(tmp_path):
    """`gymnax.make("Pursuit-v0")` under gymnax 1.x, the version the gymnax extra installs: that gymnax alone
    (from the package index, as the install itself) on top of this environment, in a subprocess."""
    target = tmp_path / "gymnax1"
    pip = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(target),
                          f"gymnax=={GYMNAX_1}"], capture_output=True, text=True, timeout=300)
    assert pip.returncode == 0, f"pip could not install gymnax {GYMNAX_1} (the index is needed): {pip.stderr[-2000:]}"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(target), os.environ.get("PYTHONPATH", "")])}
    run = subprocess.run([sys.executable, "-c", MAKE_BY_NAME.format(target=str(target))], env=env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
