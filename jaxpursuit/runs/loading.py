"""Loading a run or a policy directory, without side effects: its config (no device or cluster calls),
its checkpoints restored into the run's shapes, and its actor without the replay buffer.

    loaded = load_actor("runs/stageall-seed0")       # or a policy directory, or "shipped"
    loaded.config, loaded.setup, loaded.env_params, loaded.actor, loaded.opponent, loaded.step
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxpursuit import config
from jaxpursuit.config.resolved import Config
from jaxpursuit.env.params import EnvParams
from jaxpursuit.experiment import parallel
from jaxpursuit.experiment.setup import Setup
from jaxpursuit.loop.fused import RunnerState
from jaxpursuit.runs import policy_dir
from jaxpursuit.runs.checkpoint import Checkpointer, CheckpointError

CONFIG_FILE = policy_dir.CONFIG_FILE


def resolve(run: str | Path) -> Path:
    """A run or policy directory by its path; "shipped" is the policy shipped in the package."""
    return policy_dir.SHIPPED if str(run) == "shipped" else Path(run)


def load_config(run_dir: Path, overrides: Sequence[str] = (), key: str = "run") -> Config:
    """A run's (or policy directory's) saved config with `overrides`, validated; ConfigError naming `key`
    where there is none or it does not validate."""
    path = Path(run_dir) / CONFIG_FILE
    if not path.exists():
        raise config.ConfigError(f"{key}: {run_dir} has no {CONFIG_FILE} (not a run or policy directory)")
    try:
        return config.load(overrides, base=path)
    except config.ConfigError as e:
        raise config.ConfigError(f"{key}: the config in {run_dir} does not load: {e}") from None


@dataclass(frozen=True)
class Restored:
    runner: RunnerState
    opponent: Any  # the opponent actor of the stage the checkpoint was taken in, per seed
    meta: dict  # the host loop's record (chunk, stage, timings, ...)


def restore(setup: Setup, ckpt: Checkpointer, step: int | None, sharded: bool = False) -> Restored:
    """The runner and opponent of checkpoint `step` (default: the latest); `sharded`: straight onto the
    run's device mesh, as training over several processes must. A checkpoint without the buffer gets an
    empty one."""
    template = setup.runner_shapes
    opponent = jax.eval_shape(setup.opponent_template)
    if sharded and setup.mesh is not None:
        template = parallel.with_shardings(template, parallel.runner_shardings(template, setup.mesh))
        opponent = parallel.with_shardings(opponent, parallel.replicated(opponent, setup.mesh))
    else:
        template, opponent = parallel.on_one_device((template, opponent))
    tree, meta = ckpt.restore(setup.stored(template, opponent), step)
    runner = tree["runner"]
    if runner.buffer is None:  # saved without the buffer: refill from empty
        runner = runner.replace(buffer=jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), template.buffer))
    return Restored(runner=runner, opponent=tree["opponent"], meta=meta)


def restore_actor(setup: Setup, ckpt: Checkpointer, step: int | None) -> tuple[Any, Any, dict]:
    """(A's actor, the opponent actor, meta) of checkpoint `step`, reading those arrays alone (not the
    replay buffer, the critics or the envs)."""
    shapes = setup.runner_shapes
    template = {"runner": {"agent": {"actor_params": shapes.agent.actor_params}},
                "opponent": jax.eval_shape(setup.opponent_template)}
    tree, meta = ckpt.restore(template, step, partial=True)
    actor, opponent = jax.tree.map(jnp.asarray, (tree["runner"]["agent"]["actor_params"], tree["opponent"]))
    return actor, opponent, meta


def restore_pool(setup: Setup, ckpt: Checkpointer, step: int | None) -> tuple[Any, np.ndarray, np.ndarray]:
    """(the league's snapshots, their validity (seeds, K), the env step each was taken at) of checkpoint
    `step`, reading those arrays alone."""
    shapes = setup.runner_shapes.league
    template = {"runner": {"league": {"snapshots": shapes.snapshots, "valid": shapes.valid, "born": shapes.born}}}
    tree, _ = ckpt.restore(template, step, partial=True)
    pool = tree["runner"]["league"]
    return jax.tree.map(jnp.asarray, pool["snapshots"]), np.asarray(pool["valid"]), np.asarray(pool["born"])


def continue_from(setup: Setup, source: Path, previous: str, step: int) -> Restored:
    """The runner and opponent at the end of stage `previous` (the one before this run's first; its stage
    checkpoint `step`), from the run directory `source` (curriculum.init_from)."""
    ckpt = Checkpointer(source / "stage_checkpoints", keep=None, create=False)
    try:
        if step not in ckpt.all_steps():
            raise config.ConfigError(f"curriculum.init_from: {source} has no checkpoint of the end of stage "
                                     f"{previous} (expected {source / 'stage_checkpoints' / str(step)})")
        try:
            restored = restore(setup, ckpt, step, sharded=True)
        except CheckpointError as e:
            raise config.ConfigError(f"curriculum.init_from: {source}'s stage {previous} checkpoint does not fit "
                                     f"this run (seeds, num_envs, buffer, networks, env): {e}") from None
    finally:
        ckpt.close()
    print(f"continuing from {source}, end of stage {restored.meta['stage']} "
          f"({int(restored.runner.env_steps[0])} env steps)", file=sys.stderr)
    return restored


def check_same_shapes(actor: Any, template: Any, key: str, source: Path, run_dir: Path) -> None:
    """Refuse (ConfigError naming `key`) an actor from `source` whose networks differ from `run_dir`'s."""
    if jax.tree.map(jnp.shape, actor) != jax.tree.map(jnp.shape, template):
        raise config.ConfigError(f"{key}: {source}'s actor has other shapes (sac.hidden, env obs) than {run_dir}'s")


@dataclass(frozen=True)
class LoadedActor:
    """A run's trained actor, ready to play: its typed `config` (as saved, with the overrides), `setup`
    rebuilt from it, `env_params` the evaluation params of the last stage it trains, A's and B's actors
    (one per seed), and the step (checkpoint) they come from."""

    config: Config
    setup: Setup
    env_params: EnvParams
    actor: Any
    opponent: Any
    step: int


def load_actor(run_dir: Path | str, step: int | None = None, overrides: Sequence[str] = (),
               key: str = "run") -> LoadedActor:
    """The actors of a run's checkpoint `step` (default: the latest) or of a policy directory, with the
    config saved beside them and `overrides` (e.g. eval.*; `key` names the argument in errors); the
    config is `config`."""
    run_dir = resolve(run_dir)
    cfg = load_config(run_dir, overrides, key)
    setup = Setup.create(cfg)
    if policy_dir.is_policy_dir(run_dir) and not (run_dir / "checkpoints").exists():
        if step is not None:
            raise config.ConfigError(f"checkpoint: {run_dir} is a policy directory; it holds one policy, no steps")
        template = {"actor": setup.runner_shapes.agent.actor_params,
                    "opponent": jax.eval_shape(setup.opponent_template)}
        actor, opponent, step = policy_dir.read(run_dir, template)
        actor, opponent = jax.tree.map(jnp.asarray, (actor, opponent))
    else:
        ckpt = Checkpointer(run_dir / "checkpoints", keep=None, create=False)
        if ckpt.latest_step() is None:
            ckpt.close()
            raise config.ConfigError(f"run: {run_dir} has no checkpoint yet (and is no policy directory)")
        try:
            actor, opponent, meta = restore_actor(setup, ckpt, step)
        finally:
            ckpt.close()
        step = meta["chunk"]
    return LoadedActor(config=cfg, setup=setup, env_params=setup.stages[-1].eval_params, actor=actor, opponent=opponent,
                       step=step)
