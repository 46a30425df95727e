"""The league verdict of a run of several seeds: every seed's final actor against each classical controller,
in one program, each seed's verdict what that seed's actor alone gets; `report seeds` combines them over
the seeds, raw and filtered, and `report table ... controllers` prints them."""

import json
import shutil
from pathlib import Path

import jax
import jax.numpy as jnp
import pytest

from jaxpursuit import config, evaluate
from jaxpursuit.baselines import controllers
from jaxpursuit.experiment import players
from jaxpursuit.experiment.players import ACTOR, Player
from jaxpursuit.jobs import crossplay, host_loop
from jaxpursuit.report import __main__ as report_cli
from jaxpursuit.report import paper_table
from jaxpursuit.runs import loading
from tests.test_train import TINY

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def two_seeds(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    cfg = config.load([*TINY, f"run.dir={root}", "run.name=two", "seeds=2", "seed=3", "eval.episodes=4"])
    host_loop.run(cfg, progress=False)
    return root / "two"


@pytest.fixture(scope="module")
def league(two_seeds):
    return two_seeds, evaluate.main([f"run={two_seeds}", "league=true", "shield=true"])


def test_a_several_seed_runs_league_plays_every_seed(league):
    two_seeds, record = league
    assert record["compilations"] == 1
    assert record["finals"] == ["final actor (seed 3)", "final actor (seed 4)"]
    assert record["final"] == record["finals"][0] and record["verdict"] == record["per_seed"][0]
    assert len(record["per_seed"]) == len(record["shielded"]["per_seed"]) == 2
    # seed 4's verdict is what its actor alone gets, played in a roster of its own
    loaded = loading.load_actor(two_seeds)
    setup = loaded.setup
    template = setup.stages[0].eval_params.opponent_params
    labels, ctrl = crossplay.classical(setup, loaded.env_params, template)
    alone = Player(kind=jnp.int32(ACTOR), actor=jax.tree.map(lambda x: x[1], loaded.actor),
                   controller=controllers.make(setup.env, loaded.env_params))
    seed, episodes = config.episode_set(loaded.config.eval, config.TEST)
    own = players.play_all(setup, loaded.env_params, ["x", *labels], crossplay.uniform([alone, *ctrl]), episodes,
                           jax.random.key(seed), shielded=(0,))
    assert record["per_seed"][1] == players.verdict(own, "x")
    assert record["shielded"]["per_seed"][1] == players.verdict(players.filtered(own), "x")
    figure = record["over_seeds"]["evasive"]["collision_as_A"]
    assert figure["per_seed"] == [v["evasive"]["collision_as_A"] for v in record["per_seed"]]
    table = (two_seeds / "league" / "shield" / "league.md").read_text()
    assert "## Over the seeds" in table and "## final actor (seed 4)" in table and table.count("| A |") == 9


def test_seeds_combines_a_several_seed_runs_league_raw_and_filtered(league, tmp_path, capsys, monkeypatch):
    run, record = league
    monkeypatch.chdir(tmp_path)  # the table's result line names its file from the working directory
    bare = tmp_path / "runs" / "bare"
    bare.mkdir(parents=True)
    shutil.copy(run / "summary.json", bare / "summary.json")
    assert "versus_controllers" not in report_cli.main(["seeds", "none", str(bare)])  # no league verdict
    with pytest.raises(SystemExit, match="no versus_controllers"):
        report_cli.main(["table", "none/seeds.json", "controllers"])
    result = report_cli.main(["seeds", "seeds", str(run)])  # the filter's file holds the raw verdicts too
    for key, verdicts in (("versus_controllers", record["per_seed"]),
                          ("versus_controllers_shielded", record["shielded"]["per_seed"])):
        got = result[key]["verdict"]["evasive"]["collision_as_B"]["per_seed"]
        assert got == [v["evasive"]["collision_as_B"] for v in verdicts]
    assert json.loads((tmp_path / "seeds" / "two" / "league-shield.json").read_text()) == record
    capsys.readouterr()
    text = report_cli.main(["table", "seeds/seeds.json", "controllers"])
    assert text.count("| A |") == 3 and "collisions filtered" in text and " [" in text


def test_seeds_reads_the_final_evaluation_with_as_filter_on(league, tmp_path, monkeypatch):
    run, _ = league
    monkeypatch.chdir(tmp_path)
    evaluation = evaluate.main([f"run={run}", "shield=true"])
    result = report_cli.main(["seeds", "seeds", str(run)])
    t4 = result["table4_shielded"]
    assert t4["eval"]["per_seed"] == evaluation["shielded"]["per_seed"]
    # the same episodes raw are the run's own final record, bit for bit
    summary = json.loads((run / "summary.json").read_text())
    assert t4["raw"]["per_seed"] == summary["stages"][-1]["eval"]["per_seed"]
    assert json.loads((tmp_path / "seeds" / "two" / "eval-shield.json").read_text()) == evaluation
    seeds = tmp_path / "t4.json"  # Table 4's rows, raw and filtered, against the committed targets
    (tmp_path / "docs" / "results").mkdir(parents=True)
    shutil.copy(ROOT / "docs" / "results" / "targets.json", tmp_path / "docs" / "results" / "targets.json")
    seeds.write_text(json.dumps({"table4": {"eval": t4["raw"]}, "table4_shielded": t4}))
    lines = paper_table.table4_table(seeds).splitlines()
    assert len(lines) == 5 and lines[4].startswith("| table4, A's filter on |")
    # from starts with a way out: the same starts raw as a row of their own
    checked = evaluate.main([f"run={run}", "shield=true", "start_check=true", f"out={tmp_path / 'c' / 'eval.json'}"])
    copy = tmp_path / "copy"
    copy.mkdir()
    shutil.copy(run / "summary.json", copy / "summary.json")
    shutil.copy(tmp_path / "c" / "eval.json", copy / "eval-shield.json")
    t4 = report_cli.main(["seeds", "checked", str(copy)])["table4_shielded"]
    assert t4["start_check"] and t4["raw"]["per_seed"] == checked["per_seed"]
    seeds.write_text(json.dumps({"table4": {"eval": t4["raw"]}, "table4_shielded": t4}))
    lines = paper_table.table4_table(seeds).splitlines()
    assert len(lines) == 6 and lines[4].startswith("| table4, starts with a way out, raw |")
    assert lines[5].startswith("| table4, starts with a way out, A's filter on |")
