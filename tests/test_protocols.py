"""protocol=paper and protocol=league, held to docs/protocol.md's tables value by value."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from jaxpursuit import config
from jaxpursuit.config import ConfigError

DOC = Path(__file__).resolve().parents[1] / "docs" / "protocol.md"


def table(marker: str) -> list[dict[str, str]]:
    """The rows of the table after `<!-- protocol: marker -->` in docs/protocol.md, by column header."""
    lines = DOC.read_text().splitlines()
    start = lines.index(f"<!-- protocol: {marker} -->") + 1
    rows = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        rows.append([cell.strip() for cell in line.strip().strip("|").split("|")])
    header = [h.strip("`") for h in rows[0]]
    assert set(rows[1][0]) <= set("-:"), f"{marker}: the second row must be the table's rule"
    return [dict(zip(header, row, strict=True)) for row in rows[2:]]


def value(cell: str):
    return yaml.safe_load(cell.replace("**", ""))


@pytest.fixture(scope="module")
def resolved() -> dict[str, dict]:
    return {name: config.load([f"protocol={name}", "stage=all"]) for name in ("paper", "league")}


def test_the_run_wide_table_is_what_each_protocol_resolves_to(resolved):
    rows = table("run-wide")
    assert len(rows) >= 40
    flat = {name: config.flat(cfg) for name, cfg in resolved.items()}
    for row in rows:
        key = row["key"].strip("`")
        for name in ("paper", "league"):
            documented = value(row[f"protocol={name}"])
            got = flat[name][key]
            assert got == documented, f"{key} under protocol={name}: {got!r}, the docs {documented!r}"


def test_the_stage_tables_are_what_each_protocol_resolves_to(resolved):
    paper_rows, league_rows = table("paper stages"), table("league stages")
    for name, cfg in resolved.items():
        stages = cfg.curriculum.stages
        assert list(stages) == [row["stage"] for row in paper_rows]
        for row in paper_rows:
            stage = config.as_dict(stages[row["stage"]])
            for key in ("b_mix", "n_obstacles", "obstacle_size", "start_size", "env_steps"):
                assert stage[key] == value(row[key]), f"{name} {row['stage']}.{key}"
    for row in league_rows:
        stage = config.as_dict(resolved["league"].curriculum.stages[row["stage"]])
        for key in ("collision_penalty", "reset_buffer", "league", "env"):
            assert stage[key] == value(row[key]), f"league {row['stage']}.{key}: {stage[key]!r}"


def test_no_paper_stage_overrides_a_run_wide_value(resolved):
    for name, stage in resolved["paper"].curriculum.stages.items():
        assert stage.collision_penalty is None and not stage.env and stage.league is False, name
        assert stage.reset_buffer in (None, False) and stage.target_entropy is None and stage.until is None, name
    for spec in resolved["paper"].stages:  # and what the stages resolve to: the reward (25), one buffer, one B
        assert spec.env_overrides.keys() == {"b_mix", "n_obstacles_min", "n_obstacles_max", "obstacle_size_min",
                                             "obstacle_size_max", "start_size"}, spec.name
        assert not spec.reset_buffer and not spec.league
    assert [s.self_play for s in resolved["paper"].stages] == [False] * 4 + [True] * 2


def test_every_documented_key_is_one_the_config_has(resolved):
    keys = set(config.flat(resolved["paper"]))
    documented = {row["key"].strip("`") for row in table("run-wide")}
    assert documented <= keys, documented - keys


def test_overrides_go_on_top_of_a_protocol():
    cfg = config.load(["protocol=paper", "env.collision_penalty=5", "curriculum.stages.VI.league=true"])
    assert cfg.protocol == "paper" and cfg.env.collision_penalty == 5.0 and cfg.curriculum.stages["VI"].league
    assert cfg.env.obs_mode == "paper"  # the rest of the preset stays
    # the order on the command line does not matter: the preset always goes under the overrides
    assert config.load(["env.collision_penalty=5", "protocol=paper"]).env.collision_penalty == 5.0


def test_league_is_the_default_and_names_its_preset():
    assert config.load([]) == config.load(["protocol=league"])
    assert config.load([]).protocol == "league"


def test_an_unknown_protocol_is_refused_naming_the_key():
    with pytest.raises(ConfigError, match=r"^protocol: unknown protocol 'paprr'; one of \['league', 'paper'\]"):
        config.load(["protocol=paprr"])


def test_a_saved_config_keeps_its_protocol(tmp_path):
    saved = tmp_path / "config.yaml"
    saved.write_text(config.to_yaml(config.load(["protocol=paper"])))
    assert config.load(["protocol=paper"], base=saved).env.obs_mode == "paper"  # the same one: allowed
    with pytest.raises(ConfigError, match=r"^protocol: this config ran protocol='paper', not 'league'"):
        config.load(["protocol=league"], base=saved)


def test_an_old_run_config_migrates_to_the_league_protocol():
    tree = config.as_dict(config.load([]))
    del tree["protocol"]
    assert config.load(base=tree).protocol == "league"


def test_the_preset_files_are_package_data():
    text = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
    assert re.search(r'"configs/protocols/\*\.yaml"', text)


def test_a_paper_run_is_named_for_its_protocol():
    assert config.load(["protocol=paper", "stage=all"]).run.name == "stageall-paper-seed0"
    assert config.load(["stage=all"]).run.name == "stageall-seed0"


def test_the_defaults_own_protocol_is_applied_as_its_preset(tmp_path):
    import shutil

    configs = tmp_path / "configs"
    shutil.copytree(config.CONFIG_DIR, configs)
    train = configs / "train.yaml"
    train.write_text(train.read_text().replace("protocol: league ", "protocol: paper  "))
    cfg = config.load([], config_dir=configs)
    assert cfg.protocol == "paper" and cfg.env.obs_mode == "paper" and cfg.curriculum.stages["VI"].league is False
