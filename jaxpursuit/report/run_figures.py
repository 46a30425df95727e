"""All of a run's pictures in one call (what `python -m jaxpursuit.evaluate ... plots=true` writes):
for the first `n` evaluation episodes, a trajectory and a time-series PNG each, an animation of the
first, and the learning curve when the run has metrics."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax

from jaxpursuit.env import EnvParams
from jaxpursuit.experiment.setup import Setup
from jaxpursuit.report import animation, curves, figures, record


def episode_figures(setup: Setup, env_params: EnvParams, actor_params: Any, opponent: Any, key: jax.Array,
                    eval_episodes: int, out_dir: Path, n: int = 3, gif: bool = True,
                    run_dir: Path | None = None) -> list[Path]:
    """Write the figures of the first `n` of the `eval_episodes` episodes that an evaluation with `key`
    plays (seed 0's actor of a `seeds=K` run) into `out_dir`; returns the paths written."""
    first = jax.tree.map(lambda x: x[0], (actor_params, opponent))
    params = env_params.replace(opponent_params=first[1])
    keys = record.episode_keys(key, min(n, eval_episodes), eval_episodes)
    episodes = record.record(setup.env, setup.agent.deterministic_action, first[0], params, keys)
    out_dir = Path(out_dir)
    written = []
    for i, ep in enumerate(episodes):
        title = f"episode {i}: {figures.outcome(ep)}"
        written.append(figures.trajectory(ep, out_dir / f"trajectory_{i}.png", title=title))
        written.append(figures.timeseries(ep, out_dir / f"timeseries_{i}.png", title=title))
    if gif and episodes:
        written.append(animation.animate(episodes[0], out_dir / "episode_0.gif"))
    if run_dir is not None and (Path(run_dir) / "metrics.jsonl").exists():
        try:
            written.append(curves.learning_curves([run_dir], out_dir / "learning_curve.png"))
        except ValueError:  # no finished episode logged yet: nothing to draw
            pass
    return written
