"""SAC: Bellman targets (terminal vs truncated), temperature loss, Polyak update, learning on a fixed batch."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpursuit.agents.sac import SAC, SACHyper, check_hyper

OBS, ACT, B = 5, 2, 32


@pytest.fixture(scope="module")
def agent():
    return SAC(OBS, ACT, hidden=(16, 16), lr=1e-2)


def make_batch(key, terminated):
    k = jax.random.split(key, 4)
    return {"obs": jax.random.normal(k[0], (B, OBS)), "action": jax.random.uniform(k[1], (B, ACT), minval=-1),
            "reward": jax.random.normal(k[2], (B,)), "next_obs": jax.random.normal(k[3], (B, OBS)),
            "terminated": jnp.full((B,), terminated, jnp.float32)}


def test_critic_loss_with_gamma_zero_is_regression_on_reward(agent):
    state = agent.init(jax.random.key(0))
    batch = make_batch(jax.random.key(1), 0.0)
    loss, _ = agent.critic_loss(state.critic_params, state, batch, jax.random.key(2), SACHyper.create(gamma=0.0))
    q = np.asarray(agent.critic.apply(state.critic_params, batch["obs"], batch["action"]), np.float64)
    expect = 0.5 * np.sum(np.mean((q - np.asarray(batch["reward"])) ** 2, axis=1))
    assert float(loss) == pytest.approx(expect, rel=1e-5)


def test_termination_stops_bootstrapping_truncation_does_not(agent):
    state = agent.init(jax.random.key(0))
    hyper0, hyper = SACHyper.create(gamma=0.0), SACHyper.create(gamma=0.9)
    key = jax.random.key(3)
    term, trunc = make_batch(jax.random.key(1), 1.0), make_batch(jax.random.key(1), 0.0)
    def loss(b, h):
        return float(agent.critic_loss(state.critic_params, state, b, key, h)[0])
    assert loss(term, hyper) == pytest.approx(loss(term, hyper0), rel=1e-6)  # terminal: y = r
    assert abs(loss(trunc, hyper) - loss(trunc, hyper0)) > 1e-4  # truncated: y = r + gamma (...)


def test_alpha_loss_hand_value():
    got = SAC.alpha_loss(jnp.float32(0.5), jnp.array([-1.0, -3.0]), jnp.float32(-2.0))
    assert float(got) == pytest.approx(-0.5 * ((-1 - 2) + (-3 - 2)) / 2)  # -log_alpha mean(logp + H)


def test_update_polyak_target_and_counters(agent):
    state = agent.init(jax.random.key(0))
    hyper = SACHyper.create(tau=0.1)
    new, info = jax.jit(agent.update)(state, make_batch(jax.random.key(1), 0.0), jax.random.key(2), hyper)
    for t_new, c_new, t_old in zip(jax.tree.leaves(new.target_critic_params), jax.tree.leaves(new.critic_params),
                                   jax.tree.leaves(state.target_critic_params), strict=True):
        np.testing.assert_allclose(np.asarray(t_new), 0.1 * np.asarray(c_new) + 0.9 * np.asarray(t_old), atol=1e-6)
    assert int(new.updates) == 1 and all(np.isfinite(float(v)) for v in info.values())


def test_update_learns_a_fixed_batch_and_compiles_once(agent):
    state = agent.init(jax.random.key(0))
    batch = make_batch(jax.random.key(1), 1.0)  # terminal: the critics regress on the reward
    traces = []

    def counted(s, k, h):
        traces.append(1)
        return agent.update(s, batch, k, h)

    step = jax.jit(counted)
    hyper = SACHyper.create(gamma=0.99)
    first = None
    for i in range(150):
        state, info = step(state, jax.random.key(i), hyper)
        first = float(info["critic_loss"]) if first is None else first
    state, info = step(state, jax.random.key(999), SACHyper.create(gamma=0.9, tau=0.01, target_entropy=-1.0))
    assert float(info["critic_loss"]) < 0.2 * first
    assert len(traces) == 1


@pytest.mark.parametrize("field,bad,good", [
    ("gamma", [1.0, -0.1, 1.5, float("nan")], [0.0, 0.999]),  # [0, 1)
    ("tau", [0.0, 1.01, -0.5, float("nan")], [1.0, 1e-4]),  # (0, 1]
    ("lr", [0.0, -1e-3], [1e-9]),
    ("init_alpha", [0.0, -1.0], [1e-6]),
    ("grad_clip", [0.0, -1.0], [None, 10.0]),
    ("batch_size", [0, -1, 1.5, True], [1, 256]),
    ("hidden", [(), (16, 0), (8.5,)], [(4,), (256, 256)]),
])
def test_hyperparameter_bounds_are_config_s(field, bad, good):
    """check_hyper holds config's bounds, in its wording "sac.<field> <bound> (got <value>)"."""
    wording = {"gamma": "must lie in [0, 1)", "tau": "must lie in (0, 1]", "lr": "must be > 0",
               "init_alpha": "must be > 0", "grad_clip": "must be > 0 or null", "batch_size": "must be >= 1",
               "hidden": "must be a non-empty list of positive widths"}[field]
    for v in bad:
        with pytest.raises(ValueError) as err:
            check_hyper(**{field: v})
        shown = list(v) if field == "hidden" else v
        assert str(err.value) == f"sac.{field} {wording} (got {shown!r})"
    for v in good:
        check_hyper(**{field: v})
    with pytest.raises(ValueError, match="unknown SAC hyperparameter 'gama'"):
        check_hyper(gama=0.9)


def test_sac_and_its_hyperparameters_refuse_what_config_refuses():
    for kwargs in (dict(gamma=1.0), dict(tau=0.0), dict(gamma=1.5)):
        with pytest.raises(ValueError, match=f"^sac.{next(iter(kwargs))} must lie in"):
            SACHyper.create(**kwargs)
    for kwargs in (dict(lr=0.0), dict(init_alpha=0.0), dict(grad_clip=0.0), dict(hidden=())):
        with pytest.raises(ValueError, match=f"^sac.{next(iter(kwargs))} must"):
            SAC(OBS, ACT, **kwargs)
    SACHyper.create(gamma=0.0, tau=1.0)
    SAC(OBS, ACT, hidden=(4,), grad_clip=None)


def test_target_policy_option_is_polyak_averaged_and_drives_the_target():
    """Algorithm 1 line 20: with target_policy the target actor moves by tau toward the actor, and the
    critic's target draws a' from it (off by default: no target actor is stored)."""
    assert jax.eval_shape(SAC(OBS, ACT, hidden=(8,)).init, jax.random.key(0)).target_actor_params is None
    agent = SAC(OBS, ACT, hidden=(16, 16), lr=1e-2, target_policy=True)
    state = jax.jit(agent.init)(jax.random.key(0))  # jitted: one compilation, not one per eager op
    assert tree_equal(state.target_actor_params, state.actor_params)
    hyper = SACHyper.create(tau=0.25)
    batch = make_batch(jax.random.key(1), 0.0)
    new, _ = jax.jit(agent.update)(state, batch, jax.random.key(2), hyper)
    expect = jax.tree.map(lambda a, t: 0.25 * a + 0.75 * t, new.actor_params, state.target_actor_params)
    assert all(np.allclose(x, y, atol=1e-6) for x, y in zip(jax.tree.leaves(new.target_actor_params),
                                                             jax.tree.leaves(expect), strict=True))
    assert not tree_equal(new.target_actor_params, new.actor_params)
    # The target uses the target actor: swapping in the online actor changes the loss.
    swapped = new.replace(target_actor_params=new.actor_params)
    key = jax.random.key(3)

    @jax.jit
    def critic_loss(s):
        return agent.critic_loss(s.critic_params, s, batch, key, hyper)[0]

    def loss(s):
        return float(critic_loss(s))

    assert loss(new) != pytest.approx(loss(swapped), rel=1e-4)


def tree_equal(a, b) -> bool:
    return all(np.array_equal(np.asarray(x), np.asarray(y))
               for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True))


def test_each_seed_of_a_stacked_state_steps_with_its_own_learning_rate(agent):
    """with_lr on a state stacked over two seeds (sac.lr_per_seed): the same gradients, and Adam's first
    step moves every parameter by lr * g / (|g| + eps), so seed 0 moves 10x as far as seed 1."""
    state = jax.jit(jax.vmap(agent.init))(jnp.stack([jax.random.key(0)] * 2))
    state = jax.jit(SAC.with_lr)(state, jnp.array([1e-3, 1e-4]))
    np.testing.assert_allclose(np.asarray(SAC.lr(state)), [1e-3, 1e-4], rtol=1e-6)
    batch = make_batch(jax.random.key(1), 0.0)
    update = jax.jit(jax.vmap(agent.update, in_axes=(0, None, None, None)))
    new, _ = update(state, batch, jax.random.key(2), SACHyper.create())
    for before, after in ((state.critic_params, new.critic_params), (state.actor_params, new.actor_params)):
        delta = np.concatenate([np.abs(np.asarray(a - b)).reshape(2, -1) for a, b in
                                zip(jax.tree.leaves(after), jax.tree.leaves(before), strict=True)], axis=1)
        moved = delta[1] > 1e-6  # skip entries whose gradient is near Adam's eps
        assert moved.sum() > 100
        np.testing.assert_allclose(delta[0][moved] / delta[1][moved], 10.0, rtol=2e-3)
    assert float(SAC.lr(agent.init(jax.random.key(0)))) == pytest.approx(1e-2)  # the agent's own lr otherwise
