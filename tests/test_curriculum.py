"""The curriculum end to end: a tiny stage=all trains I -> VI with one compilation, hands A's actor to B
unchanged at each self-play stage, and reports one record per stage."""

import json
from pathlib import Path

import jax
import numpy as np
import pytest
import yaml

from jaxpursuit import config, evaluate, metrics, policy
from jaxpursuit.config import curriculum
from jaxpursuit.experiment.setup import Setup, forget_programs
from jaxpursuit.jobs import host_loop
from jaxpursuit.runs import loading
from jaxpursuit.runs.checkpoint import Checkpointer
from tests.conftest import checkpoint_leaves

TINY_ALL = ["stage=all", "env.max_obstacles=17", "env.max_steps=20", "train.num_envs=4", "train.iters_per_chunk=8",
            "curriculum.stage_env_steps=32", "train.learning_starts=16", "train.buffer_size=256",
            "train.checkpoint_every=100", "train.keep_checkpoints=10", "sac.batch_size=16", "sac.hidden=[16,16]",
            "eval.episodes=4"]


@pytest.fixture(scope="module")
def all_run(tmp_path_factory):
    forget_programs()  # its compile count is its own
    root = tmp_path_factory.mktemp("runs")
    cfg = config.load([*TINY_ALL, f"run.dir={root}", "run.name=all"])
    return cfg, host_loop.run(cfg, progress=False), root


def test_tiny_stage_all_compiles_once_and_hands_a_to_b(all_run):
    cfg, summary, tmp_path = all_run
    assert summary["compilations"]["train_chunk"] == 1 and summary["complete"]
    assert [s["name"] for s in summary["stages"]] == ["I", "II", "III", "IV", "V", "VI"]
    assert [s["env_steps"] for s in summary["stages"]] == [32, 64, 96, 128, 160, 192]
    # Table 4: the final actor as A against A after V as B, in VI's scene; VI's own evaluation plays the
    # same pairing (its B is its frozen copy from its start: A after V) on the same episodes
    assert summary["table4"]["versus"] == "A after V" and summary["table4"]["scene"] == "VI"
    assert summary["table4"]["eval"] == summary["stages"][-1]["eval"]
    assert {"win_rate", "capture_rate"} <= set(summary["table4"]["eval"]["A"])
    setup = Setup.create(cfg)
    ckpt = Checkpointer(tmp_path / "all" / "checkpoints")
    assert ckpt.latest_step() == 6  # one chunk per stage, each stage's end checkpointed

    def at(chunk):
        restored = loading.restore(setup, ckpt, chunk)
        return restored.runner.agent.actor_params, restored.opponent

    template = setup.opponent_template()
    for chunk in (1, 2, 3, 4):  # I-IV: B is scripted or random; the opponent slot holds the template
        assert tree_equal(at(chunk)[1], template)
    # V's B is A as it was after IV, VI's is A after V: copied unchanged, and different from each other.
    assert tree_equal(at(5)[1], at(4)[0]) and tree_equal(at(6)[1], at(5)[0])
    assert not tree_equal(at(5)[1], at(6)[1])


def buffer_size(cfg, run_dir, chunk=None) -> int:
    setup = Setup.create(cfg)
    runner = loading.restore(setup, Checkpointer(run_dir / "checkpoints"), chunk).runner
    return int(np.asarray(runner.buffer.size).ravel()[0])


def test_a_later_stage_continues_from_the_end_of_the_one_before(all_run, tmp_path):
    cfg_all, summary_all, root = all_run
    base = [*TINY_ALL[1:], f"run.dir={tmp_path}", "stage=VI"]
    with pytest.raises(config.ConfigError, match="curriculum.init_from.*stage V"):
        config.load(base)
    with pytest.raises(config.ConfigError, match="no checkpoint of the end of stage V"):
        host_loop.run(config.load([*base, f"curriculum.init_from={tmp_path / 'nothing'}"]), progress=False)
    # Another seed: a continuation's keys come with the runner from the checkpoint, so `seed` changes nothing.
    cfg = config.load([*base, f"curriculum.init_from={root / 'all'}", "run.name=six", "seed=5"])
    summary = host_loop.run(cfg, progress=False)
    (stage,) = summary["stages"]
    assert stage["name"] == "VI" and stage["env_steps"] == 160 + 32  # counters continue from the end of V
    # It started from V's end state: its result equals the stage=all run's stage VI, bit for bit.
    assert stage["eval"] == summary_all["stages"][5]["eval"]
    # VI empties the buffer as it begins (curriculum.stages.VI.reset_buffer, also when continuing
    # from another run); I-V carry theirs over (the buffer holds 256, more than the 192 steps of all).
    assert buffer_size(cfg_all, root / "all", 5) == 160
    assert buffer_size(cfg_all, root / "all") == 32 and buffer_size(cfg, tmp_path / "six") == 32


def test_head_to_head_plays_one_runs_actor_against_anothers(all_run, tmp_path):

    _, _, root = all_run
    out = tmp_path / "h2h.json"
    record = evaluate.main([f"run={root / 'all'}", f"opponent_run={root / 'all'}", "episodes=6", f"out={out}"])
    assert json.loads(out.read_text()) == record and record["opponent_checkpoint"] == 6
    a, b, ties = record["A"], record["B"], record["ties"]
    assert a["time_ratio"] + b["time_ratio"] + ties["time_ratio"] == pytest.approx(1.0)
    with pytest.raises(SystemExit, match="opponent_run needs out"):
        evaluate.main([f"run={root / 'all'}", f"opponent_run={root / 'all'}"])


def test_a_policy_directory_holds_the_runs_actors_and_plots_are_written(all_run, tmp_path):

    _, summary_all, root = all_run
    pol = policy.main([f"run={root / 'all'}", f"out={tmp_path / 'pol'}", "command=python -m jaxpursuit.train ..."])
    assert sum(f.stat().st_size for f in pol.iterdir()) < 1_000_000  # actors only
    info = json.loads((pol / "policy.json").read_text())
    assert info["checkpoint"] == 6 and [s["name"] for s in info["stages"]][-1] == "VI"
    from_run, from_policy = ((lo.actor, lo.opponent, lo.step) for lo in map(loading.load_actor, (root / "all", pol)))
    assert tree_equal(from_policy, from_run)  # the same actors, opponent and checkpoint, bit for bit
    with pytest.raises(SystemExit, match="config error: checkpoint: .* is a policy directory"):
        evaluate.main([f"run={pol}", "checkpoint=3", f"out={tmp_path / 'x.json'}"])
    other = yaml.safe_load((pol / "config.yaml").read_text())
    other["sac"]["hidden"] = [8, 8]  # another network than the one stored
    (pol / "config.yaml").write_text(yaml.safe_dump(other))
    with pytest.raises(SystemExit, match="^config error: run: .* does not fit its config.yaml"):
        evaluate.main([f"run={pol}", f"out={tmp_path / 'x.json'}"])

    evaluate.main([f"run={root / 'all'}", "episodes=4", "plots=true", "plot_episodes=2", f"out={tmp_path / 'e.json'}"])
    names = sorted(p.name for p in (tmp_path / "e_plots").iterdir())
    assert names == ["episode_0.gif", "learning_curve.png", "timeseries_0.png", "timeseries_1.png",
                     "trajectory_0.png", "trajectory_1.png"]
    assert json.loads((tmp_path / "e.json").read_text())["A"] == summary_all["stages"][5]["eval"]["A"]  # VI's own
    with pytest.raises(SystemExit, match="plots: true or false"):
        evaluate.main([f"run={root / 'all'}", "plots=yes"])


def tree_equal(a, b) -> bool:
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    return len(la) == len(lb) and all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(la, lb, strict=True))


def test_tiny_baseline_run_trains_the_last_scene_for_the_whole_budget(fresh_programs, tmp_path):
    cfg = config.load([*TINY_ALL, f"run.dir={tmp_path}", "curriculum.progressive=false"])
    assert cfg.run.name == "stageall-baseline-seed0"
    summary = host_loop.run(cfg, progress=False)
    assert summary["complete"] and summary["compilations"]["train_chunk"] == 1
    (stage,) = summary["stages"]
    assert stage["name"] == "baseline" and stage["env_steps"] == 6 * 32
    run_dir = tmp_path / cfg.run.name
    assert Checkpointer(run_dir / "checkpoints").latest_step() == 6
    assert Checkpointer(run_dir / "stage_checkpoints").all_steps() == []  # no curriculum stage to continue from
    assert "| baseline | Car A |" in (run_dir / "results.md").read_text()


def test_cross_play_matrix_plays_every_pairing_in_one_program(all_run, tmp_path):
    from jaxpursuit.baselines import controllers

    cfg, _, root = all_run
    pol = policy.main([f"run={root / 'all'}", f"out={tmp_path / 'pol'}"])
    out = tmp_path / "mx"
    rec = evaluate.main(["matrix=true", f"run={root / 'all'}", f"extra={pol}", "episodes=6", f"out={out}"])
    # the league's pool at the end: A after IV (V's frozen copy, taken at 128 env steps) and A after V (VI's)
    names = ["I", "II", "III", "IV", "V", "VI", "pool@128", "pool@160", "pol", "pure pursuit", "prop. navigation",
             "evasive", "random"]
    assert rec["players"] == names and rec["compilations"] == 1 and rec["final"] == "VI"
    p1_a, p1_b = np.array(rec["P1_A"]), np.array(rec["P1_B"])
    assert p1_a.shape == (13, 13) and np.all(p1_a + p1_b <= 1 + 1e-9)
    for one, other in (("VI", "pol"), ("IV", "pool@128"), ("V", "pool@160")):  # the same actor twice
        i, j = names.index(one), names.index(other)
        np.testing.assert_array_equal(p1_a[i], p1_a[j])
        np.testing.assert_array_equal(p1_a[:, i], p1_a[:, j])
    vi = names.index("VI")
    win, draw, loss = (np.array(rec[k]) for k in ("win_A", "draw", "win_B"))
    np.testing.assert_allclose(win + draw + loss, 1.0)
    assert np.all(win <= p1_a + 1e-9) and np.all(loss <= p1_b + 1e-9)  # a win also needs no crash
    # An actor pairing is the head-to-head evaluation of the same two actors.
    h2h = evaluate.main([f"run={root / 'all'}", f"opponent_run={root / 'all'}", "episodes=6",
                         f"out={tmp_path / 'h2h.json'}"])
    assert (rec["P1_A"][vi][vi], rec["collision_A"][vi][vi]) == (h2h["A"]["episode_ratio"],
                                                                 h2h["A"]["collision_rate"])
    # A controller pairing is an evaluation with the controllers driving both cars.
    setup = Setup.create(cfg)
    params = setup.stages[-1].eval_params
    pp, pn = (controllers.make(setup.env, params, k) for k in ("pure_pursuit", "proportional_navigation"))
    env = setup.env.with_opponent(controllers.act, pp)
    direct = metrics.summarise(jax.jit(metrics.make_evaluator(env, controllers.act, 6))(
        pp, env.validate(params.replace(opponent_params=pn, b_mix=np.array([0, 0, 0, 1], np.float32))),
        jax.random.key(cfg.eval.seed)))
    i, j = names.index("pure pursuit"), names.index("prop. navigation")
    assert (rec["P1_A"][i][j], rec["P1_B"][i][j]) == (direct["A"]["episode_ratio"], direct["B"]["episode_ratio"])
    assert json.loads((out / "matrix.json").read_text()) == rec
    assert (out / "matrix.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "against the classical controllers" in (out / "matrix.md").read_text()
    assert set(rec["final_vs_classical"]) == {"pure pursuit", "prop. navigation", "evasive"}
    for bad, match in ((["matrix=true", "b_mix=0,0,1,0"], "b_mix: not with matrix"),
                       ([f"run={root / 'all'}", f"extra={pol}"], "extra: only with matrix"),
                       (["matrix=yes"], "matrix: true or false")):
        with pytest.raises(SystemExit, match=match):
            evaluate.main(bad)
    # league=true: the final actor against each controller both ways, the same pairings as the matrix's
    league_out = tmp_path / "lg"
    lg = evaluate.main([f"run={root / 'all'}", "league=true", "episodes=6", f"out={league_out}"])
    assert lg["compilations"] == 1 and set(lg["verdict"]) == set(rec["final_vs_classical"])
    for label, v in lg["verdict"].items():
        j = names.index(label)
        assert v == rec["final_vs_classical"][label]
        assert (v["P1_as_A"], v["win_as_A"], v["loss_as_A"]) == (rec["P1_A"][vi][j], rec["win_A"][vi][j],
                                                                 rec["win_B"][vi][j])
        assert (v["P1_as_B"], v["win_as_B"]) == (rec["P1_B"][j][vi], rec["win_B"][j][vi])
    table = (league_out / "league.md").read_text()
    assert table.count("| A |") == 3 and table.count("| B |") == 3
    with pytest.raises(SystemExit, match="b_mix: not with league=true"):
        evaluate.main([f"run={root / 'all'}", "league=true", "b_mix=0,0,1,0"])


def test_load_actor_reads_the_actors_alone_not_the_buffer(all_run, monkeypatch):
    _, _, root = all_run
    asked = []
    restore = Checkpointer.restore

    def spy(self, template, step=None, partial=False):
        asked.append(([jax.tree_util.keystr(p) for p, _ in jax.tree_util.tree_flatten_with_path(template)[0]],
                      partial))
        return restore(self, template, step, partial)

    monkeypatch.setattr(Checkpointer, "restore", spy)
    loaded = loading.load_actor(root / "all")
    [(names, partial)] = asked
    assert partial and names and all(n.startswith(("['runner']['agent']['actor_params']", "['opponent']"))
                                     for n in names), names
    assert loaded.step == 6 and jax.tree.leaves(loaded.actor)[0].shape[0] == 1


def test_a_stage_ending_on_its_criteria_hands_over_what_a_fixed_budget_stage_would(fresh_programs, tmp_path,
                                                                                   monkeypatch):
    """I (3 chunks of budget) ends at its first check, where its criterion is met; II's criterion is never
    met, so it trains its whole budget. The run equals one with I's budget one chunk and no criteria,
    bit for bit, and a run cut before II's checks and resumed makes the same decisions."""
    base = [*TINY_ALL[:5], *TINY_ALL[6:], "stage=I..II", f"run.dir={tmp_path}", "curriculum.stages.II.env_steps=96"]
    fixed_cfg = config.load([*base, "curriculum.stages.I.env_steps=32", "run.name=fixed"])
    until = [*base, "curriculum.stages.I.env_steps=96", "curriculum.stages.I.until=[A.time_ratio >= 0]",
             "curriculum.stages.I.check_every=32", "curriculum.stages.II.until=[A.time_ratio >= 2,A.win_rate>=0]",
             "curriculum.stages.II.check_every=32"]
    until_cfg = config.load([*until, "run.name=until"])
    fixed = host_loop.run(fixed_cfg, progress=False)
    splits, evaluation = [], host_loop.Session.evaluation

    def spy(self, stage, split=config.TEST, *args):
        splits.append(split)
        return evaluation(self, stage, split, *args)

    monkeypatch.setattr(host_loop.Session, "evaluation", spy)
    early = host_loop.run(until_cfg, progress=False)
    # every check reads the validation episodes, every stage record is of the test episodes as well: I's one
    # check (met: it is I's validation record), I's test record; II's two checks, its validation and test records
    assert splits == ["validation", "test", "validation", "validation", "validation", "test"]
    assert [s["env_steps"] for s in early["stages"]] == [s["env_steps"] for s in fixed["stages"]] == [32, 128]
    assert [s["eval"] for s in early["stages"]] == [s["eval"] for s in fixed["stages"]]
    assert [s["validation"] for s in early["stages"]] == [s["validation"] for s in fixed["stages"]]
    assert all(s["validation"] != s["eval"] for s in early["stages"])  # other episodes, other figures
    read = [{k: metrics.figure(s["validation"], k) for k in s["until"]["read"]} for s in early["stages"]]
    assert early["stages"][0]["until"] == {"criteria": ["A.time_ratio >= 0"], "met": True, "checks": 1,
                                           "read": read[0], "stage_env_steps": 32, "budget_env_steps": 96}
    assert early["stages"][1]["until"] == {"criteria": ["A.time_ratio >= 2", "A.win_rate >= 0"], "met": False,
                                           "checks": 2, "read": read[1], "stage_env_steps": 96, "budget_env_steps": 96}
    assert list(read[1]) == ["A.time_ratio", "A.win_rate"]
    assert "until" not in fixed["stages"][0]
    # one compilation of each program, by the first run: the second, of the same shapes, reuses them
    assert fixed["compilations"]["train_chunk"] == 1 and fixed["compilations"]["evaluate_policy"] == 1
    assert early["compilations"]["train_chunk"] == 0 and early["compilations"]["evaluate_policy"] == 0
    for x, y in zip(checkpoint_leaves(fixed_cfg, tmp_path / "fixed")[1],
                    checkpoint_leaves(until_cfg, tmp_path / "until")[1], strict=True):
        np.testing.assert_array_equal(x, y)
    results = (tmp_path / "until" / "results.md").read_text()
    assert "- stage I (A.time_ratio >= 0): ended early at check 1, after 32 of its 96 env steps, all met." in results
    assert "- stage II (A.time_ratio >= 2; A.win_rate >= 0): ran its whole budget of 96 env steps" in results

    cut_cfg = config.load([*until, "run.name=cut", "train.checkpoint_every=1"])
    assert not host_loop.run(cut_cfg, stop_after_chunks=2, progress=False)["complete"]  # inside II, one check in
    resumed = host_loop.run(config.training_config([*until, "run.name=cut", "train.checkpoint_every=1", "resume=true"]),
                           progress=False)
    assert resumed["stages"] == early["stages"]
    ends = resumed["stage_ends"]  # stage I's end came through the checkpoint; II ended in the resumed session
    assert [(e["name"], e["env_steps"]) for e in ends] == [("I", 32), ("II", 128)]
    assert 0 < ends[0]["wall_s"] < ends[1]["wall_s"] <= resumed["wall_time_s"]


def test_until_criteria_name_a_figure_of_the_evaluation_record():
    stage = "curriculum.stages.II"
    for value, match in (("[A.p1 >= 0.9]", f"{stage}.until: 'A.p1' is not a figure of the evaluation record"),
                         ("[A.episode_ratio > 0.9]", f"{stage}.until: .* must read '<figure> >= <number>'"),
                         ("[A.episode_ratio >= high]", f"{stage}.until: .* 'high' is not a number")):
        with pytest.raises(config.ConfigError, match=match):
            config.load([*TINY_ALL, f"{stage}.until={value}"])
    with pytest.raises(config.ConfigError, match=f"{stage}.check_every must be null or at least one chunk"):
        config.load([*TINY_ALL, f"{stage}.until=[A.episode_ratio >= 0.9]", f"{stage}.check_every=16"])
    cfg = config.load([*TINY_ALL, f"{stage}.until=[A.episode_ratio>=0.95, A.collision_rate <= 0.05]"])
    (spec,) = [s for s in curriculum.specs(cfg) if s.name == "II"]
    record = {"A": {"episode_ratio": 0.95, "collision_rate": 0.06}}
    assert [str(c) for c in spec.until] == ["A.episode_ratio >= 0.95", "A.collision_rate <= 0.05"]
    assert [c.met(record) for c in spec.until] == [True, False]


def test_crashes_true_tabulates_every_crash_of_the_evaluation(all_run, tmp_path):
    _, _, root = all_run
    run = root / "all"
    raw = evaluate.main([f"run={run}", "episodes=6", f"out={tmp_path / 'raw.json'}"])
    rec = evaluate.main([f"run={run}", "crashes=true", "episodes=6", f"out={tmp_path / 'crashes'}"])
    assert json.loads((tmp_path / "crashes" / "crashes.json").read_text()) == rec
    for car in ("A", "B"):  # the same episodes as the evaluation: one row per crash it counted
        assert rec["tally"][car]["crashes"] == round(raw[car]["collision_rate"] * 6)
        assert sum(r["car"] == car for r in rec["rows"]) == rec["tally"][car]["crashes"]
    assert len(rec["pictures"]) == len(rec["rows"]) and all(Path(p).is_file() for p in rec["pictures"])
    assert (tmp_path / "crashes" / "crashes.md").read_text().startswith("# Crashes of all's final actor")
    for args, message in ((["crashes=true", "league=true"], "league: not with crashes=true"),
                          (["crashes=true"], "run: required with crashes=true"),
                          (["crashes=yes"], "crashes: true or false")):
        with pytest.raises(SystemExit, match=message):
            evaluate.main([f"run={run}"] * ("run: required" not in message) + args)


def test_shield_true_reports_the_raw_and_the_filtered_policy_in_one_program(all_run, tmp_path):
    _, _, root = all_run
    run = root / "all"
    raw = evaluate.main([f"run={run}", "episodes=6", f"out={tmp_path / 'raw.json'}"])
    rec = evaluate.main([f"run={run}", "episodes=6", "shield=true"])
    assert json.loads((run / "evaluate" / "shield" / "eval.json").read_text()) == rec  # not over evaluate/eval.json
    assert rec["compilations"] == raw["compilations"]  # the filter on is a value: no program more
    assert {k: rec[k] for k in ("A", "B", "ties")} == {k: raw[k] for k in ("A", "B", "ties")}
    f = rec["shielded"]
    assert 0.0 <= f["A"]["intervention_rate"] <= 1.0 and f["B"]["intervention_rate"] == 0.0
    assert raw["A"]["intervention_rate"] == 0.0 and f["A"]["clearance"]["p5"] <= f["A"]["clearance"]["median"]
    lg = evaluate.main([f"run={run}", "league=true", "episodes=6", "shield=true"])
    assert lg["compilations"] == 1 and lg["out"] == str(run / "league" / "shield")
    assert set(lg["shielded"]["verdict"]) == set(lg["verdict"])
    names = lg["players"]
    sh = lg["shielded"]
    assert sh["filtered"] == ["final actor"]
    for i in range(len(names)):  # only the final actor's filter is on: as A in its row, as B in its column
        for j in range(len(names)):
            assert (sh["intervention_A"][i][j] > 0) <= (i == 0) and (sh["intervention_B"][i][j] > 0) <= (j == 0)
            assert lg["intervention_A"][i][j] == lg["intervention_B"][i][j] == 0.0
            if i and j:  # two controllers: the filter played no part
                assert sh["P1_A"][i][j] == lg["P1_A"][i][j] and sh["collision_A"][i][j] == lg["collision_A"][i][j]
    table = (run / "league" / "shield" / "league.md").read_text()
    assert "collisions filtered" in table and "interventions" in table
    with pytest.raises(SystemExit, match="shield: not with exploit=true"):
        evaluate.main([f"run={run}", "exploit=true", "shield=true"])
    with pytest.raises(SystemExit, match="shield: true or false"):
        evaluate.main([f"run={run}", "shield=on"])
