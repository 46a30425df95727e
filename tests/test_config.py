"""jaxpursuit.config: defaults load, every documented key overrides, bad input names its key before compiling."""

import inspect

import jax
import numpy as np
import pytest
from conftest import backend_compilations, small_env
from omegaconf import OmegaConf

from jaxpursuit import config
from jaxpursuit.env import PursuitEnv
from jaxpursuit.env.params import DEFAULTS
from jaxpursuit.experiment import factories
from jaxpursuit.experiment.setup import Setup


def test_defaults_load_and_build():
    cfg = config.load()
    assert cfg.stage == "I" and cfg.run.name == "stageI-seed0" and cfg.run.dir == "runs"
    assert list(cfg.sac.hidden) == [256, 256] and cfg.sac.target_policy is False
    env = factories.make_env(cfg.env)
    assert env.max_obstacles == 20
    params = factories.make_env_params(cfg.env, env)
    assert float(params.k1) == pytest.approx(DEFAULTS["k1"])
    assert float(factories.make_hyper(cfg.sac, env).target_entropy) == -2.0  # -|A|


@pytest.mark.parametrize("arg, path, value", [
    ("stage=I", "stage", "I"), ("seed=3", "seed", 3), ("run.name=demo", "run.name", "demo"),
    ("run.dir=/tmp/x", "run.dir", "/tmp/x"), ("resume=true", "resume", True),
    ("train.num_envs=1024", "train.num_envs", 1024), ("train.total_env_steps=1e6", "train.total_env_steps", 10**6),
    ("train.updates_per_iter=4", "train.updates_per_iter", 4), ("train.learning_starts=0", "train.learning_starts", 0),
    ("train.checkpoint_every=3", "train.checkpoint_every", 3), ("sac.batch_size=1024", "sac.batch_size", 1024),
    ("sac.hidden=[64,32,16]", "sac.hidden", [64, 32, 16]), ("sac.lr=1e-3", "sac.lr", 1e-3),
    ("env.k1=2.0", "env.k1", 2.0), ("curriculum.stages.I.b_mix=[1,0,0,0]", "curriculum.stages.I.b_mix", [1, 0, 0, 0]),
    ("env.max_obstacles=8", "env.max_obstacles", 8), ("env.b_speed_max=6", "env.b_speed_max", 6.0),
    ("curriculum.stages.II.env_steps=1000", "curriculum.stages.II.env_steps", 1000),
    ("curriculum.stage_env_steps=5000", "curriculum.stage_env_steps", 5000),
])
def test_documented_keys_override(arg, path, value):
    cfg = config.load([arg])
    got = config.flat(cfg)[path]
    assert got == value


def test_run_name_follows_stage_and_seed():
    assert config.load(["seed=7"]).run.name == "stageI-seed7"


def test_env_overrides_reach_env_and_params():
    cfg = config.load(["env.max_obstacles=8", "env.n_rays=3", "env.d0=4.0", "env.b_speed_max=6"])
    env = factories.make_env(cfg.env)
    params = factories.make_env_params(cfg.env, env)
    assert (env.max_obstacles, env.n_rays) == (8, 3)
    assert float(params.d0) == 4.0 and float(params.b_speed_max) == 6.0


@pytest.mark.parametrize("args, key", [
    (["train.foo=1"], "train.foo"), (["bogus=1"], "bogus"), (["env.not_a_field=1"], "env.not_a_field"),
    (["train.num_envs=abc"], "train.num_envs"), (["train.num_envs=2.5"], "train.num_envs"),
    (["sac.hidden=7"], "sac.hidden"), (["resume=maybe"], "resume"),
    (["train.num_envs=0"], "train.num_envs"), (["train.num_envs=-4"], "train.num_envs"),
    (["sac.batch_size=0"], "sac.batch_size"),
    (["sac.batch_size=512", "train.buffer_size=256"], "sac.batch_size"),
    (["train.learning_starts=2000", "train.total_env_steps=1000"], "train.learning_starts"),
    (["train.num_envs=64", "train.buffer_size=32", "sac.batch_size=16"], "train.num_envs"),
    (["sac.hidden=[]"], "sac.hidden"), (["sac.hidden=[64,0]"], "sac.hidden"), (["sac.lr=0"], "sac.lr"),
    (["sac.gamma=1.5"], "sac.gamma"), (["sac.tau=0"], "sac.tau"), (["eval.episodes=0"], "eval.episodes"),
    (["stage=IX"], "stage"), (["run.name=a/b"], "run.name"),
    (["env.dt=-0.1"], "env.dt"), (["env.n_obstacles_max=30"], "env.n_obstacles_max"),
    (["env.b_mix=[0,0,0,1]"], "env.b_mix"), (["env.b_mix=[1,0]"], "env.b_mix"),
    (["env.max_obstacles=10", "stage=V", "curriculum.init_from=runs/x"], "curriculum.stages.V"),  # V needs 17
    (["curriculum.stages.II.n_obstacles=[2,30]", "stage=I..II"], "curriculum.stages.II"),
    (["stage=II"], "curriculum.init_from"), (["curriculum.init_from=runs/x"], "curriculum.init_from"),
    (["curriculum.stages.II.n_obstacles=[2]", "stage=all"], "curriculum.stages.II.n_obstacles"),
    (["curriculum.stages.III.b_mix=[1,0,0,-1]", "stage=I..III"], "curriculum.stages.III"),
    (["stage=II..VII"], "stage"), (["stage=IV..II"], "stage"),
    (["stage=all", "train.total_env_steps=1000"], "train.total_env_steps"),
    (["env.max_steps=0"], "env.max_steps"), (["env.obs_mode=pixels"], "obs_mode"), (["noequals"], "noequals"),
    (["env.n_rays=0"], "env.n_rays"),
    # the league: sizes, weights, member names, the snapshot period, a Table 4 stage
    (["league.max_snapshots=0"], "league.max_snapshots"), (["league.max_snapshots=-2"], "league.max_snapshots"),
    (["league.snapshots=0"], "league.snapshots"), (["league.snapshots=9"], "league.snapshots"),  # max 8
    (["league.max_snapshots=4", "league.snapshots=5"], "league.snapshots"),
    (["league.anchors.random=-1"], "league.anchors.random"),
    (["league.anchors.evasive=.inf"], "league.anchors.evasive"),
    (["league.anchors.no_such_controller=1"], "league.anchors.no_such_controller"),
    ([*(f"league.anchors.{k}=0" for k in ("random", "pure_pursuit", "proportional_navigation", "evasive")),
      "stage=all"], "league.anchors"),
    (["league.snapshot_every=1000", "stage=all"], "league.snapshot_every"),  # one chunk is 16 x 500 steps
    (["league.rule=softmax"], "league.rule"), (["league.newest_share=0.8", "league.anchor_share=0.3"],
                                                "league.anchor_share"),
    (["league.window=0"], "league.window"), (["eval.table4=VII"], "eval.table4"),
    (["env.k_rel=-1"], "env.k_rel"), (["env.stall_speed=0"], "env.stall_speed"),
    # the protocol and the two sets of evaluation episodes
    (["protocol=papers"], "protocol"), (["eval.validation_seed=12345"], "eval.validation_seed"),
    (["eval.seed=7", "eval.validation_seed=7"], "eval.validation_seed"),
    (["eval.validation_episodes=0"], "eval.validation_episodes"),
])
def test_bad_input_names_the_key_without_compiling(args, key):
    with backend_compilations() as compiles, pytest.raises(config.ConfigError) as err:
        config.load(args)
    assert key in str(err.value)
    assert not compiles


def test_base_config_round_trips_through_yaml(tmp_path):
    cfg = config.load(["train.num_envs=32", "sac.hidden=[32]", "run.name=x"])
    path = tmp_path / "config.yaml"
    path.write_text(config.to_yaml(cfg))
    again = config.load(base=path)
    assert again == cfg


def test_static_options_match_the_env_constructor():
    sig = set(inspect.signature(PursuitEnv.__init__).parameters) - {"self", "opponent_apply", "opponent_params",
                                                                    "pool_size"}
    cfg = config.load()
    assert set(config.static_env_options(cfg.env)) == sig
    assert set(config.env_param_values(cfg.env)) == set(DEFAULTS)


def test_stage_selection_and_specs():
    from jaxpursuit.config import curriculum

    cfg = config.load(["stage=all"])
    assert curriculum.select(cfg.stage, cfg.curriculum) == ["I", "II", "III", "IV", "V", "VI"]
    assert curriculum.select("II..IV", cfg.curriculum) == ["II", "III", "IV"]
    cfg = config.load(["stage=IV..VI", "curriculum.stage_env_steps=1000", "train.learning_starts=0",
                       "curriculum.init_from=runs/x"])
    assert curriculum.previous_stage(cfg.stage, cfg.curriculum) == "III"
    specs = curriculum.specs(cfg)
    assert [s.env_steps for s in specs] == [1000] * 3 and [s.self_play for s in specs] == [False, True, True]
    assert specs[0].env_overrides == {"b_mix": (0.0, 0.0, 1.0, 0.0), "n_obstacles_min": 8, "n_obstacles_max": 15,
                                      "obstacle_size_min": 4.0, "obstacle_size_max": 8.0, "start_size": 60.0,
                                      "collision_penalty": 100.0}
    cfg = config.load(["stage=III", "train.total_env_steps=7777", "curriculum.init_from=runs/x"])
    assert curriculum.specs(cfg)[0].env_steps == 7777


def test_a_stage_can_be_added_by_config_alone():
    extra = {"curriculum": {"stages": {"VII": {"b_mix": [0, 0, 0, 1], "n_obstacles": [12, 17], "obstacle_size": [6, 20],
                                               "start_size": 80.0, "env_steps": 1000}}}}
    base = OmegaConf.merge(config.defaults(), extra)
    cfg = config.load(["stage=VI..VII", "curriculum.init_from=runs/x"], base=base)
    from jaxpursuit.config import curriculum

    assert [s.name for s in curriculum.specs(cfg)] == ["VI", "VII"] and curriculum.specs(cfg)[1].self_play


def test_non_progressive_baseline_spends_the_whole_budget_in_the_last_scene():
    from jaxpursuit.config import curriculum

    cfg = config.load(["stage=all", "curriculum.progressive=false"])
    (spec,) = curriculum.specs(cfg)
    assert spec.name == "baseline" and not spec.self_play and cfg.run.name == "stageall-baseline-seed0"
    assert spec.env_steps == sum(s.env_steps for s in curriculum.specs(config.load(["stage=all"])))
    # VI's scene and its own env values (its reward's levers), against random B
    assert spec.env_overrides == {"b_mix": (0.0, 0.0, 1.0, 0.0), "n_obstacles_min": 12, "n_obstacles_max": 15,
                                  "obstacle_size_min": 6.0, "obstacle_size_max": 20.0, "start_size": 80.0,
                                  "collision_penalty": 100.0, "k_rel": 1.0, "stall_cost": 0.3,
                                  "v_min": 1.0, "v_init_min": 1.0}
    assert not spec.league
    assert config.load(["stage=all", "curriculum=none"]) == cfg  # the spelling, the same config
    with pytest.raises(config.ConfigError, match="curriculum: only curriculum=none"):
        config.load(["curriculum=progressive"])


def test_a_stage_may_set_its_own_collision_penalty():
    from jaxpursuit.config import curriculum

    cfg = config.load(["stage=all", "curriculum.stages.III.collision_penalty=20"])
    penalties = [s.env_overrides.get("collision_penalty") for s in curriculum.specs(cfg)]
    assert penalties == [10.0, None, 20.0, 100.0, None, 100.0]  # the defaults' I, IV and VI, III's override
    setup = Setup.create(cfg)
    assert [float(s.env_params.collision_penalty) for s in setup.stages] == [10.0, 50.0, 20.0, 100.0, 50.0, 100.0]
    with pytest.raises(config.ConfigError, match="curriculum.stages.II.*collision_penalty"):
        config.load(["stage=all", "curriculum.stages.II.collision_penalty=-1"])


def test_a_stage_may_set_any_traced_env_value():

    cfg = config.load(["stage=all", "curriculum.stages.V.env.v_min=2.0", "curriculum.stages.V.env.v_init_min=2.0",
                       "curriculum.stages.VI.env.attack_angle=0.4"])
    stages = Setup.create(cfg).stages
    assert [float(s.env_params.v_min) for s in stages] == [0.0] * 4 + [2.0, 1.0]  # V's override, VI's default
    assert [float(s.eval_params.v_min) for s in stages] == [0.0] * 4 + [2.0, 1.0]  # its evaluation plays by its rules
    assert float(stages[5].env_params.attack_angle) == pytest.approx(0.4)
    for key, match in (("v_min=2.0", "curriculum.stages.V.*v_init_min must be >= v_min"),
                       ("max_obstacles=3", "curriculum.stages.V.env.max_obstacles is not"),
                       ("start_size=3", "curriculum.stages.V.env.start_size is set by"),
                       ("nonsense=1", "curriculum.stages.V.env.nonsense is not")):
        with pytest.raises(config.ConfigError, match=match):
            config.load(["stage=all", f"curriculum.stages.V.env.{key}"])


def test_an_old_config_with_lr_per_seed_loads_as_the_step_size_sweep():
    """sac.lr_per_seed, the older spelling of sweep.sac.lr, is gone from the schema: an override of it is
    refused naming the key, and a saved config that has it loads (config.migration) as the sweep, whose
    runner holds seed i's own step size."""
    from jaxpursuit.agents.sac import SAC

    small = ["env.max_obstacles=3", "train.num_envs=2", "train.buffer_size=64", "sac.batch_size=8",
             "sac.hidden=[8]", "train.learning_starts=0", "seeds=3"]
    with pytest.raises(config.ConfigError, match="^sac.lr_per_seed"):
        config.load([*small, "sac.lr_per_seed=[1e-3,3e-4,1e-4]"])
    saved = config.as_dict(config.load(small))
    saved["sac"]["lr_per_seed"] = [1e-3, 3e-4, 1e-4]
    del saved["sweep"]
    cfg = config.load(base=saved)
    assert config.sweep_values(cfg.sweep) == {"sac.lr": [1e-3, 3e-4, 1e-4]} and not hasattr(cfg.sac, "lr_per_seed")
    setup = Setup.create(cfg)
    runner = jax.jit(setup.programs().init)(setup.keys(), setup.stages[0].env_params)
    np.testing.assert_allclose(np.asarray(SAC.lr(runner.agent)), [1e-3, 3e-4, 1e-4], rtol=1e-6)


@pytest.mark.parametrize("key,value", [("gamma", 1.0), ("tau", 0.0), ("lr", 0.0), ("init_alpha", -1.0),
                                       ("grad_clip", 0.0)])
def test_config_and_sac_refuse_the_same_hyperparameters_in_the_same_words(key, value):
    from jaxpursuit.agents.sac import check_hyper

    with pytest.raises(ValueError) as from_sac:
        check_hyper(**{key: value})
    with pytest.raises(config.ConfigError) as from_config:
        config.load([f"sac.{key}={value}"])
    assert str(from_config.value) == str(from_sac.value)


def test_the_loaded_config_is_frozen_all_the_way_down():
    """config.load gives one typed, immutable config: no layer can change what another reads."""
    import dataclasses
    import pickle

    cfg = config.load(["stage=all"])
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.train.num_envs = 3  # type: ignore[misc]
    with pytest.raises((TypeError, ValueError)):
        cfg.curriculum.stages["VI"] = cfg.curriculum.stages["I"]  # type: ignore[index]
    assert pickle.loads(pickle.dumps(cfg)) == cfg  # e.g. to hand it to another process
    # what it resolves to (the stages) was computed by the load's validation and is read as data below
    assert "stages" in vars(cfg) and [s.name for s in cfg.stages] == ["I", "II", "III", "IV", "V", "VI"]
    assert [s.spec for s in Setup.create(cfg).stages] == list(cfg.stages)
    assert cfg.sac.hidden == (256, 256) and isinstance(cfg.curriculum.stages["VI"].b_mix, tuple)
    assert config.as_dict(cfg)["sac"]["hidden"] == [256, 256]  # plain data again for YAML and W&B


@pytest.mark.parametrize("override, match", [
    ("curriculum.stages.II.until=[A.p1>=0.9]", r"^curriculum\.stages\.II\.until: 'A\.p1' is not a figure"),
    ("curriculum.stages.V.env.nonsense=1", r"^curriculum\.stages\.V\.env\.nonsense is not a traced env value"),
    ("curriculum.stages.V.env.v_min=2.0", r"^curriculum\.stages\.V: env\.v_init_min must be >= v_min"),
    ("curriculum.stages.IV.check_every=1", r"^curriculum\.stages\.IV\.check_every must be null or at least one chunk"),
    ("curriculum.stages.VI.env_steps=0", r"^curriculum\.stages\.VI\.env_steps must be >= 1"),
])
def test_a_stage_the_run_does_not_train_is_checked_as_if_it_were(override, match):
    """stage=I trains stage I alone; a value under another stage that training it would refuse is refused
    now, naming the key, rather than when a later run reaches that stage. Not against this run's shapes:
    a stage I run with 3 obstacle slots loads, though stage II draws up to 5."""
    config.load(["stage=I"])
    config.load(["stage=I", "env.max_obstacles=3"])
    with pytest.raises(config.ConfigError, match=match):
        config.load(["stage=I", override])


def test_validation_and_test_episodes_are_disjoint():
    """The validation and test sets share no episode: no key, and no start (each episode's reset)."""
    from jaxpursuit.metrics import episode_keys

    cfg = config.load([])
    (seed_t, n_t), (seed_v, n_v) = (config.episode_set(cfg.eval, split) for split in config.SPLITS)
    assert (seed_t, n_t) == (cfg.eval.seed, cfg.eval.episodes) and n_v == n_t and seed_v != seed_t
    test, validation = (np.asarray(jax.random.key_data(episode_keys(jax.random.key(s), n)))
                        for s, n in ((seed_t, n_t), (seed_v, n_v)))
    assert not {tuple(k) for k in test} & {tuple(k) for k in validation}
    env = small_env()
    params = env.make_params()
    reset = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))
    starts = [np.stack([np.asarray(v) for v in (lambda a: (a.x, a.y, a.phi))(reset(episode_keys(
        jax.random.key(s), n), params)[1].car_a)], 1) for s, n in ((seed_t, n_t), (seed_v, n_v))]
    assert not {tuple(x) for x in starts[0]} & {tuple(x) for x in starts[1]}
    with pytest.raises(ValueError, match="split: 'train' is not one of"):
        config.episode_set(cfg.eval, "train")


def test_a_resume_keeps_the_validation_episodes_that_until_checks_read(tmp_path):
    args = [f"run.dir={tmp_path}", "run.name=r", "stage=I", "curriculum.stages.I.until=[A.episode_ratio >= 0.9]"]
    saved = tmp_path / "r" / config.SAVED_CONFIG
    saved.parent.mkdir()
    saved.write_text(config.to_yaml(config.load(args)))
    assert config.training_config([*args, "resume=true", "eval.seed=7"]).eval.seed == 7  # the test set may change
    with pytest.raises(config.ConfigError, match="^eval.validation_episodes: cannot change on resume"):
        config.training_config([*args, "resume=true", "eval.episodes=50"])  # null: the validation count follows
    with pytest.raises(config.ConfigError, match="^eval.validation_seed: cannot change on resume"):
        config.training_config([*args, "resume=true", "eval.validation_seed=8"])
    plain = [f"run.dir={tmp_path}", "run.name=p", "stage=I"]  # no until: nothing reads the validation episodes
    (tmp_path / "p").mkdir()
    (tmp_path / "p" / config.SAVED_CONFIG).write_text(config.to_yaml(config.load(plain)))
    assert config.training_config([*plain, "resume=true", "eval.episodes=50"]).eval.episodes == 50
