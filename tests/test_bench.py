"""The benchmarks' entry points: every `python -m bench.<name>` parses its arguments (`--help`), and the
sweep `python -m bench --quick` crashed on (scaling's update curves over sac_throughput.update_case) runs
at a tiny size. The benchmarks themselves are measured by `python -m bench`, not here."""

import importlib

import pytest

from bench import scaling

WITH_ARGS = ("bench.__main__", "bench.determinism", "bench.env_throughput", "bench.league_cost", "bench.memory",
             "bench.peers", "bench.sac_throughput", "bench.scaling", "bench.seeds", "bench.time_to_target")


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
