"""configs/env.yaml stays in step with the code: `params:` equals EnvParams DEFAULTS, `static:` equals the
PursuitEnv constructor defaults, and the file builds a working env."""

import inspect
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from jaxpursuit.env import PursuitEnv
from jaxpursuit.env.params import DEFAULTS

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "env.yaml"
NOT_STATIC = {"opponent_apply", "opponent_params", "pool_size"}  # set by the code (the league), not config values


@pytest.fixture(scope="module")
def config():
    with open(CONFIG) as f:
        return yaml.safe_load(f)


def test_config_has_static_and_params_sections(config):
    """The yaml is a mapping with exactly the sections `static` and `params`, each a mapping."""
    assert set(config) == {"static", "params"}
    assert isinstance(config["static"], dict) and isinstance(config["params"], dict)


def test_params_section_equals_defaults(config):
    """Same keys as DEFAULTS, and each value equal (float tolerance; yaml lists match tuples)."""
    params = config["params"]
    assert set(params) == set(DEFAULTS), (sorted(set(params) - set(DEFAULTS)), sorted(set(DEFAULTS) - set(params)))
    mismatched = {}
    for name, default in DEFAULTS.items():
        got, want = np.asarray(params[name], np.float64), np.asarray(default, np.float64)
        if got.shape != want.shape or not np.allclose(got, want, rtol=1e-12, atol=1e-12):
            mismatched[name] = (params[name], default)
    assert not mismatched, mismatched


def test_static_section_equals_constructor_defaults(config):
    """Every constructor argument but the opponent's apply/params appears in `static` with its default."""
    sig = inspect.signature(PursuitEnv.__init__)
    defaults = {n: p.default for n, p in sig.parameters.items() if n != "self"}
    assert all(d is not inspect.Parameter.empty for d in defaults.values())
    static = config["static"]
    assert set(static) == set(defaults) - NOT_STATIC
    assert {n: defaults[n] for n in static} == static
    assert all(defaults[n] is None for n in NOT_STATIC - {"pool_size"}) and defaults["pool_size"] == 1


def test_config_builds_a_working_env(config):
    """PursuitEnv(**static).make_params(**params) validates, equals default_params, and resets."""
    env = PursuitEnv(**config["static"])
    p = env.make_params(**config["params"])
    for name in DEFAULTS:
        np.testing.assert_allclose(np.asarray(getattr(p, name)), np.asarray(getattr(env.default_params, name)))
    assert p.n_obstacles_max.dtype == jnp.int32 and p.b_mix.dtype == jnp.float32
    assert p.attack_angle == pytest.approx(math.pi / 6)
    obs, _ = jax.jit(env.reset)(jax.random.key(0), p)
    assert obs.shape == (env.obs_size,) and np.all(np.isfinite(np.asarray(obs)))


def test_the_yaml_is_the_one_source_of_the_run_config_defaults():
    """The schema holds no values (every key is MISSING, but a stage's optional keys, whose absence the
    curriculum defines), and the learners' constructor defaults equal configs/sac.yaml and crossq.yaml."""
    import dataclasses

    from omegaconf import MISSING

    from jaxpursuit.agents.constrained_sac import ConstrainedSAC
    from jaxpursuit.agents.crossq import CrossQ
    from jaxpursuit.agents.sac import SAC
    from jaxpursuit.config import schema

    optional = {"target_entropy", "collision_penalty", "reset_buffer", "env", "league", "until", "check_every"}
    for cls in (schema.ConfigSchema, schema.RunConfig, schema.TrainConfig, schema.DistConfig, schema.SACConfig,
                schema.CrossQConfig, schema.CurriculumConfig, schema.EvalConfig, schema.LeagueConfig,
                schema.EnvConfig, schema.StageConfig):
        for f in dataclasses.fields(cls):
            if cls is schema.StageConfig and f.name in optional:
                continue
            assert f.default is MISSING or f.default_factory is not dataclasses.MISSING, (cls.__name__, f.name)
    root = CONFIG.parent
    for cls, yaml_file in ((SAC, "sac.yaml"), (CrossQ, "crossq.yaml"), (CrossQ, "sac.yaml"),
                             (ConstrainedSAC, "sac.yaml")):
        with open(root / yaml_file) as f:
            values = yaml.safe_load(f)
        ctor = {n: p.default for n, p in inspect.signature(cls.__init__).parameters.items()
                if p.default is not inspect.Parameter.empty}
        shared = {n: ctor[n] for n in ctor if n in values}
        assert shared, (cls.__name__, yaml_file)
        assert {n: list(v) if isinstance(v, tuple) else v for n, v in shared.items()} == \
            {n: values[n] for n in shared}, (cls.__name__, yaml_file)
