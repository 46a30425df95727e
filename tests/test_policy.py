"""The shipped policy: small, says how it was made, loads without training and beats an untrained actor
on fixed seeds."""

import json

import jax

from jaxpursuit import config, evaluate, policy, train


def test_shipped_policy_is_small_and_documented():
    files = {p.name: p.stat().st_size for p in policy.SHIPPED.iterdir()}
    assert {"config.yaml", "policy.msgpack", "policy.json"} <= set(files)
    assert sum(files.values()) < 3_000_000
    info = json.loads((policy.SHIPPED / "policy.json").read_text())
    assert "python -m jaxpursuit.train stage=all" in info["command"]
    assert [s["name"] for s in info["stages"]] == ["I", "II", "III", "IV", "V", "VI"]


def test_shipped_policy_beats_an_untrained_actor():
    cfg = config.load([], base=config.OmegaConf.load(policy.SHIPPED / "config.yaml"))
    setup, _, actor, opponent, _ = train.load_actor(cfg, policy.SHIPPED)
    untrained = jax.tree.map(lambda x: x[None], setup.agent.init(jax.random.key(0)).actor_params)
    scene = {s.name: s for s in setup.stages}["II"].eval_params  # random B among stage II's obstacles
    run = jax.jit(setup.make_evaluator(20))
    key = jax.random.key(2024)
    trained, fresh = (evaluate.summarise_seeds(run(a, opponent, scene, key)) for a in (actor, untrained))
    assert trained["A"]["episode_ratio"] >= 0.8 and trained["A"]["episode_ratio"] > fresh["A"]["episode_ratio"] + 0.3
    assert trained["A"]["time_ratio"] > fresh["A"]["time_ratio"] + 0.3
    assert trained["A"]["collision_rate"] <= 0.15
