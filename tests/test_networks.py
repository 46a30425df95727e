"""Actor, twin critic and the tanh-Gaussian policy."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxpursuit.agents import networks
from jaxpursuit.env import PursuitEnv


def test_tanh_gaussian_log_prob_matches_change_of_variables():
    mean = jnp.array([0.3, -1.2])
    log_std = jnp.array([-0.5, 0.4])
    dist = networks.policy_distribution(mean, log_std)
    a = jnp.array([0.5, -0.9])
    u = np.arctanh(np.asarray(a, np.float64))
    s = np.exp(np.asarray(log_std, np.float64))
    gauss = -0.5 * ((u - np.asarray(mean)) / s) ** 2 - np.log(s) - 0.5 * np.log(2 * np.pi)
    expect = np.sum(gauss - np.log(1 - np.tanh(u) ** 2))
    assert abs(float(dist.log_prob(a)) - expect) < 1e-4


def test_tanh_gaussian_density_integrates_to_one():
    """A numeric check of the tanh correction: the 1-D density of tanh(N) integrates to 1 over (-1, 1)."""
    dist = networks.policy_distribution(jnp.array([0.7]), jnp.array([-0.3]))
    a = jnp.linspace(-1 + 1e-4, 1 - 1e-4, 20001)[:, None]
    density = jnp.exp(jax.vmap(dist.log_prob)(a))
    assert abs(float(jnp.trapezoid(density, a[:, 0])) - 1.0) < 2e-3


def test_samples_lie_in_the_action_box_and_log_probs_are_finite():
    dist = networks.policy_distribution(jnp.zeros((1000, 2)) + 3.0, jnp.full((1000, 2), 1.5))
    a, logp = dist.sample_and_log_prob(seed=jax.random.key(0))
    assert float(jnp.abs(a).max()) <= 1.0 and bool(jnp.isfinite(logp).all())


def test_shapes_and_independent_twin_critics():
    actor, critic = networks.Actor(action_dim=2, hidden=(32, 32)), networks.TwinCritic(hidden=(32, 32))
    obs, act = jnp.ones((5, 13)), jnp.zeros((5, 2))
    pa = actor.init(jax.random.key(0), obs)
    pc = critic.init(jax.random.key(1), obs, act)
    mean, log_std = actor.apply(pa, obs)
    assert mean.shape == (5, 2) and float(log_std.min()) >= networks.LOG_STD_MIN
    q = critic.apply(pc, obs, act)
    assert q.shape == (2, 5) and not np.allclose(np.asarray(q[0]), np.asarray(q[1]))


def test_actor_params_drive_the_env_opponent_without_conversion():
    """An actor's own parameters as the env's opponent: B then moves exactly as when it is handed the
    actor's deterministic action tanh(mean) on B's observation, and other parameters move it elsewhere."""
    actor = networks.Actor(action_dim=2, hidden=(16,))
    env0 = PursuitEnv(max_obstacles=2)
    params = actor.init(jax.random.key(0), jnp.zeros(env0.obs_size))
    apply = networks.deterministic_apply(actor)
    env = PursuitEnv(max_obstacles=2, opponent_apply=apply, opponent_params=params)
    p = env.make_params(n_obstacles_max=2, b_mix=(0.0, 0.0, 0.0, 1.0))
    _, s = jax.jit(env.reset)(jax.random.key(1), p)
    assert int(s.opponent.kind) == 3
    step = jax.jit(env.step_env)
    b_action = apply(params, env.observe_b(s, p))
    mean, _ = actor.apply(params, env.observe_b(s, p))
    np.testing.assert_allclose(np.asarray(b_action), np.tanh(np.asarray(mean)), atol=1e-6)
    by_policy = step(None, s, jnp.zeros(2), p)[1].car_b
    by_hand = step(None, s, jnp.zeros(2), p, b_action)[1].car_b
    np.testing.assert_allclose(np.asarray(jnp.stack(jax.tree.leaves(by_policy))),
                               np.asarray(jnp.stack(jax.tree.leaves(by_hand))), atol=1e-6)
    other = p.replace(opponent_params=actor.init(jax.random.key(7), jnp.zeros(env0.obs_size)))
    assert abs(float(step(None, s, jnp.zeros(2), other)[1].car_b.delta) - float(by_policy.delta)) > 1e-3
