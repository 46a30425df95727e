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
