"""bench.time_to_target's reading of a run: the time to a target is its stage's end plus the process's
time outside the trainer, a stage that spent its budget unmet has none, and the spread is over the seeds
that met it."""

import pytest

from bench.time_to_target import aggregate, read_run


def summary(ii_met: bool, iv_met: bool, ends=(60.0, 150.0, 300.0, 420.0)) -> dict:
    figures = {"episode_ratio": 1.0, "time_ratio": 0.95, "collision_rate": 0.05}
    until = {"II": ii_met, "IV": iv_met}
    stages = [{"name": n, "env_steps": 1000 * (i + 1), "eval": {"A": figures},
               **({"until": {"met": until[n], "stage_env_steps": 500, "budget_env_steps": 1000}} if n in until else {})}
              for i, n in enumerate(("I", "II", "III", "IV"))]
    return {"wall_time_s": 425.0, "compilations": {"train_chunk": 1}, "stages": stages,
            "stage_ends": [{"name": s["name"], "wall_s": w, "env_steps": s["env_steps"], "updates": 10 * (i + 1)}
                           for i, (s, w) in enumerate(zip(stages, ends, strict=True))]}


def test_a_target_is_met_when_its_stage_ended_on_its_criteria():
    run = read_run(summary(True, False), wall=431.0, variant="v", seed=0)
    assert run["outside_s"] == pytest.approx(6.0)
    assert run["targets"]["II"] == {"met": True, "minutes": pytest.approx((150.0 + 6.0) / 60), "env_steps": 2000,
                                    "updates": 20}
    assert run["targets"]["IV"] == {"met": False, "minutes": None, "env_steps": None, "updates": None}
    assert [s["name"] for s in run["stages"]] == ["I", "II", "III", "IV"] and "met" not in run["stages"][0]


def test_the_spread_is_over_the_seeds_that_met_the_target():
    runs = [read_run(summary(True, True, ends=(60.0, 120.0, 200.0, 300.0 + 60.0 * s)), 425.0, "v", s)
            for s in range(2)] + [read_run(summary(True, False), 425.0, "v", 2)]
    out = aggregate(runs)["v"]
    assert out["seeds"] == [0, 1, 2] and out["II"]["met"] == 3 and out["IV"]["met"] == 2 and out["IV"]["of"] == 3
    assert out["IV"]["minutes"] == {"median": pytest.approx(330.0 / 60), "min": pytest.approx(5.0),
                                    "max": pytest.approx(6.0)}
    assert out["II"]["minutes"]["median"] == pytest.approx(2.0)
    assert aggregate([read_run(summary(False, False), 425.0, "w", 0)])["w"]["IV"]["minutes"] is None


def test_runs_through_vi_report_table_4_as_mean_and_sample_sd():
    runs = []
    for seed, p1 in enumerate((0.8, 0.9, 0.85)):
        s = summary(True, True)
        s["table4"] = {"eval": {"A": {"episode_ratio": p1, "time_ratio": p1}}}
        runs.append(read_run(s, 425.0, "v", seed))
    out = aggregate(runs)["v"]["table4_P1"]
    assert out["mean"] == pytest.approx(0.85) and out["sd"] == pytest.approx(0.05)
    assert out["per_seed"] == [0.8, 0.9, 0.85]
    # a variant with a run that stopped before VI has no Table 4 entry
    assert "table4_P1" not in aggregate(runs[:2] + [read_run(summary(True, True), 425.0, "v", 2)])["v"]
