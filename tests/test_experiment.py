"""The experiment layer: XLA's own compile events counted per program (a recompile shows), loading a
config asks nothing of the machine, and `check_resources` refuses what the machine cannot give."""

import jax
import jax.numpy as jnp
import pytest

from jaxpursuit import config
from jaxpursuit.experiment import resources
from jaxpursuit.experiment.compile_counter import CompileCounter, named
from jaxpursuit.experiment.setup import Setup
from jaxpursuit.jobs import host_loop

TINY_TWO = ["stage=I..II", "env.max_obstacles=17", "env.max_steps=20", "train.num_envs=4", "train.iters_per_chunk=8",
            "curriculum.stage_env_steps=32", "train.learning_starts=16", "train.buffer_size=256",
            "train.checkpoint_every=100", "sac.batch_size=16", "sac.hidden=[16,16]", "eval.episodes=4"]


def test_the_counter_counts_each_programs_compilations_from_xla():
    f = jax.jit(named(lambda x: x * 2, "probe_program"))
    with CompileCounter(("probe_program",)) as counter:
        f(jnp.ones(3))
        f(jnp.ones(3))  # cached: no compilation
        f(jnp.ones(4))  # a new shape: XLA compiles again
        jax.jit(lambda x: x + 1)(jnp.ones(2))  # another program: not this name's
    assert counter.counts == {"probe_program": 2}
    assert counter.seconds["probe_program"] > 0
    with CompileCounter(("probe_program",), others=True) as all_of_them:
        jax.jit(named(lambda x: x - 1, "another_one"))(jnp.ones(5))
    assert all_of_them.counts["another_one"] == 1


def test_the_counter_counts_only_its_own_threads_compilations():
    import threading

    f = jax.jit(named(lambda x: x * 3, "probe_threaded"))
    with CompileCounter(("probe_threaded",)) as counter:
        worker = threading.Thread(target=lambda: f(jnp.ones(6)))  # another thread's compile (a notebook's, say)
        worker.start()
        worker.join()
        f(jnp.ones(7))
    assert counter.counts == {"probe_threaded": 1}


def test_a_stage_that_recompiles_the_chunk_shows_in_the_summary(fresh_programs, tmp_path, monkeypatch):
    """The count is XLA's: a stage whose values change a shape or dtype (here stage II's discount as a
    float16, which validation would never give) compiles the chunk again, and the summary says 2, while
    the programs it does not touch still compile once. (That an unchanged multi-stage run compiles its
    chunk once is tests/test_curriculum.py's stage=all test.)"""
    create = Setup.create

    def retyped(cfg):
        setup = create(cfg)
        setup.stages[1].hyper = setup.stages[1].hyper.replace(gamma=jnp.float16(0.99))
        return setup

    monkeypatch.setattr(Setup, "create", staticmethod(retyped))
    summary = host_loop.run(config.load([*TINY_TWO, f"run.dir={tmp_path}", "run.name=retyped"]), progress=False)
    assert summary["compilations"]["train_chunk"] == 2 and summary["complete"]
    assert summary["compilations"]["runner_init"] == 1
    assert summary["compilations"]["evaluate_policy"] == 1  # both stages' evaluations share it


def test_loading_a_config_asks_nothing_of_the_machine(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("a config load joined a cluster")

    monkeypatch.setattr(jax.distributed, "initialize", refuse)
    # a run trained on 4 devices over 2 processes loads (for evaluation or export) on this one device
    cfg = config.load(["train.devices=4", "dist.num_processes=2", "dist.coordinator=10.0.0.1:1234",
                       "dist.process_id=1", "train.num_envs=6"])
    assert cfg.train.devices == 4
    Setup.create(cfg).evaluator(2)  # and its setup builds without asking either
    with pytest.raises(AssertionError, match="joined a cluster"):
        resources.check_resources(cfg)  # training it would


def test_a_refused_run_opens_nothing(tmp_path):
    cfg = config.load([f"run.dir={tmp_path}", "run.name=big", "train.buffer_size=2000000000"])
    with pytest.raises(config.ConfigError, match="train.buffer_size"):
        host_loop.run(cfg, progress=False)
    assert not (tmp_path / "big").exists()


def test_loading_a_run_without_checkpoints_says_so_and_creates_nothing(tmp_path):
    from jaxpursuit.runs import loading

    run = tmp_path / "fresh"
    run.mkdir()
    (run / "config.yaml").write_text(config.to_yaml(config.load(["train.num_envs=4", "train.buffer_size=64",
                                                                 "sac.batch_size=8"])))
    with pytest.raises(config.ConfigError, match="has no checkpoint yet"):
        loading.load_actor(run)
    assert sorted(p.name for p in run.iterdir()) == ["config.yaml"]


def test_check_resources_refuses_what_the_machine_cannot_give():
    with pytest.raises(config.ConfigError, match="train.devices"):
        resources.check_resources(config.load([f"train.devices={jax.device_count() + 1}"]))
    with pytest.raises(config.ConfigError, match="train.buffer_size.*GiB of replay buffer"):
        resources.check_resources(config.load(["train.buffer_size=2000000000"]))
    resources.check_resources(config.load([]))  # the defaults fit


def _sweep_run(tmp_path, name, gammas, updates):
    from tests.test_train import TINY

    cfg = config.load([*TINY, f"run.dir={tmp_path}", f"run.name={name}", "seeds=2",
                       f"sweep.sac.gamma=[{gammas[0]},{gammas[1]}]", f"sweep.train.updates_per_iter=[{updates[0]},"
                       f"{updates[1]}]"])
    return cfg, host_loop.run(cfg, stop_after_chunks=2, progress=False)  # updates from chunk 2 on; its checkpoint


def test_a_sweep_gives_each_seed_its_own_value_bit_for_bit(fresh_programs, tmp_path):
    """seeds=2 with sweep values (gamma, updates per iteration) of 0.9, 1 for seed 0 and 0.99, 2 for seed 1:
    each seed's whole runner equals, bit for bit, the same seed of a program whose seeds all have its values."""
    import numpy as np

    from tests.conftest import checkpoint_leaves
    from tests.test_train import final_state

    cfg, summary = _sweep_run(tmp_path, "mixed", (0.9, 0.99), (1, 2))
    assert summary["compilations"]["train_chunk"] == 1
    assert summary["sweep"] == {"sac.gamma": [0.9, 0.99], "train.updates_per_iter": [1, 2]}
    meta, mixed = checkpoint_leaves(cfg, tmp_path / "mixed")
    assert meta["chunk"] == 2
    for seed, values in ((0, ((0.9, 0.9), (1, 1))), (1, ((0.99, 0.99), (2, 2)))):
        cfg_same, _ = _sweep_run(tmp_path, f"same{seed}", *values)
        _, same = checkpoint_leaves(cfg_same, tmp_path / f"same{seed}")
        assert len(same) == len(mixed)
        for a, b in zip(mixed, same, strict=True):
            np.testing.assert_array_equal(a[seed], b[seed])
    # and the values did act: seed 1 took two updates per iteration where seed 0 took one
    runner, _ = final_state(cfg, tmp_path / "mixed")
    from tests.test_train import LEARNING_STARTS

    first = LEARNING_STARTS // 4  # the iteration (of 4 envs) whose env steps reach learning_starts
    assert np.asarray(runner.agent.updates).tolist() == [2 * 8 - first + 1, 2 * (2 * 8 - first + 1)]


@pytest.mark.parametrize("override,match", [
    ("sweep.sac.hidden=[[8],[16]]", r"^sweep\.sac\.hidden cannot differ between the seeds of one program"),
    ("sweep.train.num_envs=[4,8]", r"^sweep\.train\.num_envs cannot differ"),
    ("sweep.env.k1=[1.0,2.0]", r"^sweep\.env\.k1 cannot differ"),
    ("sweep.sac.gamma=[0.9]", r"^sweep\.sac\.gamma must be a list of seeds=2 values"),
    ("sweep.sac.gamma=[0.9,1.0]", r"^sweep\.sac\.gamma: sac\.gamma must lie in \[0, 1\)"),
    ("sweep.train.updates_per_iter=[1,0]", r"^sweep\.train\.updates_per_iter must hold whole numbers >= 1"),
])
def test_a_bad_sweep_is_refused_naming_the_key(override, match):
    with pytest.raises(config.ConfigError, match=match):
        config.load(["seeds=2", override])


def test_a_run_trained_through_the_filter_is_evaluated_raw():
    """env.shield filters A in training; the stages' evaluations play A's raw policy (evaluate shield=true
    adds the filtered one beside it), and B's filter stays as configured."""
    setup = Setup.create(config.load([*TINY_TWO, "env.shield=true", "env.shield_b=true", "env.shield_penalty=1.0"]))
    for stage in setup.stages:
        assert float(stage.env_params.shield) == 1.0 and float(stage.env_params.shield_penalty) == 1.0
        assert float(stage.eval_params.shield) == 0.0 and float(stage.eval_params.shield_b) == 1.0
