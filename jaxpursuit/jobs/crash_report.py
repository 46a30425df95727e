"""The crash-forensics job (`evaluate crashes=true`): a run's actor (seed 0) over its evaluation episodes,
every step recorded, one row per crash (`jaxpursuit.report.crashes`) and a picture of each crash's last 3 s.

Writes crashes.json (the rows and their tally per car: the same episodes as `evaluate`'s, whose
collision rates they break down),
crashes.md and crash_<episode>_<car>.png into `out` (default: results_dir/evaluate/crashes/, with the
safety filter on crashes/shield/).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import jax
import jax.numpy as jnp

from jaxpursuit import config, metrics
from jaxpursuit.jobs import eval_record
from jaxpursuit.report import crashes, figures, record
from jaxpursuit.runs import loading
from jaxpursuit.runs.atomic import write_json_atomic, write_text_atomic

CRASHES = "crashes"


def crash_run(run: str, overrides: Sequence[str] = (), out: Path | None = None, split: str = config.TEST,
              shield: bool = False, pictures: bool = True) -> dict:
    """Record every `split` episode of `run`'s final actor (seed 0; with `shield`, through A's safety
    filter), tabulate its crashes and draw them; returns the record written to crashes.json."""
    run_dir = loading.resolve(run)
    loaded = loading.load_actor(run_dir, overrides=overrides)
    seed, episodes = config.episode_set(loaded.config.eval, split)
    actor, opponent = jax.tree.map(lambda x: x[0], (loaded.actor, loaded.opponent))
    params = loaded.env_params.replace(opponent_params=opponent, shield=jnp.float32(1.0 if shield else 0.0))
    setup = loaded.setup
    played = record.record(setup.env, setup.agent.deterministic_action, actor, params,
                           metrics.episode_keys(jax.random.key(seed), episodes))
    rows = crashes.crash_rows(played, params, setup.env.shield_horizon)
    out = eval_record.job_dir(eval_record.results_dir(run_dir) / eval_record.EVALUATION / CRASHES, split, out,
                              shield)
    title = (f"Crashes of {run_dir.name}'s final actor over {episodes} {split} episodes"
             f"{' with its safety filter on' if shield else ''}")
    result = {"run": str(run_dir), "checkpoint": loaded.step, "split": split, "seed": seed, "episodes": episodes,
              "shield": shield, "shield_horizon": setup.env.shield_horizon,
              "start_check": loaded.config.env.start_check, "rows": rows,
              "tally": crashes.tally(rows, episodes), "out": str(out)}
    if pictures:
        result["pictures"] = [
            str(figures.trajectory(crashes.last_seconds(played[r["episode"]]),
                                   out / f"crash_{r['episode']}_{r['car']}.png", marks=4,
                                   title=f"episode {r['episode']}: {r['car']} crashes at {r['time']:.1f} s "
                                         f"({r['situation']}, {r['maneuver']}, {r['speed']:.1f} m/s)"))
            for r in rows]
    write_json_atomic(out / "crashes.json", result)
    write_text_atomic(out / "crashes.md", crashes.markdown(rows, result["tally"], title))
    return result
