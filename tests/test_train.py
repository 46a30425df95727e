"""The training CLI end to end on a tiny config: run directory contents, one compilation, resume
equivalence (a run cut in two equals one run), refusals that name the key, and the evaluate CLI."""

import json
import re
import shutil

import jax
import numpy as np
import pytest

from jaxpursuit import config, evaluate, train
from jaxpursuit.experiment.setup import Setup, forget_programs
from jaxpursuit.jobs import host_loop
from jaxpursuit.runs import loading
from jaxpursuit.runs.checkpoint import Checkpointer
from tests.conftest import TINY_SHAPE
from tests.test_checkpoint import flip_bits

TINY = [*TINY_SHAPE, "curriculum.stages.I.n_obstacles=[1,2]", "train.total_env_steps=128", "train.checkpoint_every=2"]
LEARNING_STARTS = 16  # TINY_SHAPE's


def tiny(tmp_path, *extra):
    return config.load([*TINY, f"run.dir={tmp_path}", *extra])


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    """One uninterrupted run of 4 chunks (checkpoints at chunks 2 and 4), the first of its shape in this
    process (its compile counts are its own)."""
    forget_programs()
    root = tmp_path_factory.mktemp("runs")
    cfg = config.load([*TINY, f"run.dir={root}", "run.name=full"])
    return cfg, host_loop.run(cfg, progress=False), root / "full"


def metric_lines(run_dir):
    lines = [json.loads(s) for s in (run_dir / "metrics.jsonl").read_text().splitlines()]
    return [{k: v for k, v in r.items() if k not in host_loop.TIMING_KEYS} for r in lines]


def tb_scalars(log_dir):
    """{tag: [(step, value), ...]} as TensorBoard's own reader sees a run's event files."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(log_dir), size_guidance={"scalars": 0})
    events.Reload()
    return {tag: [(e.step, e.value) for e in events.Scalars(tag)] for tag in events.Tags()["scalars"]}


def assert_logged(scalars, record, prefix, step):
    """Every number of `record` (nested dicts and lists, its per-seed part aside) once, at `step`."""
    from jaxpursuit.runs.loggers import scalars as numbers

    expected = dict(numbers(record, prefix))
    assert expected
    for tag, value in expected.items():
        at_step = [v for s, v in scalars[tag] if s == step]
        assert at_step == [pytest.approx(value, rel=1e-6, abs=1e-6)], (tag, step, at_step)


def final_state(cfg, run_dir):
    setup = Setup.create(cfg)
    restored = loading.restore(setup, Checkpointer(run_dir / "checkpoints"), None)
    runner, meta = restored.runner, restored.meta
    return runner, meta


def assert_same_state(a, b):
    """Two runners equal leaf by leaf, to the bit (keys by their data)."""
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        if jax.numpy.issubdtype(x.dtype, jax.dtypes.prng_key):
            x, y = jax.random.key_data(x), jax.random.key_data(y)
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_run_writes_its_directory_and_compiles_once(full_run):
    cfg, summary, run_dir = full_run
    assert summary["compilations"]["train_chunk"] == 1 and summary["complete"]
    assert summary["env_steps"] == 128 and summary["updates"] == 128 // 4 - LEARNING_STARTS // 4 + 1
    for k in ("compile_s", "wall_time_s", "env_steps_per_s", "updates_per_s"):
        assert summary[k] > 0
    assert json.loads((run_dir / "summary.json").read_text()) == summary
    (end,) = summary["stage_ends"]  # when the stage ended, kept apart from its record
    assert end["name"] == "I" and 0 < end["wall_s"] <= summary["wall_time_s"]
    assert (end["env_steps"], end["updates"]) == (summary["env_steps"], summary["updates"])
    (stage,) = summary["stages"]
    assert stage["name"] == "I" and stage["env_steps"] == 128
    ev = stage["eval"]
    assert ev["episodes"] == 4 and set(ev) >= {"A", "B", "ties"}
    assert set(ev["A"]) == {"time_ratio", "episode_ratio", "collision_rate", "mean_return", "win_rate", "capture_rate",
                            "clearance", "intervention_rate"}
    assert set(ev["B"]) == {"time_ratio", "episode_ratio", "collision_rate", "win_rate", "capture_rate", "clearance",
                            "intervention_rate"}
    assert ev["A"]["time_ratio"] + ev["B"]["time_ratio"] + ev["ties"]["time_ratio"] == pytest.approx(1.0)
    assert json.loads((run_dir / "eval.json").read_text()) == ev
    assert json.loads((run_dir / "results.json").read_text()) == summary["stages"]
    assert "| I | Car A |" in (run_dir / "results.md").read_text()
    assert config.load(base=run_dir / "config.yaml") == cfg
    lines = metric_lines(run_dir)
    assert [r["chunk"] for r in lines] == [1, 2, 3, 4] and lines[-1]["env_steps"] == 128
    assert all(np.isfinite(v) for r in lines for v in r.values() if isinstance(v, float))
    assert Checkpointer(run_dir / "checkpoints").latest_step() == 4


def test_resumed_run_equals_uninterrupted_run(full_run, fresh_programs, tmp_path):
    cfg_full, summary_full, dir_full = full_run
    cfg = tiny(tmp_path, "run.name=cut", "train.log=[jsonl,tensorboard]")
    cut = host_loop.run(cfg, stop_after_chunks=3, progress=False)  # chunk 3 runs but only chunk 2 is checkpointed
    assert not cut["complete"] and Checkpointer(tmp_path / "cut" / "checkpoints").latest_step() == 2
    with open(tmp_path / "cut" / "metrics.jsonl", "a") as f:
        f.write('{"chunk": 4, "half a li')  # as if killed mid-write
    resumed = host_loop.run(config.training_config([*TINY, f"run.dir={tmp_path}", "run.name=cut", "resume=true"]),
                        progress=False)
    assert resumed["complete"] and resumed["env_steps"] == summary_full["env_steps"]
    # XLA's count over both sessions: the resume, in the same process, ran the chunk the cut run compiled
    assert resumed["sessions"] == 2
    assert resumed["compilations"]["train_chunk"] == cut["compilations"]["train_chunk"] == 1
    assert resumed["updates"] == summary_full["updates"] and resumed["stages"] == summary_full["stages"]
    assert metric_lines(tmp_path / "cut") == metric_lines(dir_full)
    # TensorBoard holds every scalar of every metrics line once, at its env step: chunk 3, logged before
    # the stop and again after the resume, was dropped from the first session's events (purge_step).
    scalars = tb_scalars(tmp_path / "cut" / "tb")
    for rec in map(json.loads, (tmp_path / "cut" / "metrics.jsonl").read_text().splitlines()):
        assert_logged(scalars, {k: v for k, v in rec.items() if k != "stage"}, "train", rec["env_steps"])
    assert_logged(scalars, resumed["stages"][0]["eval"], "eval/I", 128)
    assert len(scalars["train/mean_return"]) == 4
    a, meta_a = final_state(cfg_full, dir_full)
    b, meta_b = final_state(cfg, tmp_path / "cut")
    assert_same_state(a, b)
    assert meta_a["chunk"] == meta_b["chunk"] == 4


def test_a_complete_run_resumed_with_a_larger_budget_trains_on_to_it(full_run, fresh_programs, tmp_path):
    """train.total_env_steps raised on the resume of a complete run: its stage trains on (a session cut on
    the way leaves no record of the old end), and the run ends as the one trained to the larger budget
    from the start (state, records, metrics); a resume that raises nothing trains nothing."""
    cfg_full, summary_full, dir_full = full_run
    short = host_loop.run(tiny(tmp_path, "run.name=short", "train.total_env_steps=64"), progress=False)
    assert short["complete"] and short["env_steps"] == 64 and short["stages"][0]["env_steps"] == 64

    def resume(**cut):
        return host_loop.run(config.training_config([*TINY, f"run.dir={tmp_path}", "run.name=short", "resume=true"]),
                             progress=False, **cut)

    cut = resume(stop_after_chunks=3)
    assert not cut["complete"] and cut["stages"] == []
    assert json.loads((tmp_path / "short" / "results.json").read_text()) == []
    assert not (tmp_path / "short" / "eval.json").exists()
    resumed = resume()
    assert resumed["complete"] and resumed["env_steps"] == 128 and resumed["sessions"] == 2
    assert resumed["updates"] == summary_full["updates"] and resumed["stages"] == summary_full["stages"]
    assert [e["env_steps"] for e in resumed["stage_ends"]] == [128]
    assert json.loads((tmp_path / "short" / "results.json").read_text()) == summary_full["stages"]
    assert metric_lines(tmp_path / "short") == metric_lines(dir_full)
    a, _ = final_state(cfg_full, dir_full)
    b, _ = final_state(cfg_full, tmp_path / "short")
    assert_same_state(a, b)
    again = resume()
    assert again["env_steps"] == 128 and again["sessions"] == 3 and again["stages"] == summary_full["stages"]


def test_overwrite_replaces_the_jobs_files_and_nothing_else(full_run, tmp_path):
    """overwrite=true: a fresh run where a run was (its checkpoints, metrics and an evaluation's folder gone,
    a file of the user's kept), or where only an evaluation wrote; never together with resume=true."""
    run_dir = tmp_path / "again"
    shutil.copytree(full_run[2], run_dir)
    (run_dir / "evaluate").mkdir()
    (run_dir / "evaluate" / "eval.json").write_text("{}")
    (run_dir / "notes.txt").write_text("mine")
    with open(run_dir / "metrics.jsonl", "a") as f:
        f.write('{"chunk": 99}\n')
    args = [*TINY, f"run.dir={tmp_path}", "run.name=again"]
    with pytest.raises(SystemExit, match=r"^config error: overwrite: .*resume=true"):
        train.main([*args, "resume=true", "overwrite=true"])
    with pytest.raises(SystemExit, match=r"^config error: overwrite: true or false"):
        train.main([*args, "overwrite=yes"])
    summary = train.main([*args, "overwrite=true"])
    assert summary["complete"] and summary["sessions"] == 1  # a fresh run, not the copied one resumed
    assert metric_lines(run_dir) == metric_lines(full_run[2])  # the extra line went with the old metrics
    assert (run_dir / "notes.txt").read_text() == "mine" and not (run_dir / "evaluate").exists()
    only_eval = tmp_path / "policy-x"
    (only_eval / "evaluate").mkdir(parents=True)
    with pytest.raises(SystemExit, match=r"holds another job's files \(evaluate/\).*overwrite=true"):
        train.main([*TINY, f"run.dir={tmp_path}", "run.name=policy-x"])
    assert train.main([*TINY, f"run.dir={tmp_path}", "run.name=policy-x", "overwrite=true"])["complete"]


def test_existing_run_needs_resume_and_resume_keeps_the_config(full_run):
    cfg, _, run_dir = full_run
    with pytest.raises(config.ConfigError, match="run.name"):
        host_loop.run(cfg, progress=False)
    with pytest.raises(SystemExit, match=r"^config error: run.name: \S+full already holds a run; pass resume=true"):
        train.main([*TINY, f"run.dir={run_dir.parent}", "run.name=full"])  # one line from the CLI, no traceback
    base = [*TINY, f"run.dir={run_dir.parent}", "run.name=full", "resume=true"]
    with pytest.raises(SystemExit, match="train.num_envs"):
        train.main([*base, "train.num_envs=8"])
    # Only the keys the run was made with count: a resume that names nothing else keeps them.
    resolved = config.training_config([f"run.dir={run_dir.parent}", "run.name=full", "resume=true"])
    assert resolved.train.num_envs == 4 and list(resolved.sac.hidden) == [16, 16]


def test_evaluate_cli_writes_eval_json(full_run):
    _, summary, run_dir = full_run
    trained = (run_dir / "eval.json").read_text()
    record = evaluate.main([f"run={run_dir}", "episodes=4"])
    saved = json.loads((run_dir / "evaluate" / "eval.json").read_text())  # its own folder in the run's directory
    assert saved == record and record["checkpoint"] == 4
    assert (run_dir / "eval.json").read_text() == trained  # training's own record is left as it was
    # The same checkpoint, episodes and seed as the end-of-stage evaluation give the same record.
    end_of_stage = summary["stages"][0]["eval"]
    assert {k: record[k] for k in ("A", "B", "ties")} == {k: end_of_stage[k] for k in ("A", "B", "ties")}
    with pytest.raises(SystemExit, match="run"):
        evaluate.main(["episodes=4"])
    # From starts with a certified way out: a record of its own, in `out` alone, that says so
    with pytest.raises(SystemExit, match="start_check: needs out"):
        evaluate.main([f"run={run_dir}", "episodes=4", "start_check=true"])
    checked = evaluate.main([f"run={run_dir}", "episodes=4", "start_check=true", f"out={run_dir / 'checked.json'}"])
    assert checked["start_check"] and not record["start_check"]
    assert not checked["compilations"].get("evaluate_policy")  # a value: the same program, no compilation more
    assert json.loads((run_dir / "evaluate" / "eval.json").read_text()) == saved


def test_seeds_train_side_by_side_in_one_program(full_run, fresh_programs, tmp_path):
    """seeds=2 runs seeds 0 and 1 as one vmapped program: one compilation, per-seed metrics and a record
    of mean and spread; seed 0 follows the one-seed run of seed 0, and seed 1 starts from the key of a
    one-seed run of seed 1 (the vmapped program is the same for every seed)."""
    _, summary_0, dir_0 = full_run
    cfg = tiny(tmp_path, "seeds=2", "train.log=[tensorboard]")
    assert cfg.run.name == "stageI-seeds0-1"
    summary = host_loop.run(cfg, progress=False)
    assert summary["compilations"]["train_chunk"] == 1 and summary["seeds"] == 2 and summary["env_steps"] == 128
    ev = summary["stages"][0]["eval"]
    assert ev["seeds"] == 2 and len(ev["per_seed"]) == 2 and ev["episodes"] == 4
    ratios = [r["A"]["time_ratio"] for r in ev["per_seed"]]
    assert ev["A"]["time_ratio"] == pytest.approx(np.mean(ratios))
    assert ev["spread"]["A"]["time_ratio"] == pytest.approx(np.std(ratios, ddof=1))  # the sample sd
    assert "±" in (tmp_path / cfg.run.name / "results.md").read_text()
    lines = metric_lines(tmp_path / cfg.run.name)
    for rec, one in zip(lines, metric_lines(dir_0), strict=True):
        for k in ("episodes", "collisions_A", "mean_return", "critic_loss", "alpha"):
            assert rec["per_seed"][k][0] == pytest.approx(one[k], rel=1e-3, abs=1e-4), (rec["chunk"], k)
    assert ev["per_seed"][0]["A"]["time_ratio"] == pytest.approx(summary_0["stages"][0]["eval"]["A"]["time_ratio"],
                                                                 abs=1e-6)
    # Seed i of the program is the run of seed + i: the same key a one-seed run of seed=1 starts from.
    keys = Setup.create(cfg).keys()
    one_seed = Setup.create(tiny(tmp_path, "seed=1")).keys()
    np.testing.assert_array_equal(jax.random.key_data(keys[1]), jax.random.key_data(one_seed[0]))
    assert rec["per_seed"]["critic_loss"][0] != rec["per_seed"]["critic_loss"][1]
    record = evaluate.main([f"run={tmp_path / cfg.run.name}", "episodes=4"])
    assert record["per_seed"] == ev["per_seed"]
    # TensorBoard: each seed its own run (tb/seed0, tb/seed1) with its own values, the means in tb/
    tb = tmp_path / cfg.run.name / "tb"
    raw = [json.loads(line) for line in (tmp_path / cfg.run.name / "metrics.jsonl").read_text().splitlines()]
    for i in range(2):
        scalars = tb_scalars(tb / f"seed{i}")
        for rec in raw:
            assert_logged(scalars, {k: v[i] for k, v in rec["per_seed"].items()}, "train", rec["env_steps"])
        assert_logged(scalars, ev["per_seed"][i], "eval/I", 128)
    means = tb_scalars(tb)
    assert_logged(means, {k: v for k, v in raw[-1].items() if k not in ("stage", "per_seed")}, "train", 128)
    assert_logged(means, ev, "eval/I", 128)  # the means and, under eval/I/spread, the sample sds


def test_evaluation_takes_another_opponent_and_scene(full_run):
    cfg, _, run_dir = full_run
    wide = [*TINY, "env.max_obstacles=20"]
    with pytest.raises(config.ConfigError, match="eval.scene"):
        config.load([*wide, "eval.scene=IX"])
    with pytest.raises(config.ConfigError, match="eval.b_mix"):
        config.load([*wide, "eval.b_mix=[0,0,1]"])
    with pytest.raises(config.ConfigError, match="eval.*n_obstacles_max must be <= max_obstacles=2"):
        config.load([*TINY, "env.max_obstacles=2", "eval.scene=IV"])  # IV's up to 15 obstacles do not fit 2 slots
    setup = Setup.create(config.load([*wide, "eval.scene=IV", "eval.b_mix=[0,0,1,0]"]))
    p = setup.stages[0].eval_params
    assert (int(p.n_obstacles_min), int(p.n_obstacles_max)) == (8, 15) and float(p.start_size) == 60.0
    np.testing.assert_array_equal(np.asarray(p.b_mix), [0, 0, 1, 0])
    assert float(setup.stages[0].env_params.start_size) == 30.0  # training keeps the stage's own
    own = evaluate.main([f"run={run_dir}", "episodes=4"])
    other = evaluate.main([f"run={run_dir}", "episodes=4", "b_mix=[0,0,1,0]"])
    assert own["A"] != other["A"]


def test_resume_refuses_a_checkpoint_of_another_config_or_a_damaged_one_in_one_line(full_run, tmp_path):
    """Before compiling: a run directory whose config.yaml no longer fits its checkpoints (here a
    wider network), and one whose latest checkpoint has a byte changed on disk. A run directory
    copied under another name resumes (run.dir and run.name may change)."""
    _, _, run_dir = full_run
    other = tmp_path / "wider"
    shutil.copytree(run_dir, other)
    saved = other / "config.yaml"
    saved.write_text(saved.read_text().replace("- 16\n  - 16", "- 32\n  - 32"))
    with pytest.raises(SystemExit, match=r"^checkpoint error: checkpoint \S+wider/checkpoints/4 was written by "
                                         r"another config: \S+ is float32\[1, 16, \d+\] there and "
                                         r"float32\[1, 32, \d+\] here \(network sizes[^\n]*$"):
        train.main([f"run.dir={tmp_path}", "run.name=wider", "resume=true"])
    damaged = tmp_path / "damaged"
    shutil.copytree(run_dir, damaged)
    flip_bits(damaged / "checkpoints" / "4")  # orbax reads most such damage back silently; the checksums see it
    one_line = r"^checkpoint error: checkpoint \S+damaged/checkpoints/4 is truncated or corrupted [^\n]+/2\)$"
    with pytest.raises(SystemExit, match=one_line):
        train.main([f"run.dir={tmp_path}", "run.name=damaged", "resume=true"])
    # The evaluation reads the actor alone: refused where the damage hit its arrays, and otherwise (the
    # arrays it read pass their checksums) the very record of the undamaged run
    try:
        record = evaluate.main([f"run={damaged}", "episodes=4", f"out={tmp_path / 'damaged.json'}"])
    except SystemExit as e:
        assert re.match(one_line, str(e)), str(e)
    else:
        intact = evaluate.main([f"run={run_dir}", "episodes=4", f"out={tmp_path / 'intact.json'}"])
        assert {k: v for k, v in record.items() if k != "compilations"} == {
            k: v for k, v in intact.items() if k != "compilations"}
    shutil.rmtree(damaged / "checkpoints" / "4")  # as the message says: resumes from chunk 2
    resumed = host_loop.run(config.training_config([f"run.dir={tmp_path}", "run.name=damaged", "resume=true"]),
                           progress=False)
    assert resumed["complete"] and resumed["env_steps"] == 128


@pytest.mark.parametrize("order", ["evaluate then train", "train then evaluate"])
def test_a_policys_evaluation_and_a_training_run_never_write_over_each_other(order, tmp_path, monkeypatch):
    """The shipped policy's evaluation goes to runs/policy-stageall-seed0/, never into the training run
    that `train stage=all seed=0` makes (runs/stageall-seed0/), in either order; a training run asked to
    start where an evaluation wrote, or an evaluation asked to write where a training run lives, is
    refused in one line naming the path and the key that writes elsewhere."""
    monkeypatch.chdir(tmp_path)  # evaluate's default folder is runs/ of the working directory
    run = [*TINY, "run.dir=runs", "run.name=stageall-seed0"]

    def evaluate_shipped():
        return evaluate.main(["run=shipped", "episodes=4"])  # where it writes is the test, not its 100 episodes

    steps = [lambda: evaluate_shipped(), lambda: train.main(run)]
    for step in steps if order == "evaluate then train" else steps[::-1]:
        step()
    home = tmp_path / "runs" / "policy-stageall-seed0"
    assert sorted(p.name for p in home.iterdir()) == ["evaluate"] and (home / "evaluate" / "eval.json").exists()
    own = tmp_path / "runs" / "stageall-seed0"
    assert (own / "config.yaml").exists() and not (own / "evaluate").exists()
    with pytest.raises(SystemExit, match=r"^config error: run.name: runs/policy-stageall-seed0 holds another job's "
                                         r"files \(evaluate/\); pass another run.name"):
        train.main([*TINY, "run.dir=runs", "run.name=policy-stageall-seed0"])
    shutil.rmtree(home)
    train.main([*TINY, "run.dir=runs", "run.name=policy-stageall-seed0", "train.total_env_steps=32"])
    with pytest.raises(SystemExit, match=r"^config error: out: runs/policy-stageall-seed0 holds a training run, "
                                         r"where the evaluation of the policy .* would write; pass out="):
        evaluate_shipped()
