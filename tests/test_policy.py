"""The shipped policy: small, says how it was made, loads without training and beats an untrained actor
on fixed seeds."""

import json

import jax
import numpy as np

from jaxpursuit import metrics
from jaxpursuit.runs import loading, policy_dir
from tests.conftest import run_at_defaults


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


# The record was made on another machine. Across CPUs float32 rounding differs (vector widths, FMA
# contraction), and a rollout of up to 500 steps is chaotic, so an event (a crash, a capture, the sign of
# Delta I1 at a step) can move by a step in a few episodes: on an AMD EPYC one episode of the 100 ended one
# step earlier (mean_length 174.42 against 174.43; time ratio 2e-5 and return 4e-3 off). Every outcome
# (P1, wins, draws, crashes, captures, standoffs) is counted exactly; the figures made of steps are held
# to five such steps over the 100 episodes, far less than a changed actor or env moves them.
STEP_TOL = {"mean_length": 0.05, "time_ratio": 5e-4, "mean_return": 0.05}


REPLAY = """
import json, sys
import jax
from jaxpursuit import metrics
from jaxpursuit.runs import loading
loaded = loading.load_actor("shipped")
run = jax.jit(loaded.setup.evaluator(int(sys.argv[1])))
per_episode = run(loaded.actor, loaded.opponent, loaded.env_params, jax.random.key(loaded.config.eval.seed))
print(json.dumps(metrics.summarise_seeds(per_episode)))
"""


def test_the_shipped_policy_still_plays_its_recorded_evaluation():
    """The actor as loaded now (its layers renamed since it was trained) gives the very stage VI record
    stored beside it: the same 100 episodes, the same outcomes, and the step figures within STEP_TOL. It
    runs in a process of its own at XLA's default optimisation level, as the record was made (the suite's
    level 0 rounds as a CPU without FMA would: the same outcomes, 42 steps of the 17,443 moved)."""
    info = json.loads((policy_dir.SHIPPED / "policy.json").read_text())
    recorded = info["stages"][-1]["eval"]
    n = recorded["episodes"]
    got = run_at_defaults(REPLAY, str(n), timeout=300)

    def same(path: str, want: float) -> bool:
        value, tol = metrics.figure(got, path), STEP_TOL.get(path.rsplit(".", 1)[-1])
        return abs(value - want) <= tol if tol is not None else round(value * n) == round(want * n)

    figures = {f"{side}.{k}": v for side, row in recorded.items() if isinstance(row, dict) for k, v in row.items()}
    figures.update({k: v for k, v in recorded.items() if not isinstance(v, dict) and k != "episodes"})
    # the record predates the clearance and the safety filter's intervention rate
    newer = {f"{car}.{k}" for car in "AB" for k in ("clearance.median", "clearance.p5", "intervention_rate")}
    assert got["episodes"] == n and set(figures) == set(metrics.RECORD_FIGURES) - newer
    assert [p for p, want in figures.items() if not same(p, want)] == []
