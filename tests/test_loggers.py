"""train.log: refusals in one line naming train.log and the extra, W&B's mode from the login, and the
records each logger is handed (TensorBoard read back end to end in tests/test_train.py)."""

import sys
import types

import pytest

from jaxpursuit import config, train
from jaxpursuit.runs import loggers


def cfg_with(*overrides):
    return config.load(["run.name=logs", *overrides])


@pytest.fixture
def no_login(monkeypatch, tmp_path):
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))  # no ~/.netrc
    monkeypatch.delenv("NETRC", raising=False)


class FakeRun:
    def __init__(self, **kwargs):
        self.kwargs, self.logged, self.finished = kwargs, [], False

    def log(self, values, step):
        self.logged.append((step, values))

    def finish(self):
        self.finished = True


@pytest.fixture
def fake_wandb(monkeypatch):
    """A stand-in `wandb` module that records what it is given (the real one starts a service process)."""
    module = types.ModuleType("wandb")
    module.runs = []

    def init(**kwargs):
        module.runs.append(FakeRun(**kwargs))
        return module.runs[-1]

    module.init = init
    module.Image = lambda path: ("image", path)
    monkeypatch.setitem(sys.modules, "wandb", module)
    return module


def test_unknown_or_missing_loggers_are_refused_in_one_line_before_anything_runs(monkeypatch, tmp_path, no_login):
    with pytest.raises(config.ConfigError, match=r"^train\.log: unknown logger\(s\) \['mlflow'\]"):
        loggers.check(cfg_with("train.log=[jsonl,mlflow]").train)
    monkeypatch.setitem(sys.modules, "tensorboardX", None)  # as if the extra were not installed
    with pytest.raises(config.ConfigError, match=r'^train\.log: tensorboard needs tensorboardX.*pip install -e "\.'
                                                 r'\[tensorboard\]"$'):
        loggers.check(cfg_with("train.log=[tensorboard]").train)
    monkeypatch.setitem(sys.modules, "wandb", None)
    with pytest.raises(config.ConfigError, match=r'\[wandb\]"$'):
        loggers.check(cfg_with("train.log=[wandb]").train)
    with pytest.raises(config.ConfigError, match="train.wandb_mode must be one of"):
        loggers.check(cfg_with("train.wandb_mode=cloud").train)
    # from the CLI: one line, and no run directory made
    with pytest.raises(SystemExit, match=r"^config error: train\.log: unknown logger") as e:
        train.main([f"run.dir={tmp_path}", "run.name=x", "train.log=[tb]"])
    assert "\n" not in str(e.value) and not (tmp_path / "x").exists()
    loggers.check(cfg_with().train)  # jsonl alone needs nothing


def test_wandb_online_needs_a_login_and_auto_follows_it(monkeypatch, tmp_path, no_login, fake_wandb):
    with pytest.raises(config.ConfigError, match=r"^train\.log: wandb with train\.wandb_mode=online needs a W&B "
                                                 r"login"):
        loggers.check(cfg_with("train.log=[wandb]", "train.wandb_mode=online").train)
    auto = cfg_with("train.log=[wandb]")
    loggers.check(auto.train)
    assert not loggers.wandb_logged_in() and loggers.wandb_mode(auto.train) == "offline"
    (tmp_path / ".netrc").write_text("machine api.wandb.ai login user password 0123456789abcdef\n")
    (tmp_path / ".netrc").chmod(0o600)
    assert loggers.wandb_logged_in() and loggers.wandb_mode(auto.train) == "online"
    loggers.check(cfg_with("train.log=[wandb]", "train.wandb_mode=online").train)
    assert loggers.wandb_mode(cfg_with("train.wandb_mode=offline").train) == "offline"
    monkeypatch.setenv("HOME", str(tmp_path / "elsewhere"))
    monkeypatch.setenv("WANDB_API_KEY", "0123")
    assert loggers.wandb_logged_in()


def test_wandb_gets_each_seed_as_its_own_series_in_one_run_per_directory(tmp_path, no_login, fake_wandb):
    cfg = cfg_with("train.log=[jsonl,wandb]", "seeds=2", "seed=4")
    logs = loggers.RunLoggers(cfg.train, tmp_path / "logs", cfg.seed, cfg.seeds, config.as_dict(cfg))
    logs.chunk({"chunk": 1, "stage": "I", "env_steps": 500, "mean_return": 1.5, "league_games": [1, 2],
                "per_seed": {"mean_return": [1.0, 2.0], "league_games": [[1, 1], [1, 3]]}})
    logs.evaluation({"env_steps": 500, "eval": {"A": {"time_ratio": 0.5}, "spread": {"A": {"time_ratio": 0.1}},
                                               "per_seed": [{"A": {"time_ratio": 0.4}}, {"A": {"time_ratio": 0.6}}]}},
                    "eval/I")
    logs.close()
    (run,) = fake_wandb.runs
    assert run.kwargs["mode"] == "offline" and run.kwargs["dir"] == str(tmp_path / "logs")
    assert run.kwargs["project"] == "jaxpursuit" and run.kwargs["resume"] == "allow" and run.finished
    assert run.logged == [
        (500, {"train/chunk": 1.0, "train/env_steps": 500.0, "train/mean_return": 1.5, "train/league_games/0": 1.0,
               "train/league_games/1": 2.0}),
        (500, {"seed4/train/mean_return": 1.0, "seed4/train/league_games/0": 1.0, "seed4/train/league_games/1": 1.0}),
        (500, {"seed5/train/mean_return": 2.0, "seed5/train/league_games/0": 1.0, "seed5/train/league_games/1": 3.0}),
        (500, {"eval/I/A/time_ratio": 0.5, "eval/I/spread/A/time_ratio": 0.1}),
        (500, {"seed4/eval/I/A/time_ratio": 0.4}),
        (500, {"seed5/eval/I/A/time_ratio": 0.6}),
    ]
    # the same directory resumed is the same W&B run; another directory is another
    again = loggers.RunLoggers(cfg.train, tmp_path / "logs", cfg.seed, cfg.seeds, config.as_dict(cfg))
    other = loggers.RunLoggers(cfg.train, tmp_path / "other" / "logs", cfg.seed, cfg.seeds, config.as_dict(cfg))
    assert again.wandb.kwargs["id"] == run.kwargs["id"] != other.wandb.kwargs["id"]
