"""A figure over seeds: the bootstrap interval, the worst seed and the rule for a met target."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxpursuit.report import __main__ as report_cli
from jaxpursuit.report import intervals, paper_table, seed_summary

rates = st.lists(st.integers(0, 100).map(lambda k: k / 100), min_size=2, max_size=8)


@settings(deadline=None)  # the first call imports scipy
@given(rates)
def test_the_interval_holds_the_mean_within_the_seeds_range_and_repeats(values):
    low, high = intervals.interval(values)
    mean = float(np.mean(values))
    assert min(values) - 1e-12 <= low <= mean + 1e-12 <= high + 2e-12 and high <= max(values) + 1e-12
    assert intervals.interval(values) == (low, high)  # seeded: the same values, the same interval


def test_a_wider_level_gives_a_wider_interval_and_equal_seeds_a_point():
    values = [0.81, 0.85, 0.88, 0.79, 0.9]
    lo90, hi90 = intervals.interval(values, 0.9)
    lo99, hi99 = intervals.interval(values, 0.99)
    assert lo99 <= lo90 < hi90 <= hi99 and (lo90, hi90) != (lo99, hi99)
    assert intervals.interval([0.5, 0.5, 0.5]) == (0.5, 0.5)
    s = intervals.summary([0.85, 0.88, 0.81])
    assert (s["min"], s["max"], s["per_seed"]) == (0.81, 0.88, [0.85, 0.88, 0.81])
    assert s["mean"] == pytest.approx(0.8466667, abs=1e-6) and s["sd"] == pytest.approx(0.0351188, abs=1e-6)


@pytest.mark.parametrize(("seeds", "target", "met"), [
    ([0.85, 0.88, 0.81], {"min": 0.85}, False),  # the mean 84.7% is short
    ([0.90, 0.88, 0.81], {"min": 0.85}, True),  # the mean is over, the worst seed within 5 points
    ([0.90, 0.90, 0.79], {"min": 0.85}, False),  # the mean is over, one seed 6 points short
    ([0.90, 0.90, 0.80], {"min": 0.85}, True),  # exactly at the margin
    ([0.04, 0.05, 0.06], {"max": 0.05}, True),
    ([0.01, 0.02, 0.11], {"max": 0.05}, False),  # the worst seed crashes in 11%
    ([0.84], {"min": 0.85}, False), ([0.85], {"min": 0.85}, True),  # one seed: its own value
])
def test_the_rule_for_a_met_target(seeds, target, met):
    assert intervals.met(seeds, target) is met
    assert intervals.worst(seeds, target) == (min(seeds) if "min" in target else max(seeds))


def test_a_several_seed_stage_record_is_judged_by_the_rule_and_names_its_worst_seed():
    per_seed = [{"A": {"episode_ratio": p}} for p in (0.9, 0.9, 0.79)]
    stage = {"eval": {"A": {"episode_ratio": 0.8633}, "per_seed": per_seed}}
    target = {"field": "eval.A.episode_ratio", "min": 0.85}
    assert not paper_table.met(target, stage, {})  # the mean alone would meet it
    assert paper_table.target_text(target, stage) == "P1 ≥ 85% (worst seed 79%)"
    assert paper_table.met(target, {"eval": {"A": {"episode_ratio": 0.8633}}}, {})  # one run: its value


@pytest.mark.parametrize("level", [0.0, 1.0, -0.5, 1.5])
def test_a_level_outside_zero_one_is_refused(level):
    with pytest.raises(ValueError, match=r"^level: an interval's level must lie in \(0, 1\)"):
        intervals.interval([0.1, 0.2], level)


def test_fewer_than_two_seeds_are_refused():
    with pytest.raises(ValueError, match="^seeds: an interval needs at least 2 seeds, got 1"):
        intervals.interval([0.5])


def summary_of(k: int, p1: list[float]) -> dict:
    rec = {"episodes": 4, "A": {"episode_ratio": 0.0}, "B": {"episode_ratio": 0.0}}
    records = [{**rec, "A": {"episode_ratio": v}} for v in p1]
    one = records[0] if k == 1 else {**rec, "seeds": k, "per_seed": records}
    return {"seeds": k, "stages": [{"name": "I", "env_steps": 8, "eval": one}], "wall_time_s": 1.0,
            "compilations": {}}


def test_a_seeds_k_run_counts_as_k_seeds_and_one_run_of_one_seed_is_refused(tmp_path, capsys):
    runs = []
    for name, k, p1 in (("three", 3, [0.5, 0.75, 1.0]), ("one", 1, [0.25])):
        runs.append(tmp_path / name)
        runs[-1].mkdir()
        (runs[-1] / "summary.json").write_text(json.dumps(summary_of(k, p1)))
    result = seed_summary.combine_runs(tmp_path / "out", runs)
    figure = result["stages"][0]["eval"]["A"]["episode_ratio"]
    assert result["seeds"] == 4 and figure["per_seed"] == [0.5, 0.75, 1.0, 0.25] and figure["mean"] == 0.625
    with pytest.raises(SystemExit, match="^error: seeds: an interval needs at least 2 seeds, got 1"):
        report_cli.main(["seeds", str(tmp_path / "out1"), str(runs[1])])
    with pytest.raises(SystemExit, match=r"^error: level: an interval's level must lie in \(0, 1\), got 2.0"):
        report_cli.main(["seeds", str(tmp_path / "out2"), *map(str, runs), "level=2"])
