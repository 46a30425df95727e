"""CrossQ: the critics' one joint pass over (s, a) and (s', a'), no target networks, the policy delay,
and `agent=crossq` through the training loop (one compilation) and the config's refusals."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpursuit import config
from jaxpursuit.agents.crossq import CrossQ
from jaxpursuit.agents.sac import SACHyper
from jaxpursuit.jobs import host_loop
from tests.test_train import LEARNING_STARTS, TINY, final_state

OBS, ACT, B = 5, 2, 32


@pytest.fixture(scope="module")
def agent():
    return CrossQ(OBS, ACT, hidden=(16, 16), lr=1e-2, policy_delay=3, renorm={"warmup": 0, "momentum": 0.9})


def make_batch(key, terminated=0.0):
    k = jax.random.split(key, 4)
    return {"obs": jax.random.normal(k[0], (B, OBS)), "action": jax.random.uniform(k[1], (B, ACT), minval=-1),
            "reward": jax.random.normal(k[2], (B,)), "next_obs": 3.0 + jax.random.normal(k[3], (B, OBS)),
            "terminated": jnp.full((B,), terminated, jnp.float32)}


def test_no_target_networks(agent):
    state = agent.init(jax.random.key(0))
    assert state.target_critic_params is None and state.target_actor_params is None
    assert set(state.critic_params) == {"params", "batch_stats"}


def test_the_critic_sees_both_batches_in_one_pass():
    # in warm-up (plain batch norm): once r and d apply, a batch whose statistics lie within their clips is
    # normalised as the running statistics would, and the joint batch would make no difference to see
    agent = CrossQ(OBS, ACT, hidden=(16, 16), renorm={"warmup": 100, "momentum": 0.9})
    state, batch = agent.init(jax.random.key(0)), make_batch(jax.random.key(1))
    hyper = SACHyper.create(gamma=0.0)
    loss, (_, stats) = agent.critic_loss(state.critic_params["params"], state, batch, jax.random.key(2), hyper)
    # the input layer's statistics moved toward the mean of the 2B stacked observations (s next to s')
    both = np.concatenate([np.asarray(batch["obs"]), np.asarray(batch["next_obs"])])
    np.testing.assert_allclose(np.asarray(stats["critics"]["input_norm"]["mean"])[:, :OBS],
                               np.broadcast_to(0.1 * both.mean(axis=0), (2, OBS)), rtol=1e-5, atol=1e-6)
    # with gamma = 0 the loss regresses Q(s, a), normalised by that joint batch's statistics, on r
    n_a = agent.sample_action(state.actor_params, batch["next_obs"], jax.random.key(2))[0]  # the loss's a'
    q_joint = agent.critic.apply(state.critic_params, jnp.concatenate([batch["obs"], batch["next_obs"]]),
                                 jnp.concatenate([batch["action"], n_a]), train=True, mutable=["batch_stats"])[0]
    q_alone = agent.critic.apply(state.critic_params, batch["obs"], batch["action"], train=True,
                                 mutable=["batch_stats"])[0]
    q = np.asarray(q_joint)[:, :B]
    reward = np.asarray(batch["reward"])
    assert float(loss) == pytest.approx(0.5 * np.sum(np.mean((q - reward) ** 2, axis=1)), rel=1e-5)
    # and those statistics matter: (s, a) normalised alone gives other values
    assert np.max(np.abs(q - np.asarray(q_alone))) > 0.2 * np.std(np.asarray(q_alone))


def test_termination_stops_bootstrapping(agent):
    state, key = agent.init(jax.random.key(0)), jax.random.key(3)

    def loss(b, gamma):
        return float(agent.critic_loss(state.critic_params["params"], state, b, key, SACHyper.create(gamma=gamma))[0])

    term, trunc = make_batch(jax.random.key(1), 1.0), make_batch(jax.random.key(1), 0.0)
    assert loss(term, 0.9) == pytest.approx(loss(term, 0.0), rel=1e-6)
    assert abs(loss(trunc, 0.9) - loss(trunc, 0.0)) > 1e-4


def test_actor_and_temperature_step_every_policy_delay_updates(agent):
    state, hyper = agent.init(jax.random.key(0)), SACHyper.create()
    update = jax.jit(agent.update)
    changed = []
    for i in range(6):
        new, info = update(state, make_batch(jax.random.key(10 + i)), jax.random.key(20 + i), hyper)
        actor = any(not np.array_equal(a, b) for a, b in zip(jax.tree.leaves(new.actor_params),
                                                               jax.tree.leaves(state.actor_params), strict=True))
        critic = any(not np.array_equal(a, b) for a, b in zip(jax.tree.leaves(new.critic_params["params"]),
                                                                jax.tree.leaves(state.critic_params["params"]),
                                                                strict=True))
        changed.append((actor, bool(new.log_alpha != state.log_alpha), critic))
        assert all(np.isfinite(float(v)) for v in info.values())
        state = new
    assert changed == [(i % 3 == 0, i % 3 == 0, True) for i in range(6)]
    assert int(state.updates) == 6
    assert int(state.critic_params["batch_stats"]["critics"]["input_norm"]["steps"][0]) == 6


def test_a_fixed_batch_is_learnt(agent):
    state, batch, hyper = agent.init(jax.random.key(0)), make_batch(jax.random.key(1), 1.0), SACHyper.create()
    update = jax.jit(agent.update)
    first = None
    for i in range(150):
        state, info = update(state, batch, jax.random.key(i), hyper)
        first = float(info["critic_loss"]) if first is None else first
    assert float(info["critic_loss"]) < 0.2 * first  # terminal transitions: Q regresses on r


def test_agent_crossq_trains_through_the_loop_compiles_once_and_restores(fresh_programs, tmp_path):
    cfg = config.load([*TINY, f"run.dir={tmp_path}", "run.name=cq", "agent=crossq", "crossq.warmup=4"])
    summary = host_loop.run(cfg, progress=False)
    assert summary["complete"] and summary["compilations"]["train_chunk"] == 1
    assert summary["updates"] == 128 // 4 - LEARNING_STARTS // 4 + 1
    assert "agent: crossq" in (tmp_path / "cq" / "config.yaml").read_text()
    runner, _ = final_state(cfg, tmp_path / "cq")  # the checkpoint holds the critics' statistics
    steps = runner.agent.critic_params["batch_stats"]["critics"]["input_norm"]["steps"]
    assert np.all(np.asarray(steps) == summary["updates"]) and runner.agent.target_critic_params is None


def test_unknown_agent_is_refused_naming_the_key():
    with pytest.raises(config.ConfigError, match=r"^agent is not a known agent; known: sac, crossq \(got 'td3'\)"):
        config.load(["agent=td3"])
