"""The evaluation job: a run's actor (every seed of it) over fixed-seed episodes, in its last stage's env
or with other opponents or obstacles, or head to head against another run's actor as B; the eval record
(`metrics.summarise_seeds`, eqs (30)-(33)) and, if asked, the episode figures."""

from __future__ import annotations

import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

import jax
import jax.numpy as jnp

from jaxpursuit import config, metrics
from jaxpursuit.config import ConfigError
from jaxpursuit.experiment.compile_counter import CompileCounter
from jaxpursuit.runs import loading, policy_dir
from jaxpursuit.runs.atomic import write_json_atomic

POLICY_B = (0.0, 0.0, 0.0, 1.0)  # b_mix: B is always the opponent actor


# The evaluation jobs' own folders in a run's directory (training writes none of them): the evaluation
# record and its figures, the league verdict, the cross-play matrix, the best response (jobs.exploit).
EVALUATION, LEAGUE, MATRIX, EXPLOIT = "evaluate", "league", "matrix", "exploit"
OWN_FOLDERS = (EVALUATION, LEAGUE, MATRIX, EXPLOIT)
SHIELD = "shield"  # inside an evaluation job's folder: the records made with the safety filter on


def holds_a_training_run(directory: Path) -> bool:
    return (directory / loading.CONFIG_FILE).exists() or (directory / "checkpoints").exists()


def check_training_may_use(run_dir: Path) -> None:
    """Refuse, naming run.name, a training run in a folder where only an evaluation job wrote (such as a
    policy's runs/policy-<name>/): the two jobs' files never mix."""
    others = [d for d in OWN_FOLDERS if (run_dir / d).exists()]
    if others and not holds_a_training_run(run_dir):
        raise ConfigError(f"run.name: {run_dir} holds another job's files ({', '.join(others)}/); pass another "
                          "run.name (or run.dir) to train there, or overwrite=true to remove them first")


# What the jobs write into a run directory: the training run's files, its loggers' and the evaluations' folders.
RUN_ENTRIES = (loading.CONFIG_FILE, "metrics.jsonl", "summary.json", "eval.json", "results.json", "results.md",
               "checkpoints", "stage_checkpoints", "plots", "tb", "wandb", *OWN_FOLDERS)


def clear_for_overwrite(run_dir: Path, processes: int = 1) -> list[str]:
    """`train ... overwrite=true`: remove from `run_dir` what the jobs wrote there (RUN_ENTRIES), and nothing
    else, so that a fresh run takes its place; returns the names removed. Refused for a run of several
    processes (each would remove what the others start writing)."""
    removed = [name for name in RUN_ENTRIES if (run_dir / name).exists()]
    if removed and processes > 1:
        raise ConfigError(f"overwrite: a run of several processes does not remove {run_dir}'s files; remove them "
                          "first, or pass another run.name")
    for name in removed:
        path = run_dir / name
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    if removed:
        print(f"overwrite: removed {', '.join(removed)} from {run_dir}", file=sys.stderr)
    return removed


def results_dir(run_dir: Path) -> Path:
    """Where the evaluation jobs write unless `out=` says: their own folders (OWN_FOLDERS) in the run's
    directory, or for a policy directory (maybe inside the installed package, which is not written to)
    in runs/policy-<its name>/, a name that no training run gets by default. That folder is refused where
    it holds a training run: an evaluation never writes into a training run's files."""
    if not policy_dir.is_policy_dir(run_dir) or (run_dir / "checkpoints").exists():
        return run_dir
    home = Path("runs") / f"policy-{run_dir.name}"
    if holds_a_training_run(home):
        raise ConfigError(f"out: {home} holds a training run, where the evaluation of the policy {run_dir} would "
                          "write; pass out=<path> to write elsewhere")
    return home


def split_dir(folder: Path, split: str) -> Path:
    """Where an evaluation job writes by default: its folder for the test episodes, a validation/ folder
    inside it for the validation ones (so that neither record replaces the other)."""
    return folder if split == config.TEST else folder / split


def job_dir(folder: Path, split: str, out: Path | None, shield: bool) -> Path:
    """Where an evaluation job writes: `out` where given; else its `folder`'s `split_dir`, and the records
    made with the safety filter on in SHIELD inside that (so that neither replaces the other)."""
    if out is not None:
        return Path(out)
    home = split_dir(folder, split)
    return home / SHIELD if shield else home


def evaluate_run(run: str, overrides: Sequence[str] = (), step: int | None = None, opponent_run: str | None = None,
                 out: Path | None = None, plot_episodes: int = 0, split: str = config.TEST,
                 shield: bool = False) -> dict:
    """Evaluate `run`'s actor with eval.* `overrides` on the `split` episodes (test: what is reported;
    validation: what selects); with `opponent_run`, against that run's actor as B (head to head, seed i
    against seed i, or one opponent for every seed, among the first run's last-stage obstacles). With
    `shield`, the same episodes are played again with A's safety filter on (`jaxpursuit.env.shield`, by
    value: the same compiled program) and the record holds both, the raw policy's figures at its top and
    the filtered policy's under "shielded". Writes the record to `out` (default:
    results_dir/evaluate/eval.json, with `shield` evaluate/shield/eval.json; for validation inside
    evaluate/validation/) and, with `plot_episodes` > 0, that many episodes' figures beside it."""
    run_dir = loading.resolve(run)
    loaded = loading.load_actor(run_dir, step, overrides)
    seed, episodes = config.episode_set(loaded.config.eval, split)
    actor, opponent, env_params = loaded.actor, loaded.opponent, loaded.env_params
    record = {"checkpoint": loaded.step, "split": split, "seed": seed, "start_check": loaded.config.env.start_check}
    if opponent_run is not None:
        opp_dir = loading.resolve(opponent_run)
        other = loading.load_actor(opp_dir, key="opponent_run")
        opponent = other.actor
        k_a, k_b = (jax.tree.leaves(p)[0].shape[0] for p in (actor, opponent))
        if k_b == 1 and k_a > 1:  # one opponent for every seed of A
            opponent = jax.tree.map(lambda x: jnp.broadcast_to(x, (k_a, *x.shape[1:])), opponent)
        elif k_b != k_a:
            raise ConfigError(f"opponent_run: {opp_dir} has {k_b} seeds and {run_dir} {k_a}; pair equal counts or "
                             "use a one-seed opponent")
        loading.check_same_shapes(opponent, actor, "opponent_run", opp_dir, run_dir)
        env_params = env_params.replace(b_mix=jnp.array(POLICY_B, jnp.float32))
        record.update(run=str(run_dir), opponent_run=str(opp_dir), opponent_checkpoint=other.step)
    evaluator = jax.jit(loaded.setup.evaluator(episodes))
    with CompileCounter() as compiled:
        per_episode = evaluator(actor, opponent, env_params, jax.random.key(seed))
        if shield:
            filtered = evaluator(actor, opponent, env_params.replace(shield=jnp.float32(1.0)), jax.random.key(seed))
    record.update(metrics.summarise_seeds(per_episode))
    if shield:
        record["shielded"] = metrics.summarise_seeds(filtered)
    record["compilations"] = dict(compiled.counts)
    home = job_dir(results_dir(run_dir) / EVALUATION, split, None, shield) if out is None else None
    plot_dir = home / "plots" if home is not None else Path(out).with_name(f"{Path(out).stem}_plots")
    out = home / "eval.json" if home is not None else Path(out)
    write_json_atomic(out, record)
    if plot_episodes:
        from jaxpursuit.report.run_figures import episode_figures  # matplotlib only when asked

        record["plots"] = [str(p) for p in episode_figures(
            loaded.setup, env_params, actor, opponent, jax.random.key(seed), episodes, plot_dir,
            n=plot_episodes, run_dir=run_dir if opponent_run is None else None)]
    return record
