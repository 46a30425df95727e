"""The curriculum end to end: a tiny stage=all trains I -> VI with one compilation, hands A's actor to B
unchanged at each self-play stage, and reports one record per stage."""

import jax
import numpy as np

from jaxpursuit import config, train
from jaxpursuit.checkpoint import Checkpointer

TINY_ALL = ["stage=all", "env.max_obstacles=17", "env.max_steps=20", "train.num_envs=4", "train.iters_per_chunk=8",
            "curriculum.stage_env_steps=32", "train.learning_starts=16", "train.buffer_size=256",
            "train.checkpoint_every=100", "train.keep_checkpoints=10", "sac.batch_size=16", "sac.hidden=[16,16]",
            "eval.episodes=4"]


def test_tiny_stage_all_compiles_once_and_hands_a_to_b(tmp_path):
    cfg = config.load([*TINY_ALL, f"run.dir={tmp_path}", "run.name=all"])
    summary = train.run(cfg, progress=False)
    assert summary["compilations"] == 1 and summary["complete"]
    assert [s["name"] for s in summary["stages"]] == ["I", "II", "III", "IV", "V", "VI"]
    assert [s["env_steps"] for s in summary["stages"]] == [32, 64, 96, 128, 160, 192]
    setup = train.Setup.create(cfg)
    init, _ = setup.make_train()
    ckpt = Checkpointer(tmp_path / "all" / "checkpoints")
    assert ckpt.latest_step() == 6  # one chunk per stage, each stage's end checkpointed

    def at(chunk):
        runner, opponent, meta = train._restore(setup, init, ckpt, chunk)
        return runner.agent.actor_params, opponent

    template = setup.stages[0].env_params.opponent_params
    for chunk in (1, 2, 3, 4):  # I-IV: B is scripted or random; the opponent slot holds the template
        assert tree_equal(at(chunk)[1], template)
    # V's B is A as it was after IV, VI's is A after V: copied unchanged, and different from each other.
    assert tree_equal(at(5)[1], at(4)[0]) and tree_equal(at(6)[1], at(5)[0])
    assert not tree_equal(at(5)[1], at(6)[1])


def tree_equal(a, b) -> bool:
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    return len(la) == len(lb) and all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(la, lb, strict=True))
