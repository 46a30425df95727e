"""The shipped policy: small, says how it was made, loads without training and beats an untrained actor
on fixed seeds."""

import json

import jax
import numpy as np

from jaxpursuit import metrics
from jaxpursuit.runs import loading, policy_dir


def test_shipped_policy_is_small_and_documented():
    files = {p.name: p.stat().st_size for p in policy_dir.SHIPPED.iterdir()}
    assert {"config.yaml", "policy.msgpack", "policy.json"} <= set(files)
    assert sum(files.values()) < 3_000_000
    info = json.loads((policy_dir.SHIPPED / "policy.json").read_text())
    assert "python -m jaxpursuit.train stage=all" in info["command"]
    assert [s["name"] for s in info["stages"]] == ["I", "II", "III", "IV", "V", "VI"]


def test_shipped_policy_beats_an_untrained_actor():
    loaded = loading.load_actor("shipped")
    setup, actor, opponent = loaded.setup, loaded.actor, loaded.opponent
    scene = {s.name: s for s in setup.stages}["II"].eval_params  # random B among stage II's obstacles
    run = jax.jit(setup.evaluator(20))
    key = jax.random.key(2024)
    trained = metrics.summarise_seeds(run(actor, opponent, scene, key))
    # untrained actors differ a lot from one init to the next (P1 0.3-0.7 here): against the mean of five
    fresh = [metrics.summarise_seeds(run(jax.tree.map(lambda x: x[None], setup.agent.init(jax.random.key(k))
                                                      .actor_params), opponent, scene, key))["A"] for k in range(5)]
    assert trained["A"]["episode_ratio"] >= 0.8
    assert trained["A"]["episode_ratio"] > np.mean([f["episode_ratio"] for f in fresh]) + 0.3
    assert trained["A"]["time_ratio"] > np.mean([f["time_ratio"] for f in fresh]) + 0.3
    assert trained["A"]["collision_rate"] <= 0.15


def test_the_shipped_policy_still_plays_its_recorded_evaluation():
    """The actor as loaded now (its layers renamed since it was trained) gives the very stage VI record
    stored beside it: the same 100 episodes, the same counts."""
    loaded = loading.load_actor("shipped")
    info = json.loads((policy_dir.SHIPPED / "policy.json").read_text())
    recorded = info["stages"][-1]["eval"]
    cfg = loaded.setup.cfg
    run = jax.jit(loaded.setup.evaluator(recorded["episodes"]))
    got = metrics.summarise_seeds(run(loaded.actor, loaded.opponent, loaded.env_params, jax.random.key(cfg.eval.seed)))
    assert jax.tree.map(lambda a, b: abs(a - b) < 1e-6, got, recorded) == jax.tree.map(lambda _: True, recorded)
