"""The Gymnasium and PettingZoo wrappers: their own checkers with warnings as errors, the vector env
against Gymnasium's SyncVectorEnv in both auto-reset modes, B's reward from its own side, and a core
package that never imports the optional libraries."""

import subprocess
import sys
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")  # the `interop` extra; .ci/run installs it with dev
pytest.importorskip("pettingzoo")

from gymnasium.utils.env_checker import check_env  # noqa: E402
from gymnasium.vector import AutoresetMode, SyncVectorEnv  # noqa: E402
from pettingzoo.test import parallel_api_test, parallel_seed_test  # noqa: E402

from jaxpursuit.env import PursuitEnv  # noqa: E402
from jaxpursuit.wrappers import PursuitGymEnv, PursuitParallelEnv, PursuitVectorEnv  # noqa: E402
from jaxpursuit.wrappers.gym_env import ENV_ID  # noqa: E402

ENV = PursuitEnv(max_obstacles=4, n_rays=3, max_steps=15)
PARAMS = ENV.make_params(n_obstacles_min=2, n_obstacles_max=4, b_mix=(0.3, 0.3, 0.4, 0.0))


def test_gym_env_passes_check_env_with_no_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(ENV_ID, env=ENV, params=PARAMS, render_mode="rgb_array")
        check_env(env.unwrapped)  # every render mode, through the registered spec
        frame = env.unwrapped.render()
    assert frame.shape == (400, 400, 3) and frame.dtype == np.uint8 and frame.std() > 0
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    again, _ = env.reset(seed=3)
    np.testing.assert_array_equal(obs, again)


def test_gym_env_ends_episodes_as_the_env_does():
    env = PursuitGymEnv(ENV, PARAMS)
    env.reset(seed=0)
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated):
        _, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
        steps += 1
        assert isinstance(reward, float) and {"I1_A", "distance", "collision_B"} <= set(info)
    assert terminated == (info["collision_A"] or info["collision_B"])
    assert truncated == (not terminated and steps == ENV.max_steps) and steps <= ENV.max_steps
    with pytest.raises(gym.error.ResetNeeded):
        PursuitGymEnv(ENV, PARAMS).step(np.zeros(2))
    with pytest.raises(ValueError, match="render_mode"):
        PursuitGymEnv(ENV, PARAMS, render_mode="human")


def test_self_play_gym_env_has_the_shipped_actor_as_b():
    env = PursuitGymEnv.self_play("shipped")
    assert float(env.params.b_mix[3]) == 1.0 and env.env.opponent_apply is not None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=True)


def _infos_equal(ours, ref, n):
    for k in {k for k in (*ours, *ref) if not k.startswith("_")}:
        m1, m2 = (d.get(f"_{k}", np.zeros(n, bool)) for d in (ours, ref))
        np.testing.assert_array_equal(m1, m2, err_msg=k)
        if not m1.any():
            continue
        if k == "final_info":
            _infos_equal(ours[k], ref[k], n)
        elif k == "final_obs":
            for a, b in zip(ours[k][m1], ref[k][m2], strict=True):
                np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-5)
        else:
            assert ours[k].dtype == ref[k].dtype, k
            np.testing.assert_allclose(ours[k][m1], ref[k][m2], rtol=1e-5, atol=1e-5, err_msg=k)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_vector_env_equals_gymnasiums_sync_vector_env(mode):
    """One jitted batch gives what Gymnasium's own SyncVectorEnv over PursuitGymEnvs gives: observations,
    rewards, flags and infos (final_obs / final_info in SAME_STEP), through many auto-resets. Floats
    agree to float32 rounding (a vmapped program fuses differently from one env's)."""
    n = 5
    ours = PursuitVectorEnv(n, ENV, PARAMS, autoreset_mode=mode)
    ref = SyncVectorEnv([lambda: PursuitGymEnv(ENV, PARAMS) for _ in range(n)], autoreset_mode=mode)
    assert ours.metadata["autoreset_mode"] == mode and ours.observation_space.shape == (n, ENV.obs_size)
    o1, _ = ours.reset(seed=7)
    o2, _ = ref.reset(seed=7)
    np.testing.assert_allclose(o1, o2, rtol=1e-5, atol=1e-6)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(50):
        actions = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        mine, theirs = ours.step(actions), ref.step(actions)
        for a, b, what in zip(mine[:4], theirs[:4], ("obs", "reward", "terminated", "truncated"), strict=True):
            assert a.dtype == b.dtype, what
            np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-5, err_msg=what)
        assert ours.observation_space.contains(mine[0])
        _infos_equal(mine[4], theirs[4], n)
        ends += int(np.sum(mine[2] | mine[3]))
    assert ends >= 10  # auto-reset was exercised (15-step episodes)


def test_vector_env_refuses_bad_arguments():
    with pytest.raises(ValueError, match="num_envs"):
        PursuitVectorEnv(0, ENV, PARAMS)
    with pytest.raises(ValueError, match="autoreset_mode"):
        PursuitVectorEnv(2, ENV, PARAMS, autoreset_mode=AutoresetMode.DISABLED)
    with pytest.raises(ValueError, match="seed"):
        PursuitVectorEnv(2, ENV, PARAMS).reset(seed=[1, 2, 3])


def test_parallel_env_passes_pettingzoos_tests_with_no_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(PursuitParallelEnv(ENV, PARAMS), num_cycles=200)
        parallel_seed_test(lambda: PursuitParallelEnv(ENV, PARAMS))
    env = PursuitParallelEnv(ENV, PARAMS, render_mode="rgb_array")
    env.reset(seed=0)
    assert env.render().shape == (400, 400, 3)


def test_b_reward_is_as_reward_seen_from_b():
    """B's reward in a state equals A's reward in the mirrored state (cars and actions swapped)."""
    env = PursuitParallelEnv(ENV, PARAMS)
    obs, _ = env.reset(seed=11)
    swap = jax.jit(lambda s, a, b: ENV.step_env(None, s, a, PARAMS, b))
    mirror = jax.jit(lambda s: ENV.refresh(s.replace(car_a=s.car_b, car_b=s.car_a, held_a=s.held_b,
                                                     held_b=s.held_a), PARAMS))
    observe = jax.jit(lambda s: ENV.observe(s, PARAMS))
    rng = np.random.default_rng(1)
    for _ in range(ENV.max_steps):
        mirrored = mirror(env._state)
        np.testing.assert_allclose(observe(mirrored), obs["B"], rtol=1e-6, atol=1e-6)
        a, b = (rng.uniform(-1, 1, 2).astype(np.float32) for _ in range(2))
        obs, rewards, term, trunc, _ = env.step({"A": a, "B": b})
        _, _, reward_mirrored, _, _ = swap(mirrored, jnp.asarray(b), jnp.asarray(a))
        assert rewards["B"] == pytest.approx(float(reward_mirrored), rel=1e-5, abs=1e-5)
        if term["A"] or trunc["A"]:
            break
    assert not env.agents


def test_core_package_never_imports_the_optional_libraries():
    """Gymnasium alone, where installed, to register the id (`import jaxpursuit`); no other optional library."""
    code = ("import sys, jaxpursuit, jaxpursuit.train, jaxpursuit.evaluate, jaxpursuit.wrappers; "
            "optional = ('pettingzoo', 'gymnax', 'jaxmarl', 'tensorboardX', 'wandb'); "
            "bad = [m for m in optional if m in sys.modules]; assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)
    # and without Gymnasium the package imports and trains as before: the registration is skipped
    blocked = ("import sys; sys.modules['gymnasium'] = None; import jaxpursuit, jaxpursuit.train; "
               "assert 'jaxpursuit.wrappers.gym_env' not in sys.modules")
    subprocess.run([sys.executable, "-c", blocked], check=True)



def test_import_jaxpursuit_registers_the_gymnasium_id():
    """After `import jaxpursuit` alone (a fresh process: nothing else imported), gymnasium.make finds the env."""
    import subprocess
    import sys

    import jaxpursuit
    from jaxpursuit.wrappers import gym_env

    code = ("import jaxpursuit, gymnasium, sys; loaded = 'jaxpursuit.wrappers.gym_env' in sys.modules; "
            "env = gymnasium.make('jaxpursuit/Pursuit-v0'); obs, _ = env.reset(seed=0); print(loaded, obs.shape)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    # the wrapper loads only when made: `import jaxpursuit` itself stays light
    assert out.stdout.split()[-2:] == ["False", "(21,)"] and gym_env.ENV_ID == jaxpursuit.GYMNASIUM_ID
