"""Constrained SAC: the cost critic's target, the multiplier's term in the actor's loss, the dual step on the
episodes' crashes, SAC's reward side unchanged at lambda = 0, the fused loop's costs, and the config's refusals."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpursuit import config
from jaxpursuit.agents.constrained_sac import ConstrainedSAC
from jaxpursuit.agents.sac import SAC, SACHyper
from jaxpursuit.env import PursuitEnv
from jaxpursuit.loop.fused import make_train
from jaxpursuit.loop.league import LeagueParams
from tests.conftest import pool_env
from tests.test_sac import ACT, OBS, B
from tests.test_sac import make_batch as sac_batch


@pytest.fixture(scope="module")
def agent():
    return ConstrainedSAC(OBS, ACT, hidden=(16, 16), lr=1e-2)


def make_batch(key, terminated):
    """test_sac's batch, with a cost on about 30% of the transitions."""
    batch = sac_batch(key, terminated)
    return {**batch, "cost": (jax.random.uniform(jax.random.fold_in(key, 7), (B,)) < 0.3).astype(jnp.float32)}


def test_the_cost_critic_regresses_on_the_discounted_cost(agent):
    state = agent.init(jax.random.key(0))
    hyper = SACHyper.create(gamma=0.9)
    key = jax.random.key(2)
    for terminated in (0.0, 1.0):
        batch = make_batch(jax.random.key(1), terminated)
        loss, _ = agent.cost_critic_loss(state.cost_critic_params, state, batch, key, hyper)
        next_a, _ = agent.sample_action(state.actor_params, batch["next_obs"], key)
        q_next = np.maximum(np.asarray(agent.cost_q(state.target_cost_critic_params, batch["next_obs"], next_a)), 0)
        target = np.asarray(batch["cost"]) + 0.9 * (1 - terminated) * q_next
        q = np.asarray(agent.cost_critic.apply(state.cost_critic_params, batch["obs"], batch["action"])[0])
        assert float(loss) == pytest.approx(0.5 * np.mean((q - target) ** 2), rel=1e-5)


def test_the_actor_pays_lambda_times_the_cost_critic_clipped_at_zero(agent):
    state = agent.init(jax.random.key(0))
    batch, key = make_batch(jax.random.key(1), 0.0), jax.random.key(3)
    zero, _ = agent.actor_loss(state.actor_params, state.replace(lagrange=jnp.float32(0.0)), batch, key)
    three, _ = agent.actor_loss(state.actor_params, state.replace(lagrange=jnp.float32(3.0)), batch, key)
    a, _ = agent.sample_action(state.actor_params, batch["obs"], key)
    q_cost = np.asarray(agent.cost_q(state.cost_critic_params, batch["obs"], a))
    assert np.any(q_cost < 0) and np.any(q_cost > 0)  # a fresh critic errs both ways: the clip is exercised
    assert float(three - zero) == pytest.approx(3.0 * np.maximum(q_cost, 0).mean(), rel=1e-4, abs=1e-6)
    # where the critic is below zero everywhere, the multiplier's term gives the actor nothing to chase
    head = state.cost_critic_params["params"]["VmapDense_0"]["bias"]
    low = jax.tree.map(lambda x: x, state.cost_critic_params)
    low["params"]["VmapDense_0"]["bias"] = head - 100.0
    grads = [jax.grad(lambda p, lam=lam: agent.actor_loss(p, state.replace(lagrange=jnp.float32(lam),
                                                                           cost_critic_params=low), batch, key)[0])(
        state.actor_params) for lam in (0.0, 3.0)]
    for g0, g3 in zip(jax.tree.leaves(grads[0]), jax.tree.leaves(grads[1]), strict=True):
        np.testing.assert_array_equal(np.asarray(g0), np.asarray(g3))


def test_at_lambda_zero_the_reward_side_is_sacs_bit_for_bit(agent):
    sac = SAC(OBS, ACT, hidden=(16, 16), lr=1e-2)
    state = agent.init(jax.random.key(0))
    plain = sac.initial_state(state.actor_params, state.critic_params)
    batch, key, hyper = make_batch(jax.random.key(1), 0.0), jax.random.key(2), SACHyper.create()
    got, info = jax.jit(agent.update)(state, batch, key, hyper)
    want, _ = jax.jit(sac.update)(plain, batch, jax.random.split(key)[0], hyper)
    for name in ("actor_params", "critic_params", "target_critic_params", "log_alpha"):
        for g, w in zip(jax.tree.leaves(getattr(got, name)), jax.tree.leaves(getattr(want, name)), strict=True):
            np.testing.assert_array_equal(np.asarray(g), np.asarray(w), err_msg=name)
    assert set(info) == set(agent.update_metrics)
    moved = [np.any(np.asarray(n) != np.asarray(o)) for n, o in
             zip(jax.tree.leaves(got.cost_critic_params), jax.tree.leaves(state.cost_critic_params), strict=True)]
    assert all(moved)  # the cost critic took its own step


def test_the_multiplier_climbs_on_crashes_beyond_the_budget_and_stays_non_negative(agent):
    state = agent.init(jax.random.key(0)).replace(lagrange=jnp.float32(1.0))
    hyper = SACHyper.create(cost_budget=0.1, lagrange_lr=2.0)

    def step(s, finished, crashes, learning=True):
        return agent.record_episodes(s, jnp.int32(finished), jnp.int32(crashes), hyper, jnp.bool_(learning))

    assert float(step(state, 10, 3).lagrange) == pytest.approx(1.0 + 2.0 * (3 - 0.1 * 10))
    assert float(step(state, 10, 0).lagrange) == 0.0  # 1 - 2: held at zero
    assert float(step(state, 10, 3, learning=False).lagrange) == 1.0  # before the updates start
    assert float(step(state, 0, 0).lagrange) == 1.0
    assert SAC(OBS, ACT).record_episodes(state, jnp.int32(10), jnp.int32(3), hyper, jnp.bool_(True)) is state


def test_the_fused_loop_stores_as_cost_the_crashes_the_multiplier_counts():
    """Budget 0 and updates from the first step: lambda ends at lagrange_lr times A's crashes in the chunk,
    and the buffer's costs are those crashes."""
    plain = PursuitEnv(max_obstacles=8, max_steps=30)
    agent = ConstrainedSAC(plain.obs_size, plain.action_size, hidden=(8,))
    env = pool_env(plain, agent)
    init, chunk = make_train(env, agent, num_envs=8, buffer_size=512, batch_size=8, learning_starts=0,
                             iters_per_chunk=60)
    params = env.make_params(n_obstacles_min=8, n_obstacles_max=8, obstacle_size_min=10.0, obstacle_size_max=10.0,
                             start_size=20.0, v_init_min=5.0, v_init_max=5.0)
    runner = jax.jit(init)(jax.random.key(0), params)
    runner, m = jax.jit(chunk)(runner, params, LeagueParams.create(), SACHyper.create(cost_budget=0.0,
                                                                                    lagrange_lr=0.5), jnp.int32(1))
    crashes = int(m["collisions_A"])
    assert crashes > 0  # the scene is crowded enough to test anything
    assert float(runner.agent.lagrange) == pytest.approx(0.5 * crashes) == float(m["lagrange"])
    assert float(jnp.sum(runner.buffer.data["cost"])) == crashes
    assert np.isfinite(float(m["cost_critic_loss"]))


@pytest.mark.parametrize("override, key", [("sac.cost_budget=-0.1", "sac.cost_budget"),
                                           ("sac.cost_budget=1.5", "sac.cost_budget"),
                                           ("sac.lagrange_lr=-1", "sac.lagrange_lr"),
                                           ("sac.init_lagrange=-1", "sac.init_lagrange")])
def test_bad_constraint_values_are_refused_naming_the_key(override, key):
    with pytest.raises(config.ConfigError, match=key.replace(".", r"\.")):
        config.load([override])


def test_the_constraint_needs_sac():
    with pytest.raises(config.ConfigError, match=r"sac\.cost_budget.*agent=crossq"):
        config.load(["agent=crossq", "sac.cost_budget=0.01"])
