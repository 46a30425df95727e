"""The cross-play job: every policy of a set against every other, as A (rows) and as B (columns).

    python -m jaxpursuit.evaluate matrix=true [run=runs/stageall-seed0 | run=shipped] [extra=runs/<baseline>,...]
                                  [episodes=100] [seed=<n>] [out=<dir>]

The set: the run's actor at the end of each stage (its stage checkpoints; a policy directory gives its
one final actor), the snapshots of A in its league's pool at its last checkpoint (labelled by the env
step they were taken at), each `extra` run's final actor, the classical controllers
(`jaxpursuit.baselines`: pure pursuit, proportional navigation, evasive) and a random player. Every
pairing plays the same `episodes` fixed-seed episodes among the run's last-stage obstacles in one
compiled program (`players.play_all`). Writes matrix.json (per pairing: P1 and p1 of A, win, draw and
loss rates, captures, standoffs, both collision rates), matrix.md and matrix.png (heatmaps).

`league_verdict` is the short form: the final actor against each classical controller, as A and as B.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxpursuit import config
from jaxpursuit.baselines import controllers
from jaxpursuit.config import ConfigError
from jaxpursuit.experiment import players
from jaxpursuit.experiment.players import ACTOR, CONTROLLER, CONTROLLER_LABELS, RANDOM, Player
from jaxpursuit.experiment.setup import Setup
from jaxpursuit.jobs import eval_record
from jaxpursuit.report import matrix, seed_summary, tables
from jaxpursuit.runs import loading, policy_dir
from jaxpursuit.runs.atomic import write_json_atomic, write_text_atomic
from jaxpursuit.runs.checkpoint import Checkpointer


def roster(run_dir: Path, extra: Sequence[Path], setup: Setup, env_params: Any,
           final_actor: Any) -> tuple[list[str], list[Player], str]:
    """The labelled set (the run's stage actors or its final one, the extras', the controllers, random)
    and the label of the run's final actor."""
    template_actor = setup.stages[0].eval_params.opponent_params
    template_ctrl = controllers.make(setup.env, env_params)
    labels, out = [], []

    def first(tree: Any) -> Any:  # seed 0 of a K-seed run
        return jax.tree.map(lambda x: x[0], tree)

    def add_actor(label: str, actor: Any, source: Path) -> None:
        loading.check_same_shapes(actor, template_actor, "extra", source, run_dir)
        labels.append(label)
        out.append(Player(kind=jnp.int32(ACTOR), actor=actor, controller=template_ctrl))

    stage_dir = run_dir / "stage_checkpoints"
    if stage_dir.exists() and not policy_dir.is_policy_dir(run_dir):
        ckpt = Checkpointer(stage_dir, keep=None)
        try:
            saved = set(ckpt.all_steps())
            for stage in setup.stages:  # those the run trains, each saved at its place in the curriculum
                if stage.spec.number in saved:
                    actor, _, _ = loading.restore_actor(setup, ckpt, stage.spec.number)
                    add_actor(stage.name, first(actor), run_dir)
        finally:
            ckpt.close()
    if not labels:
        add_actor(run_dir.name, first(final_actor), run_dir)
    final = labels[-1]
    if (run_dir / "checkpoints").exists() and not policy_dir.is_policy_dir(run_dir):
        ckpt = Checkpointer(run_dir / "checkpoints", keep=None, create=False)
        try:
            snapshots, valid, born = loading.restore_pool(setup, ckpt, None)
        finally:
            ckpt.close()
        for k in np.argsort(born[0]):  # oldest first
            if valid[0, k]:
                add_actor(f"pool@{int(born[0, k])}", jax.tree.map(lambda x, k=k: x[0, k], snapshots), run_dir)
    for d in map(loading.resolve, extra):
        add_actor(d.name, first(loading.load_actor(d, key="extra").actor), d)
    ctrl_labels, ctrl_players = classical(setup, env_params, template_actor)
    labels += [*ctrl_labels, "random"]
    out = uniform([*out, *ctrl_players, Player(kind=jnp.int32(RANDOM), actor=template_actor,
                                              controller=template_ctrl)])
    if len(set(labels)) != len(labels):
        raise ConfigError(f"extra: two players share a name ({labels}); give the runs distinct directory names")
    return labels, out, final


def classical(setup: Setup, env_params: Any, template_actor: Any) -> tuple[list[str], list[Player]]:
    """The three classical controllers as labelled players."""
    return ([CONTROLLER_LABELS[k] for k in controllers.KINDS],
            [Player(kind=jnp.int32(CONTROLLER), actor=template_actor,
                    controller=controllers.make(setup.env, env_params, kind)) for kind in controllers.KINDS])


def uniform(roster_: list[Player]) -> list[Player]:
    """Fresh host-made arrays of one dtype for every player: jit compiles once per combination of placements
    and dtypes, and the players come from checkpoints, policy files and the controllers' constructors."""
    return [jax.tree.map(lambda x, t: jnp.asarray(np.asarray(x), t.dtype), p, roster_[0]) for p in roster_]


def final_labels(cfg: config.Config) -> list[str]:
    """The final actor's label in a league verdict; a run of several seeds has one per seed, by its seed."""
    if cfg.seeds == 1:
        return ["final actor"]
    return [f"final actor (seed {cfg.seed + i})" for i in range(cfg.seeds)]


def league_verdict(run: str, overrides: Sequence[str], out: Path | None, split: str = config.TEST,
                   shield: bool = False) -> dict:
    """The run's final actor against each classical controller, as A and as B, over the same fixed-seed
    episodes of `split` (one compiled program); with `shield`, again with the final actor's safety filter
    on (the controllers' off), under "shielded". A run of several seeds (seeds=K) plays each seed's final
    actor: "per_seed" holds the K verdicts ("verdict" is the first seed's, as in a one-seed record). Writes
    league.json/md (default: results_dir/league/, with `shield` league/shield/)."""
    run_dir = loading.resolve(run)
    loaded = loading.load_actor(run_dir, overrides=overrides)
    setup = loaded.setup
    seed, episodes = config.episode_set(loaded.config.eval, split)
    template_actor = setup.stages[0].eval_params.opponent_params
    finals = final_labels(loaded.config)
    ctrl_labels, ctrl_players = classical(setup, loaded.env_params, template_actor)
    own = controllers.make(setup.env, loaded.env_params)
    actors = [Player(kind=jnp.int32(ACTOR), actor=jax.tree.map(lambda x, i=i: x[i], loaded.actor), controller=own)
              for i in range(len(finals))]
    record = players.play_all(setup, loaded.env_params, [*finals, *ctrl_labels], uniform([*actors, *ctrl_players]),
                              episodes, jax.random.key(seed), shielded=tuple(range(len(finals))) if shield else ())
    per_seed = [players.verdict(record, f) for f in finals]
    record.update(run=str(run_dir), checkpoint=loaded.step, split=split, seed=seed,
                  start_check=loaded.config.env.start_check, final=finals[0], finals=finals, verdict=per_seed[0],
                  per_seed=per_seed)
    if len(finals) > 1:  # the seeds' means with their intervals, as `report seeds` gives them
        record["over_seeds"] = seed_summary.combine(per_seed)
    if shield:
        shielded = [players.verdict(players.filtered(record), f) for f in finals]
        record["shielded"].update(verdict=shielded[0], per_seed=shielded)
        if len(finals) > 1:
            record["shielded"]["over_seeds"] = seed_summary.combine(shielded)
    out = eval_record.job_dir(eval_record.results_dir(run_dir) / eval_record.LEAGUE, split, out, shield)
    record["out"] = str(out)
    write_json_atomic(out / "league.json", record)
    write_text_atomic(out / "league.md", tables.verdict_markdown(record))
    return record


def run_matrix(run: str, extra: Sequence[Path], overrides: Sequence[str], out: Path | None,
               split: str = config.TEST, shield: bool = False) -> dict:
    """Build the set, play every pairing on the `split` episodes, write matrix.json/md/png (into `out`,
    default the run's directory's matrix/, for a policy directory runs/<its name>/matrix/, with `shield`
    matrix/shield/) and return the record. With `shield`, every pairing is played again with every
    player's safety filter on, under "shielded"."""
    run_dir = loading.resolve(run)
    loaded = loading.load_actor(run_dir, overrides=overrides)
    seed, episodes = config.episode_set(loaded.config.eval, split)
    labels, players_, final = roster(run_dir, extra, loaded.setup, loaded.env_params, loaded.actor)
    record = players.play_all(loaded.setup, loaded.env_params, labels, players_, episodes, jax.random.key(seed),
                              shielded=tuple(range(len(labels))) if shield else ())
    record.update(run=str(run_dir), extra=[str(d) for d in extra], split=split, seed=seed, final=final,
                  start_check=loaded.config.env.start_check)
    record["final_vs_classical"] = players.verdict(record, final)
    if shield:
        record["shielded"]["final_vs_classical"] = players.verdict(players.filtered(record), final)
    out = eval_record.job_dir(eval_record.results_dir(run_dir) / eval_record.MATRIX, split, out, shield)
    record["out"] = str(out)
    write_json_atomic(out / "matrix.json", record)
    write_text_atomic(out / "matrix.md", tables.matrix_markdown(record))
    matrix.heatmap(record, out / "matrix.png")
    return record
