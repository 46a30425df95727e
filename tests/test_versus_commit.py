"""bench.versus_commit's reading of its runs: the alternation puts either commit first equally often, a
run's chunk time is the median of its metrics' `time_s`, and the ratios are head over base."""

import json

import pytest

from bench.versus_commit import order, ratios, read_run


def test_the_commits_alternate_so_each_goes_first_equally_often():
    assert order(1) == ["base", "head"]
    assert order(4) == ["base", "head", "head", "base", "base", "head", "head", "base"]
    assert order(3).count("base") == order(3).count("head") == 3


def test_a_run_is_read_from_its_summary_and_metrics_and_the_ratio_is_head_over_base(tmp_path):
    (tmp_path / "summary.json").write_text(json.dumps({"wall_time_s": 50.0, "compile_s": 20.0, "env_steps": 8,
                                                       "updates": 4, "compilations": {"train_chunk": 1}}))
    (tmp_path / "metrics.jsonl").write_text("".join(json.dumps({"time_s": t}) + "\n" for t in (3.0, 9.0, 4.0)))
    run = read_run(tmp_path, process_s=60.0)
    assert run["chunk_s_median"] == 4.0 and run["chunks"] == 3 and run["process_s"] == 60.0
    runs = {"base": [run, {**run, "chunk_s_median": 6.0, "process_s": 80.0}],
            "head": [{**run, "chunk_s_median": 2.5, "process_s": 35.0}] * 2}
    assert ratios(runs) == {"chunk": pytest.approx(2.5 / 5.0), "process": pytest.approx(35.0 / 70.0)}
