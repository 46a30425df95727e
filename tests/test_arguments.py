"""The small CLIs' key=value parser: unknown keys, missing required ones and non-integers name the key."""

import pytest

from jaxpursuit import evaluate, export, plotting, policy
from jaxpursuit.config import arguments


def test_parse_takes_known_keys_and_names_the_bad_one():
    assert arguments.parse(["run=a", "seed=3"], ("run", "seed"), "usage", required=("run",), ints=("seed",)) == {
        "run": "a", "seed": "3"}
    with pytest.raises(SystemExit, match="usage; bad argument 'colour=red'"):
        arguments.parse(["colour=red"], ("run",), "usage")
    with pytest.raises(SystemExit, match="bad argument 'run'"):
        arguments.parse(["run"], ("run",), "usage")
    with pytest.raises(SystemExit, match="run and out are required"):
        arguments.parse([], ("run", "out"), "usage", required=("run", "out"))
    with pytest.raises(SystemExit, match="seed: a whole number, got 'x'"):
        arguments.parse(["seed=x"], ("seed",), "usage", ints=("seed",))


@pytest.mark.parametrize("main, argv, match", [
    (evaluate.main, ["run=r", "episodes=ten"], "episodes: a whole number"),
    (export.main, ["run=r"], "out is required"),
    (policy.main, ["run=r", "out=o", "checkpoint=last"], "checkpoint: a whole number"),
    (plotting.main, ["out=x.png"], "runs is required"),
])
def test_each_cli_refuses_before_doing_anything(main, argv, match):
    with pytest.raises(SystemExit, match=match):
        main(argv)


def example(name: str):
    """An example script (examples/ is no package) as a module."""
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"example_{name}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # where its dataclasses look themselves up
    spec.loader.exec_module(module)
    return module


def mains():
    from jaxpursuit import train
    from jaxpursuit.report import __main__ as report

    return {"train": train.main, "evaluate": evaluate.main, "export": export.main, "policy": policy.main,
            "plotting": plotting.main, "report": report.main}


@pytest.mark.parametrize("flag", ["--help", "-h"])
@pytest.mark.parametrize("name", ["train", "evaluate", "export", "policy", "plotting", "report", "sb3_sac",
                                  "ippo_jaxmarl"])
def test_every_cli_and_example_answers_help_with_exit_0(name, flag, capfd):
    main = mains()[name] if name in mains() else example(name).main
    with pytest.raises(SystemExit) as done:
        main([flag])
    assert done.value.code == 0 and "usage" in capfd.readouterr().out.lower()


def test_train_help_lists_every_key_with_its_default_and_a_meaning(capsys):
    """The list is made from configs/*.yaml's values and comments: every key of the config, once."""
    from jaxpursuit import config, train
    from jaxpursuit.config import keys

    with pytest.raises(SystemExit):
        train.main(["--help"])
    lines = capsys.readouterr().out.splitlines()
    listed = [line.split()[0].split("=", 1)[0] for line in lines if line.startswith("  ")]
    flat = config.flat(config.as_dict(config.defaults()))
    assert listed == list(flat)
    rows = {k.key: k for k in keys.keys()}
    assert all(rows[key].meaning for key in flat), [key for key in flat if not rows[key].meaning]
    assert "  env.k1=2.5 " in "\n".join(lines) and "I1 weight" in rows["env.k1"].meaning
    assert rows["curriculum.stages.VI.env.k_rel"].meaning.startswith("stage VI's own env.k_rel: weight of B's")


def test_print_config_prints_the_resolved_config_and_compiles_nothing(capsys):
    import yaml
    from conftest import backend_compilations

    from jaxpursuit import config, train
    from jaxpursuit.experiment.compile_counter import PROGRAMS

    with backend_compilations() as compiles:
        train.main(["stage=all", "seed=3", "print_config=true"])
    printed = capsys.readouterr().out
    assert yaml.safe_load(printed) == config.as_dict(config.load(["stage=all", "seed=3"]))
    # validation casts the env's values on the host (a few tiny convert ops); no program of a run is built
    assert not [c for c in compiles if any(p in c for p in PROGRAMS)], compiles
    with pytest.raises(SystemExit, match="print_config: true or false"):
        train.main(["print_config=yes"])


def test_the_ippo_examples_old_flags_still_work_with_a_notice(capsys):
    ippo = example("ippo_jaxmarl")
    assert ippo.from_flags(["--seed", "1", "--summarise", "a.json", "b.json", "--out=x.json", "stage=II"]) == [
        "seed=1", "summarise=a.json,b.json", "out=x.json", "stage=II"]
    assert "note: --seed is now seed=" in capsys.readouterr().err
    args = ippo.parse_args(["seed=2"])
    assert args.seed == 2 and args.out == "runs/examples/ippo_jaxmarl-seed{seed}.json" and args.summarise is None
    with pytest.raises(SystemExit, match="bad argument 'colour=red'"):
        ippo.parse_args(["colour=red"])
    with pytest.raises(SystemExit, match="bad argument 'colour=red'"):
        example("sb3_sac").main(["colour=red"])


@pytest.mark.parametrize("given", ["[0,0,1,0]", "0,0,1,0"])
def test_evaluate_takes_b_mix_as_train_spells_it_and_the_old_bare_list_with_a_notice(given, monkeypatch, capsys):
    from jaxpursuit.jobs import eval_record

    seen = {}
    monkeypatch.setattr(eval_record, "evaluate_run", lambda run, overrides, *a: seen.setdefault("o", overrides) and {})
    monkeypatch.setattr(evaluate.tables, "format_record", lambda record: "")
    evaluate.main(["run=r", f"b_mix={given}"])
    assert seen["o"] == ["eval.b_mix=[0,0,1,0]"]
    assert ("note: b_mix=0,0,1,0 is now b_mix=[0,0,1,0]" in capsys.readouterr().err) == (given == "0,0,1,0")
