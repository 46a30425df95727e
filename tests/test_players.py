"""The cross-play players: the random player's actions and one compiled act for every kind."""

import jax
import jax.numpy as jnp
import numpy as np
from conftest import backend_compilations

from jaxpursuit.baselines import controllers
from jaxpursuit.env import PursuitEnv
from jaxpursuit.experiment import players


def test_random_player_is_uniform_in_the_action_box_and_deterministic():
    obs = jax.random.normal(jax.random.key(0), (20000, 21))
    a = np.asarray(players.random_action(obs))
    assert a.shape == (20000, 2) and a.min() >= -1.0 and a.max() < 1.0
    assert np.all(np.abs(a.mean(0)) < 0.02) and np.all(np.abs(a.std(0) - 1 / np.sqrt(3)) < 0.01)
    assert abs(np.corrcoef(a[:, 0], a[:, 1])[0, 1]) < 0.03
    np.testing.assert_array_equal(a, players.random_action(obs))
    nudged = obs.at[:, 5].add(1e-3)  # any change of what it sees gives another action
    assert np.mean(np.asarray(players.random_action(nudged)) == a) < 0.01


def test_one_compiled_act_serves_every_kind():
    env = PursuitEnv(max_obstacles=4, n_rays=3, max_steps=10)
    params = env.default_params
    actor = {"w": jnp.ones((env.obs_size, 2)) * 0.01}
    act = jax.jit(players.make_act(lambda p, o: jnp.tanh(o @ p["w"])))
    cp = controllers.make(env, params, "pure_pursuit")
    obs = jax.random.uniform(jax.random.key(1), (8, env.obs_size))
    with backend_compilations() as compiles:
        out = [act(players.Player(kind=jnp.int32(k), actor=actor, controller=cp), obs) for k in range(3)]
    np.testing.assert_allclose(out[0], jnp.tanh(obs @ actor["w"]), rtol=1e-6)
    np.testing.assert_allclose(out[1], controllers.act(cp, obs), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(out[2], players.random_action(obs))
    assert compiles.count("jit(act)") == 1  # XLA compiled it once for all three kinds
