"""The benchmarks' entry points: every `python -m bench.<name>` parses its arguments (`--help`), and the
sweep `python -m bench --quick` crashed on (scaling's update curves over sac_throughput.update_case) runs
at a tiny size. The benchmarks themselves are measured by `python -m bench`, not here."""

import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from bench import scaling, suite_cost

WITH_ARGS = ("bench.__main__", "bench.determinism", "bench.env_throughput", "bench.league_cost", "bench.memory",
             "bench.peers", "bench.sac_throughput", "bench.scaling", "bench.seeds", "bench.shield_breakdown",
             "bench.shield_cost", "bench.suite_cost", "bench.time_to_target", "bench.versus_commit")


@pytest.mark.parametrize("name", WITH_ARGS)
def test_every_benchmark_answers_help(name, capsys):
    module = importlib.import_module(name)
    with pytest.raises(SystemExit) as done:
        module.main(["--help"])
    assert done.value.code == 0 and "usage:" in capsys.readouterr().out


def test_b_avoidance_imports():
    assert callable(importlib.import_module("bench.b_avoidance").main)


def test_scalings_update_curves_run_at_a_tiny_size():
    curves = scaling.update_sweeps({"batch": (), "width": (8,)}, repeats=1)  # one point: one 8-wide update
    (point,) = curves["update_vs_width"]
    assert curves["update_vs_batch"] == [] and point["x"] == 8 and point["median"] > 0
    assert point["gflop_per_update"] > 0


A_TEST = """
import jax, jax.numpy as jnp

def test_compiles_one_program():
    assert float(jax.jit(lambda x: jnp.sin(x) * 3)(jnp.ones(())).block_until_ready()) > 2
"""


def test_suite_cost_records_each_tests_cpu_and_compile_time_and_sums_them(tmp_path):
    """The plugin under a real pytest (a subprocess, outside this suite's options): one line for the one
    test, with its CPU time and XLA's compile time; the summary adds lines up per file."""
    (tmp_path / "test_one.py").write_text(A_TEST)
    out = tmp_path / "cost.jsonl"
    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])}
    run = subprocess.run([sys.executable, "-m", "pytest", "-q", "-o", "addopts=", "-p", "no:cacheprovider",
                          "-p", "bench.suite_cost", f"--suite-cost={out}", "test_one.py"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    (line,) = [json.loads(s) for s in out.read_text().splitlines()]
    assert line["test"] == "test_one.py::test_compiles_one_program"
    assert line["cpu_self"] > 0 and line["backend_compile_duration"] > 0 and line["wall_s"] > 0
    lines = [line, {**line, "test": "test_one.py::again", "cpu_children": 2.0},
             {**line, "test": "test_two.py::x", "cpu_self": 100.0}]
    summary = suite_cost.summarise(lines, top=2)
    assert summary["total"]["tests"] == 3 and summary["total"]["cpu_children"] == pytest.approx(
        2.0 + 2 * line["cpu_children"])
    assert [f["file"] for f in summary["files"]] == ["test_two.py", "test_one.py"]
    assert [t["test"] for t in summary["tests"]] == ["test_two.py::x", "test_one.py::again"]
    with pytest.raises(SystemExit, match="does not exist"):
        suite_cost.main([str(tmp_path / "none.jsonl")])
