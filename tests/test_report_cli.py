"""python -m jaxpursuit.report: each command on committed results gives what is committed (the seed
summary rebuilt from its runs' copies, the stage tables), the standoff analysis agrees with the shipped
policy's own record, and bad arguments stop with the usage."""

import json
import shutil
from pathlib import Path

import pytest
import yaml

from jaxpursuit.report import __main__ as report_cli
from jaxpursuit.report import paper_table

ROOT = Path(__file__).resolve().parents[1]
SEEDS = ROOT / "docs" / "results" / "stageall-seeds0-2-capture"


def runs_from_copies(tmp_path: Path) -> list[Path]:
    """Run directories rebuilt from the copies a seed summary keeps of each run (summary, league)."""
    runs = []
    for copy in sorted(SEEDS.glob("stageall-seed*")):
        run = tmp_path / "runs" / copy.name
        (run / "league").mkdir(parents=True)
        shutil.copy(copy / "summary.json", run / "summary.json")
        shutil.copy(copy / "league.json", run / "league" / "league.json")
        runs.append(run)
    return runs


def test_seeds_rebuilds_the_committed_seed_summary(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)  # as documented: from the repository's root
    out = tmp_path / "out"
    report_cli.main(["seeds", str(out), *map(str, runs_from_copies(tmp_path))])
    assert json.loads((out / "results.json").read_text()) == json.loads((SEEDS / "results.json").read_text())
    got, committed = json.loads((out / "seeds.json").read_text()), json.loads((SEEDS / "seeds.json").read_text())
    assert {k: v for k, v in got.items() if k not in ("command", "runs")} == \
        {k: v for k, v in committed.items() if k not in ("command", "runs")}
    assert got["command"].startswith("python -m jaxpursuit.report seeds ")
    assert sorted(p.name for p in out.iterdir()) == ["results.json", "seeds.json", *(r.name for r in
                                                                                    sorted(SEEDS.glob("stageall-seed*")))]


def test_table_prints_the_stage_table_and_table4(capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    text = report_cli.main(["table", "docs/results/stageall-seed0.json"])
    assert text == paper_table.generate(ROOT / "docs/results/stageall-seed0.json")
    assert text.startswith("<!-- results: docs/results/stageall-seed0.json docs/results/targets.json -->")
    assert text.splitlines()[1] == paper_table.STAGE_HEADER and capsys.readouterr().out.strip() == text
    four = report_cli.main(["table", "docs/results/stageall-seeds0-2-capture/stageall-seed0/summary.json", "table4"])
    assert four.splitlines()[1] == paper_table.TABLE4_HEADER


def test_variants_collects_each_runs_stage_vi(tmp_path):
    run = ROOT / "docs" / "results" / "stageall-seed0-capture"
    out = tmp_path / "variants.json"
    result = report_cli.main(["variants", str(out), f"default={run}"])
    (variant,) = result["variants"]
    summary, league = (json.loads((run / f).read_text()) for f in ("summary.json", "league/league.json"))
    assert variant["variant"] == "default" and variant["vi_eval"] == summary["stages"][-1]["eval"]
    assert variant["versus_controllers"] == league["verdict"] and variant["vi_env"]["capture_reward"] == 100.0
    assert json.loads(out.read_text()) == result


def test_standoff_agrees_with_the_shipped_policys_record(tmp_path):
    """The episodes recorded whole and split by the standoff rule give the counts of the evaluation
    record stored with the policy (an independent path: metrics' counters)."""
    from jaxpursuit.runs import policy_dir

    out = tmp_path / "standoff.json"
    result = report_cli.main(["standoff", "shipped", str(out)])
    recorded = json.loads((policy_dir.SHIPPED / "policy.json").read_text())["stages"][-1]["eval"]
    n = recorded["episodes"]
    assert result["episodes"] == n and result["standoffs"] == round(recorded["standoff_rate"] * n)
    collided = sum(g["A_collided"] for g in (result["standoff_last_10s"], result["other_episodes"]) if g)
    assert collided == round(recorded["A"]["collision_rate"] * n)
    assert json.loads(out.read_text()) == result


@pytest.mark.parametrize("argv", [["tables", "x"], ["table"], ["seeds", "out"], ["variants", "out", "noequals"]])
def test_bad_arguments_stop_with_the_usage(argv):
    with pytest.raises(SystemExit, match="usage:"):
        report_cli.main(argv)


def test_help_lists_every_command(capsys):
    with pytest.raises(SystemExit) as done:
        report_cli.main(["--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert all(f"jaxpursuit.report {c} " in out for c in ("table", "seeds", "standoff", "variants", "levers"))


def test_protocols_sets_the_paper_beside_two_seed_summaries_with_intervals_and_verdicts(monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    other = ROOT / "docs" / "results" / "stageall-seeds0-2"
    text = report_cli.main(["protocols", str(other), str(SEEDS)])
    lines = text.splitlines()
    assert lines[1] == paper_table.PROTOCOLS_HEADER and len(lines) == 3 + len(paper_table.PROTOCOL_ROWS)
    row = dict(zip(("figure", "paper", "a", "a_verdict", "b", "b_verdict"),
                   (c.strip() for c in lines[9].strip("|").split("|")), strict=True))
    assert row["figure"] == "Table 4: P1 of the final actor, B A after V" and row["paper"] == "85%"
    table4 = json.loads((SEEDS / "seeds.json").read_text())["table4"]["eval"]
    seeds = [r["A"]["episode_ratio"] for r in table4["per_seed"]]
    assert row["b"] == "84.7% [81%, 88%], worst 81%" and sorted(seeds) == [0.81, 0.85, 0.88]
    assert row["b_verdict"] == "**not met**"  # the mean 84.7% < 85%
    assert capsys.readouterr().out.strip() == text


def test_variants_over_seeds_are_chosen_on_validation_and_reported_on_test(tmp_path):
    """Two variants of three seeds each (the committed seeds' copies, one variant's VI validation records
    made better than the other's): the selection reads validation alone, the table shows test figures."""
    config_yaml = ROOT / "docs" / "results" / "stageall-seed0-capture" / "config.yaml"
    runs: dict[str, list] = {"a": [], "b": []}
    for name, p1 in (("a", 0.6), ("b", 0.7)):
        for copy in sorted(SEEDS.glob("stageall-seed*")):
            run = tmp_path / name / copy.name
            (run / "league").mkdir(parents=True)
            summary = json.loads((copy / "summary.json").read_text())
            summary["stages"][-1]["validation"] = {**summary["stages"][-1]["eval"],
                                                   "A": {**summary["stages"][-1]["eval"]["A"], "episode_ratio": p1}}
            (run / "summary.json").write_text(json.dumps(summary))
            # b's verdicts lie beside their summaries, as in a committed copy of a run
            shutil.copy(copy / "league.json", run / ("league.json" if name == "b" else "league/league.json"))
            shutil.copy(config_yaml, run / "config.yaml")
            runs[name].append(run)
    out = tmp_path / "variants.json"
    result = report_cli.main(["variants", str(out), *(f"{k}={','.join(map(str, v))}" for k, v in runs.items())])
    assert result["selected"]["variant"] == "b" and result["selected"]["by"] == "validation A.episode_ratio"
    assert result["selected"]["scores"] == pytest.approx({"a": 0.6, "b": 0.7})
    a = result["variants"][0]
    assert a["seeds"] == 3 and a["vi_eval"]["A"]["episode_ratio"] == pytest.approx(0.8466667, abs=1e-6)  # test
    table = paper_table_rows(report_cli.variants.markdown(result))
    assert table[0][0] == "a" and table[1][0] == "**b**" and [table[0][7], table[1][7]] == ["60%", "70%"]
    assert table[0][8] == "85% [81%, 88%], worst 81%"  # test episodes: the committed seeds' own figures


def test_variants_refuse_a_run_without_a_league_verdict(tmp_path):
    run = tmp_path / "vi"
    run.mkdir()
    source = ROOT / "docs" / "results" / "stageall-seed0-capture"
    for f in ("summary.json", "config.yaml"):
        shutil.copy(source / f, run / f)
    with pytest.raises(SystemExit, match=r"default: .*vi has no league verdict: run python -m jaxpursuit.evaluate"):
        report_cli.main(["variants", str(tmp_path / "variants.json"), f"default={run}"])


def paper_table_rows(markdown: str) -> list[list[str]]:
    return [[c.strip() for c in line.strip("|").split("|")] for line in markdown.splitlines()[2:]]


VALIDATION = ROOT / "docs" / "results" / "vi-variants-validation"
RERUN = ROOT / "docs" / "results" / "stageall-seeds1-2-rerun"


def test_seeds_reads_a_curriculum_continued_by_a_second_run_as_one(tmp_path):
    """BASE+CONTINUATION: base's stages I-V, then the continuation's VI (its init_from run), whose own
    evaluation is Table 4; the wall time to V's end plus the continuation's; the continuation's verdict."""
    pairs = [(VALIDATION / "capture-floor-seed0", VALIDATION / "floor-seed0"),
             (RERUN / "stageall-seed1", VALIDATION / "floor-seed1")]
    out = tmp_path / "out"
    result = report_cli.main(["seeds", str(out), *(f"{b}+{c}" for b, c in pairs)])
    base, cont = (json.loads((d / "summary.json").read_text()) for d in pairs[1])
    composed = json.loads((out / "floor-seed1" / "summary.json").read_text())
    assert [s["name"] for s in composed["stages"]] == ["I", "II", "III", "IV", "V", "VI"]
    assert composed["stages"][:5] == base["stages"][:5] and composed["stages"][5] == cont["stages"][0]
    assert composed["table4"]["eval"] == cont["stages"][0]["eval"] != base["table4"]["eval"]
    assert composed["table4"]["versus"] == "A after V"
    assert composed["wall_time_s"] == pytest.approx(base["stage_ends"][4]["wall_s"] + cont["wall_time_s"])
    assert composed["composed_from"] == [str(p) for p in pairs[1]]
    p1 = result["table4"]["eval"]["per_seed"]
    assert [r["A"]["episode_ratio"] for r in p1] == [json.loads((c / "summary.json").read_text())["stages"][0]
                                                     ["eval"]["A"]["episode_ratio"] for _, c in pairs]
    league = json.loads((VALIDATION / "floor-seed1" / "league" / "league.json").read_text())
    assert json.loads((out / "floor-seed1" / "league.json").read_text()) == league
    assert result["versus_controllers"]["verdict"]["pure pursuit"]["win_as_A"]["per_seed"][1] == \
        league["verdict"]["pure pursuit"]["win_as_A"]
    # Read again from its copies (single runs now), the summary is the same result.
    again = report_cli.main(["seeds", str(tmp_path / "again"), *(str(out / c.name) for _, c in pairs)])
    assert {k: v for k, v in again.items() if k not in ("command", "runs")} == \
        {k: v for k, v in result.items() if k not in ("command", "runs")}


def test_seeds_reads_a_continuation_of_the_stages_after_the_bases(tmp_path):
    """BASE I-IV of three seeds, then the continuation's V-VI from its end of IV (curriculum.init_from): one
    curriculum of three seeds, I-IV base's and V-VI the continuation's, the wall time to IV's end plus the
    continuation's, Table 4 the continuation's own."""
    base, cont = ROOT / "docs" / "results" / "levers-iv" / "near", ROOT / "docs" / "results" / "stageall-near/near-vvi"
    result = report_cli.main(["seeds", str(tmp_path / "out"), f"{base}+{cont}"])
    first, then = (json.loads((d / "summary.json").read_text()) for d in (base, cont))
    composed = json.loads((tmp_path / "out" / "near-vvi" / "summary.json").read_text())
    assert composed["stages"] == [*first["stages"], *then["stages"]] and result["seeds"] == 3
    assert composed["table4"] == then["table4"]
    assert composed["wall_time_s"] == pytest.approx(first["stage_ends"][3]["wall_s"] + then["wall_time_s"])
    with pytest.raises(SystemExit, match=r"^error: continued: .* nor the ones after them"):
        report_cli.main(["seeds", str(tmp_path / "out2"), f"{cont}+{base}"])


def test_a_continuation_that_does_not_end_the_base_is_refused(tmp_path):
    base = RERUN / "stageall-seed1"
    with pytest.raises(SystemExit, match=r"^error: continued: the continuation's stages \['I'"):
        report_cli.main(["seeds", str(tmp_path / "out"), f"{base}+{base}", f"{base}+{VALIDATION / 'floor-seed1'}"])
    odd = tmp_path / "odd"
    odd.mkdir()
    summary = json.loads((base / "summary.json").read_text())
    summary["table4"]["eval"] = summary["stages"][4]["eval"]  # a Table 4 other than VI's own evaluation
    (odd / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(SystemExit, match="^error: continued: the base's Table 4 is not its last stage's"):
        report_cli.main(["seeds", str(tmp_path / "out"), f"{odd}+{VALIDATION / 'floor-seed1'}",
                         f"{base}+{VALIDATION / 'floor-seed1'}"])
    # A continuation's copy is not written over its own summary; a run named with a "+" is one run.
    cont = tmp_path / "runs" / "floor-seed1"
    shutil.copytree(VALIDATION / "floor-seed1", cont)
    with pytest.raises(SystemExit, match="^error: seeds: .* is the continuation's own summary"):
        report_cli.main(["seeds", str(tmp_path / "runs"), f"{base}+{cont}", f"{base}+{cont}"])
    assert json.loads((cont / "summary.json").read_text()) == json.loads((VALIDATION / "floor-seed1" /
                                                                          "summary.json").read_text())
    plus = tmp_path / "capture+floor"
    shutil.copytree(base, plus)
    result = report_cli.main(["seeds", str(tmp_path / "out3"), str(plus), str(base)])
    assert result["seeds"] == 2 and (tmp_path / "out3" / "capture+floor" / "summary.json").exists()


def test_the_committed_default_seeds_play_the_default_config():
    """docs/results/stageall-seeds0-2-floor is the default's result: each seed's stages I-V come from a run
    of the default's stages, and its VI (the continuation) has the default's VI, value by value (an explicit
    capture_reward of 0 being the env's default)."""
    from jaxpursuit import config

    def vi(stage: dict) -> dict:
        env = {k: v for k, v in (stage.get("env") or {}).items() if not (k == "capture_reward" and v == 0.0)}
        return {**stage, "env": env}

    default = config.as_dict(config.load(["stage=all"]))["curriculum"]["stages"]
    copies = sorted((ROOT / "docs" / "results" / "stageall-seeds0-2-floor").glob("floor-seed*"))
    assert len(copies) == 3
    for copy in copies:
        base, cont = json.loads((copy / "summary.json").read_text())["composed_from"]
        stages = yaml.safe_load((ROOT / base / "config.yaml").read_text())["curriculum"]["stages"]
        assert {k: v for k, v in stages.items() if k != "VI"} == {k: v for k, v in default.items() if k != "VI"}, base
        assert vi(yaml.safe_load((ROOT / cont / "config.yaml").read_text())["curriculum"]["stages"]["VI"]) == \
            vi(default["VI"]), cont


def test_levers_choose_the_fewest_validation_crashes_that_keep_p1_and_report_test(tmp_path):
    """Three levers of two seeds each, made from one committed run's summary: 'safe' crashes least on
    validation but loses 5 points of P1 there, so 'mild' is chosen; the test figures are each seed's own."""
    source = json.loads((ROOT / "docs" / "results" / "stageall-seed0-rerun" / "summary.json").read_text())
    base = next(s for s in source["stages"] if s["name"] == "IV")
    settings = {"baseline": (0.06, 0.99), "mild": (0.03, 0.98), "safe": (0.0, 0.94)}
    runs: dict[str, list[Path]] = {}
    for name, (crash, p1) in settings.items():
        for seed in range(2):
            run = tmp_path / f"{name}-{seed}"
            run.mkdir()
            val = {**base["validation"], "A": {**base["validation"]["A"], "collision_rate": crash + 0.01 * seed,
                                               "episode_ratio": p1}}
            test = {**base["eval"], "A": {**base["eval"]["A"], "collision_rate": 0.1 * seed}}
            summary = {**source, "stages": [{**base, "validation": val, "eval": test}]}
            (run / "summary.json").write_text(json.dumps(summary))
            runs.setdefault(name, []).append(run)
    out = tmp_path / "levers.json"
    result = report_cli.main(["levers", str(out), "IV", *(f"{k}={','.join(map(str, v))}" for k, v in runs.items())])
    assert result["selected"] == "mild" and result["baseline"] == "baseline"
    assert json.loads(out.read_text())["selected"] == "mild"
    mild = result["levers"]["mild"]
    assert mild["seeds"] == 2 and mild["validation"]["A.collision_rate"]["per_seed"] == pytest.approx([0.03, 0.04])
    assert mild["eval"]["A.collision_rate"]["per_seed"] == pytest.approx([0.0, 0.1])
    rows = paper_table_rows(report_cli.levers.markdown(result))
    assert [r[0] for r in rows] == ["baseline", "**mild**", "safe"] and rows[1][2].endswith("(4%)")
    with pytest.raises(SystemExit, match="levers: .*no stage V with a validation record"):
        report_cli.main(["levers", str(out), "V", f"x={runs['mild'][0]},{runs['mild'][1]}"])
