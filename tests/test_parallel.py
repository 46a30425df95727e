"""Data parallel training (jaxpursuit/experiment/parallel.py): over the devices of several processes joined by
jax.distributed (CPU, gloo; two devices per process), equal to the one-device run of the same config."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys

import jax
import pytest

from jaxpursuit import config
from jaxpursuit.experiment import resources
from jaxpursuit.jobs import host_loop
from tests.test_train import TINY, metric_lines

COMPARED = ("episodes", "collisions_A", "mean_return", "critic_loss", "actor_loss", "alpha", "q_mean")


@pytest.fixture(scope="module")
def one_device(tmp_path_factory):
    """The metric lines of the tiny run on one device (4 chunks, checkpoints at chunks 2 and 4)."""
    root = tmp_path_factory.mktemp("runs")
    host_loop.run(config.load([*TINY, f"run.dir={root}", "run.name=one"]), progress=False)
    return metric_lines(root / "one")


def assert_same_metrics(lines, reference):
    assert len(lines) == len(reference)  # one writer: another process's lines would double them
    for got, want in zip(lines, reference, strict=True):
        for k in COMPARED:
            assert got[k] == pytest.approx(want[k], rel=1e-4, abs=1e-5), (got["chunk"], k)


TWO_PROCESSES = """
import json, sys
from jaxpursuit import config
from jaxpursuit.experiment import parallel, resources
from jaxpursuit.jobs import host_loop
tiny, run_dir, port, pid = json.loads(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4]
args = [*tiny, "run.dir=" + run_dir, "run.name=mh", "train.devices=auto", "dist.coordinator=127.0.0.1:" + port,
        "dist.num_processes=2", "dist.process_id=" + pid]
try:  # the machine's devices are asked when training starts, not when a config loads
    resources.check_resources(config.load([*args, "train.num_envs=6"], join=parallel.initialize))
except config.ConfigError as e:
    print(e)
# as if killed after 3 (saved at 2)
host_loop.run(config.load(args, join=parallel.initialize), stop_after_chunks=3, progress=False)
print(json.dumps(host_loop.run(config.load([*args, "resume=true"], join=parallel.initialize), progress=False)))
"""


def test_two_processes_of_two_devices_train_and_resume_as_one_device_does(one_device, tmp_path):
    """Two processes of two (forced host) devices each, joined by jax.distributed.initialize (dist.*):
    train.devices=auto makes one mesh over all four, each device steps one of the 4 envs and takes a
    quarter of each SAC batch (XLA all-reduces the gradients, within and across the processes); killed
    after chunk 3 and resumed from the chunk-2 checkpoint (restored onto the mesh), the run compiles
    once (its resume, in the same process, reuses the program) and its metrics equal the one-device
    run's to float rounding, written once."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = str(s.getsockname()[1])
    env = {**os.environ, "XLA_FLAGS": f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=2"}
    procs = [subprocess.Popen([sys.executable, "-c", TWO_PROCESSES, json.dumps(TINY), str(tmp_path), port, str(i)],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for i in (0, 1)]
    outs = [p.communicate(timeout=400) for p in procs]
    for p, (_, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err[-3000:]
    for out, _ in outs:
        assert out.startswith("train.num_envs must be a multiple of train.devices=4")
    summaries = [json.loads(out.strip().splitlines()[-1]) for out, _ in outs]
    for s in summaries:
        assert s["processes"] == 2 and s["devices"] == 4 and s["envs_per_device"] == 1 and s["complete"]
        # XLA's count: the resumed session, in the same process, runs the chunk that the first compiled
        assert s["sessions"] == 2 and s["compilations"]["train_chunk"] == 1
    assert summaries[0]["stages"] == summaries[1]["stages"]  # both evaluated the same actor
    assert_same_metrics(metric_lines(tmp_path / "mh"), one_device)


@pytest.mark.parametrize(("extra", "key"), [(["dist.num_processes=2", "dist.process_id=0"], "dist.coordinator"),
                                            (["dist.num_processes=2", "dist.coordinator=h:1"], "dist.process_id"),
                                            (["dist.num_processes=2", "dist.coordinator=h:1", "dist.process_id=2"],
                                             "dist.process_id"),
                                            (["dist.num_processes=0"], "dist.num_processes")])
def test_bad_dist_settings_are_refused_before_joining(extra, key):
    with pytest.raises(config.ConfigError, match=key):
        config.load([*TINY, *extra])


def test_more_devices_than_there_are_is_refused():
    too_many = config.load([*TINY, f"train.devices={jax.device_count() + 1}"])  # loads: no machine is asked
    with pytest.raises(config.ConfigError, match="train.devices"):
        resources.check_resources(too_many)
