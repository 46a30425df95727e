"""Hypothesis-generated configs: every bad one (wrong types, negative or zero sizes, inverted ranges,
unknown keys, stages that don't exist, a buffer smaller than a batch), mixed among valid overrides,
is refused by `config.load` and the training CLI with a one-line error naming the key, before any
compilation; every valid one builds its env, agent and stages and traces its program without error."""

from unittest import mock

import jax
import pytest
from conftest import backend_compilations
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxpursuit import config, train
from jaxpursuit.experiment.setup import Setup
from jaxpursuit.jobs import host_loop

DEFAULT = config.load([])
FLAT = config.flat(DEFAULT)
NAMES = {part for k in FLAT for part in k.split(".")}
STAGES = list(DEFAULT.curriculum.stages)
SIZES = ["seeds", "train.num_envs", "train.buffer_size", "train.iters_per_chunk", "train.checkpoint_every",
         "train.keep_checkpoints", "train.updates_per_iter", "sac.batch_size", "eval.episodes", "env.n_rays",
         "env.max_steps", "curriculum.stage_env_steps", "train.total_env_steps"]
RANGES = [("env.a_min", "env.a_max"), ("env.delta_min", "env.delta_max"), ("env.v_min", "env.v_max"),
          ("env.x_min", "env.x_max"), ("env.y_min", "env.y_max"), ("env.v_init_min", "env.v_init_max"),
          ("env.b_speed_min", "env.b_speed_max")]
INTS = [k for k, v in FLAT.items() if type(v) is int]
FLOATS = [k for k, v in FLAT.items() if type(v) is float]
LISTS = [k for k, v in FLAT.items() if isinstance(v, list)]


def key_and(keys, values):
    return st.tuples(st.sampled_from(keys), values).map(lambda kv: ([f"{kv[0]}={kv[1]}"], (kv[0],)))


wrong_types = st.one_of(
    key_and(INTS, st.sampled_from(["abc", "2.5", "[1,2]", "true", "''"])),
    key_and(FLOATS, st.sampled_from(["abc", "[1.0]", "true", "{a: 1}"])),
    key_and(LISTS, st.sampled_from(["abc", "3", "{a: 1}"])),
)
non_positive_sizes = key_and(SIZES, st.integers(-10**9, 0))
inverted_ranges = st.one_of(
    st.tuples(st.sampled_from(STAGES), st.sampled_from(["n_obstacles", "obstacle_size"]), st.integers(2, 9),
              st.integers(1, 9)).map(lambda a: (["stage=all", f"curriculum.stages.{a[0]}.{a[1]}=[{a[2] + a[3]},"
                                                 f"{a[2]}]"], (f"curriculum.stages.{a[0]}",))),
    st.tuples(st.sampled_from(RANGES), st.floats(-5, 5), st.floats(0.5, 5)).map(
        lambda a: ([f"{a[0][0]}={a[1] + a[2]}", f"{a[0][1]}={a[1]}"], (a[0][0].split(".")[1], a[0][1].split(".")[1]))),
)
identifiers = st.from_regex(r"[a-z][a-z0-9_]{0,11}", fullmatch=True).filter(lambda n: n not in NAMES)
unknown_keys = st.tuples(st.sampled_from(["", "train.", "sac.", "env.", "eval.", "run.", "dist.", "curriculum."]),
                         identifiers).map(lambda a: ([f"{a[0]}{a[1]}=1"], (f"{a[0]}{a[1]}",)))
stage_names = st.from_regex(r"[A-Za-z0-9]{1,5}", fullmatch=True).filter(lambda n: n not in STAGES and n != "all")
missing_stages = st.one_of(
    stage_names.map(lambda n: ([f"stage={n}"], ("stage",))),
    st.tuples(st.sampled_from(STAGES), stage_names).map(lambda a: ([f"stage={a[0]}..{a[1]}"], ("stage",))),
    stage_names.map(lambda n: ([f"eval.scene={n}"], ("eval.scene",))),
)
small_buffers = st.integers(16, 4096).flatmap(
    lambda b: st.integers(b + 1, 4 * b + 100).map(
        lambda n: ([f"train.buffer_size={b}", f"sac.batch_size={n}"], ("sac.batch_size",))))
BAD = st.one_of(wrong_types, non_positive_sizes, inverted_ranges, unknown_keys, missing_stages, small_buffers)

# Valid overrides (small sizes, so that tracing the program stays quick), also the noise around a bad one.
VALID = st.fixed_dictionaries({}, optional={
    "seed": st.integers(0, 2**31), "train.num_envs": st.sampled_from([1, 2, 4, 16]),
    "train.iters_per_chunk": st.integers(1, 64), "train.learning_starts": st.integers(0, 1000),
    "train.buffer_size": st.integers(256, 5000), "sac.batch_size": st.integers(1, 16),  # default batch 256 fits
    "sac.hidden": st.lists(st.integers(1, 64), min_size=1, max_size=3).map(lambda h: "[" + ",".join(map(str, h)) + "]"),
    "sac.lr": st.floats(1e-6, 1.0), "sac.gamma": st.floats(0.0, 0.999), "sac.tau": st.floats(1e-4, 1.0),
    "env.max_obstacles": st.integers(17, 24), "env.n_rays": st.integers(1, 12), "env.k1": st.floats(0.0, 10.0),
    "env.obs_mode": st.sampled_from(["egocentric", "paper"]), "eval.episodes": st.integers(1, 200),
    "curriculum.stages.III.n_obstacles": st.integers(0, 6).map(lambda lo: f"[{lo},{lo + 4}]"),
}).map(lambda d: [f"{k}={v}" for k, v in d.items()])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(noise=VALID, bad=BAD)
def test_every_bad_config_is_one_line_naming_its_key_before_compiling(noise, bad):
    overrides, keys = bad
    with backend_compilations() as compiles:
        with pytest.raises(config.ConfigError) as err:
            config.load([*noise, *overrides])  # the bad ones last: a later override of the same key would win
        message = str(err.value)
        assert "\n" not in message and any(k in message for k in keys), (overrides, message)
        # The CLI says the same in one line, and never starts the run.
        with mock.patch.object(host_loop, "run", side_effect=AssertionError("a bad config reached host_loop.run")):
            with pytest.raises(SystemExit) as cli:
                train.main([*noise, *overrides])
        assert str(cli.value) == f"config error: {message}"
    assert not compiles


@settings(max_examples=4, deadline=None)
@given(overrides=VALID)
def test_every_valid_config_builds_and_traces(overrides):
    cfg = config.load(["stage=all", *overrides])
    setup = Setup.create(cfg)
    programs = setup.programs()
    init, chunk = programs.init, programs.chunk
    runner = jax.eval_shape(init, setup.keys(), setup.stages[0].env_params)
    stage = setup.stages[-1]
    jax.eval_shape(chunk, runner, stage.env_params, stage.league, stage.hyper, 1)
