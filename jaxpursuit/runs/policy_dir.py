"""A trained policy as a small directory that loads without the run's checkpoints or training:

    <dir>/config.yaml     the run's config (networks, env, curriculum: everything to rebuild it)
    <dir>/policy.msgpack  A's actor and the opponent actor B faced last (flax serialization), one entry per seed
    <dir>/policy.json     where it came from: run, checkpoint, the command, the last eval records

`SHIPPED` is the one shipped in the package (A after stage=all with the previous default, VI with a capture
reward, seed 0; its config.yaml keeps that game).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jax
from flax import serialization

from jaxpursuit.config import ConfigError
from jaxpursuit.config.resume import SAVED_CONFIG
from jaxpursuit.runs.atomic import write_bytes_atomic, write_json_atomic, write_text_atomic

POLICY_FILE, INFO_FILE, CONFIG_FILE = "policy.msgpack", "policy.json", SAVED_CONFIG
SHIPPED = Path(__file__).resolve().parent / "shipped" / "stageall-seed0"


def is_policy_dir(path: Path | str) -> bool:
    return (Path(path) / POLICY_FILE).exists()


def write(out: Path, actor: Any, opponent: Any, config_yaml: str, info: dict) -> Path:
    """Write a policy directory: the actors (one entry per seed), the run's config and `info`."""
    out = Path(out)
    data = serialization.to_bytes({"actor": jax.device_get(actor), "opponent": jax.device_get(opponent)})
    write_bytes_atomic(out / POLICY_FILE, data)
    write_text_atomic(out / CONFIG_FILE, config_yaml)
    write_json_atomic(out / INFO_FILE, info)
    return out


def read(policy_dir: Path, template: dict[str, Any]) -> tuple[Any, Any, int]:
    """(actor, opponent, checkpoint) from `policy_dir`, restored into the shapes of `template`
    ({"actor": ..., "opponent": ...}); a mismatch names what differs."""
    policy_dir = Path(policy_dir)
    raw = serialization.msgpack_restore((policy_dir / POLICY_FILE).read_bytes())
    want, got = (jax.tree.map(lambda x: tuple(x.shape), t) for t in (template, raw))
    if jax.tree.structure(want) != jax.tree.structure(got) or want != got:
        raise ConfigError(f"run: {policy_dir / POLICY_FILE} does not fit its config.yaml (networks, obs, seeds; "
                          "or written before the actor's layers had names: export it again)")
    tree = serialization.from_state_dict(template, raw)
    info = json.loads((policy_dir / INFO_FILE).read_text()) if (policy_dir / INFO_FILE).exists() else {}
    return tree["actor"], tree["opponent"], int(info.get("checkpoint") or 0)
