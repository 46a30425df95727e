"""Runs that survive being killed and give the same numbers twice: SIGKILL at random points and
resume, SIGINT/SIGTERM saving at the next chunk boundary, bit-for-bit reproducibility, and the
NaN/inf watchdog stopping a poisoned run.

The run under test is the training CLI in a subprocess (the real `python -m jaxpursuit.train`), on a
tiny config that checkpoints every third chunk; its reference is the same config run once, uninterrupted,
in this process. The subprocesses share the session's XLA cache (conftest), so they do not compile."""

import json
import os
import random
import signal
import subprocess
import sys
import time

import jax.numpy as jnp
import numpy as np
import pytest

from jaxpursuit import config, train
from jaxpursuit.experiment.setup import Setup
from jaxpursuit.jobs import host_loop
from jaxpursuit.runs.checkpoint import Checkpointer
from tests.conftest import TINY_SHAPE, checkpoint_leaves
from tests.test_train import TINY, metric_lines, tiny  # every line parsed: a torn line fails there

CHUNKS, EVERY = 16, 4
RUN = [*TINY_SHAPE, "curriculum.stages.I.n_obstacles=[1,2]", f"train.total_env_steps={4 * 8 * CHUNKS}",
       f"train.checkpoint_every={EVERY}",
       # a league stage whose pool uses 2 of its slots and takes a snapshot every 2 chunks: its counters,
       # weights and snapshots change in every chunk, and slots are replaced, so a resume must restore all
       "curriculum.stages.I.league=true", "league.snapshots=2", "league.snapshot_every=64"]


def args(root, name, *extra):
    return [*RUN, f"run.dir={root}", f"run.name={name}", *extra]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The run uninterrupted, in this process: (summary, metrics lines, final runner state)."""
    root = tmp_path_factory.mktemp("ref")
    summary = host_loop.run(config.load(args(root, "ref")), progress=False)
    return summary, metric_lines(root / "ref"), final_leaves(root, "ref")


def latest(run_dir):
    ckpt = Checkpointer(run_dir / "checkpoints")
    try:
        return ckpt.latest_step()
    finally:
        ckpt.close()


def final_leaves(root, name):
    meta, leaves = checkpoint_leaves(config.load(args(root, name)), root / name)
    return meta["chunk"], leaves


def assert_same_run(summary, run_dir, root, name, reference):
    ref_summary, ref_lines, (ref_chunk, ref_leaves) = reference
    assert summary["stages"] == ref_summary["stages"]
    assert metric_lines(run_dir) == ref_lines
    chunk, leaves = final_leaves(root, name)
    assert chunk == ref_chunk == CHUNKS
    for a, b in zip(leaves, ref_leaves, strict=True):
        np.testing.assert_array_equal(a, b)


def test_same_config_and_seed_give_identical_metrics_and_parameters(reference, tmp_path):
    """Bit for bit on one machine and install: every metric of every chunk, the networks, optimiser
    states, alpha, buffer, env states and RNG keys of the final checkpoint."""
    summary = host_loop.run(config.load(args(tmp_path, "again")), progress=False)
    assert_same_run(summary, tmp_path / "again", tmp_path, "again", reference)
    last = metric_lines(tmp_path / "again")[-1]  # the league was at work: both slots full, replaced since
    assert last["league_valid"][:2] == [1, 1] and not any(last["league_valid"][2:]) and sum(last["league_games"]) > 0
    assert abs(sum(last["league_weights"]) - 1.0) < 1e-5
    host_loop.run(config.load(args(tmp_path, "seed1", "seed=1", "train.total_env_steps=64")), progress=False)
    assert metric_lines(tmp_path / "seed1")[-1] != reference[1][1]  # the seed matters: the test can fail


def launch(root, name):
    return subprocess.Popen([sys.executable, "-m", "jaxpursuit.train", *args(root, name, "resume=true")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ.copy())


def lines_now(run_dir):
    """Lines in the run's metrics.jsonl now; 0 while there is none (a run that starts with no checkpoint to
    resume from removes an earlier session's file, which may happen between a look and a read)."""
    try:
        return len((run_dir / "metrics.jsonl").read_text().splitlines())
    except FileNotFoundError:
        return 0


def test_killed_at_random_points_and_resumed_the_run_equals_an_uninterrupted_one(reference, tmp_path):
    """The CLI is stopped five times: SIGKILL while it starts up, then at random moments of training
    (mid-chunk, mid-checkpoint, mid-metrics-line) by SIGKILL, SIGINT, SIGKILL and SIGTERM, each time
    restarted with resume=true. After a SIGKILL the latest checkpoint is complete (it restores) and
    metrics.jsonl holds whole lines, at most the chunks since that checkpoint more; after SIGINT or
    SIGTERM the process exits 0 saying how to resume, with a checkpoint of the last chunk it logged.
    The run finished by the last restart equals the uninterrupted one bit for bit."""
    rng = random.Random(8)
    run_dir = tmp_path / "killed"
    plan = [(signal.SIGKILL, None), (signal.SIGKILL, 3), (signal.SIGINT, 2), (signal.SIGKILL, 3),
            (signal.SIGTERM, 2)]
    graceful = []  # the chunks the signalled runs saved
    for sig, progress in plan:
        start = lines_now(run_dir)
        proc = launch(tmp_path, "killed")
        deadline = time.monotonic() + 180  # a hang, not a speed: a loaded 2-core machine takes its time
        if progress is None:  # while it imports, builds and compiles
            time.sleep(rng.uniform(0.5, 3.0))
        else:
            target = start + rng.randint(1, progress)
            if sig != signal.SIGKILL:  # just after a chunk that no checkpoint follows: the signal's own save
                target += (1 - target) % EVERY  # (most of a run's time goes on saves, where a signal is
                #                                 answered by the save already under way)
            while lines_now(run_dir) < target and proc.poll() is None:
                assert time.monotonic() < deadline, "no progress"
                time.sleep(0.002)
            time.sleep(rng.uniform(0.0, 0.1 if sig == signal.SIGKILL else 0.01))
        assert proc.poll() is None, f"the run ended before {sig.name}: {proc.communicate()[1][-2000:]}"
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        logged = [r["chunk"] for r in metric_lines(run_dir)] if (run_dir / "metrics.jsonl").exists() else []
        assert logged == list(range(1, len(logged) + 1))  # whole lines, each chunk once
        saved = latest(run_dir) if (run_dir / "checkpoints").exists() else None
        if sig == signal.SIGKILL:
            assert proc.returncode == -signal.SIGKILL
            assert saved is None or 0 <= len(logged) - saved <= EVERY, (saved, logged)
        else:
            assert proc.returncode == 0, err[-2000:]
            assert f"{sig.name}: stopped after chunk {saved}" in err and "resume=true" in err, err[-2000:]
            assert saved == len(logged) and saved < CHUNKS
            graceful.append(saved)
        if saved is not None:
            final_leaves(tmp_path, "killed")  # the latest checkpoint restores
    assert any(c % EVERY for c in graceful), graceful  # at least one save that only the signal made
    proc = launch(tmp_path, "killed")
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err[-2000:]
    summary = json.loads(out.splitlines()[-1])
    assert summary["complete"] and summary["chunks"] == CHUNKS and summary["interrupted"] is None
    assert_same_run(json.loads((run_dir / "summary.json").read_text()), run_dir, tmp_path, "killed", reference)


def test_a_non_finite_loss_stops_the_run_naming_the_chunk_and_keeps_the_last_good_checkpoint(tmp_path, monkeypatch):
    """A poisoned discount (NaN, which validation would refuse, slipped into the stage's traced values)
    turns the critic's target NaN at the first update (chunk 3): the run stops there with Diverged
    naming the chunk and the quantities, the chunk-2 checkpoint stays the latest, and the CLI exits
    with a one-line message."""
    create = Setup.create

    def poisoned(cfg):
        setup = create(cfg)
        for stage in setup.stages:
            stage.hyper = stage.hyper.replace(gamma=jnp.float32(jnp.nan))
        return setup

    monkeypatch.setattr(Setup, "create", staticmethod(poisoned))
    cfg = tiny(tmp_path, "run.name=nan", "train.learning_starts=68")  # the first update comes in chunk 3
    expected = (r"chunk 3 \(stage I\): .*critic_loss.*agent state \(networks, targets, optimisers\) "
                r"\(\d+ non-finite.*chunk 2, is intact")
    with pytest.raises(host_loop.Diverged, match=expected):
        host_loop.run(cfg, progress=False)
    ckpt = Checkpointer(tmp_path / "nan" / "checkpoints")
    assert ckpt.latest_step() == 2
    ckpt.close()
    lines = metric_lines(tmp_path / "nan")
    assert [r["chunk"] for r in lines] == [1, 2, 3] and lines[1]["nonfinite_params"] == 0
    assert lines[2]["nonfinite_params"] > 0
    with pytest.raises(SystemExit, match="^diverged: chunk 3"):
        train.main([*TINY, f"run.dir={tmp_path}", "run.name=nan2", "train.learning_starts=68"])
