"""Learning curves from run directories (host side, headless), like the paper's Figure 6.

`learning_curves` reads each run's `metrics.jsonl` (one line per chunk: the mean return of the episodes
that ended in it, and how many) and draws the return per episode against episodes (or env steps), one
line per run on one axis: the raw per-chunk values faint, a moving average over about 5% of the run
on top (within each stage), a band of one sample standard deviation (ddof=1) over the seeds for a
`seeds=K` run, and the stage boundaries of a curriculum run as dotted lines named by stage.
`seed_curves` draws one curve per group of runs (the seeds of one config, trained apart): the mean over
them against env steps, smoothed, with a band from the lowest to the highest seed.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure  # not pyplot: no global backend or figure state, so headless anywhere

from jaxpursuit.metrics import mean_sd
from jaxpursuit.report.figures import save
from jaxpursuit.runs.metrics_log import MetricsLog

X_AXES = ("episodes", "env_steps")


def smooth(y: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average that keeps the length (shorter windows at the ends)."""
    window = min(window, len(y))  # np.convolve's "same" output is as long as the longer input
    if window <= 1:
        return y.astype(float)
    kernel = np.ones(window)
    num = np.convolve(y, kernel, mode="same")
    den = np.convolve(np.ones(len(y)), kernel, mode="same")
    return num / den


def smooth_stages(y: np.ndarray, stages: Sequence[str], window: int) -> np.ndarray:
    """`smooth` within each run of equal stage names, so that a stage change is not averaged away."""
    out = np.empty(len(y))
    start = 0
    for end in range(1, len(y) + 1):
        if end == len(y) or stages[end] != stages[start]:
            out[start:end] = smooth(y[start:end], window)
            start = end
    return out


def finished_lines(run: Path) -> list[dict]:
    """A run's metrics lines with finished episodes (ValueError, naming the run, where there are none)."""
    lines = [r for r in MetricsLog(Path(run) / "metrics.jsonl").read() if r["episodes"] > 0]
    if not lines:
        raise ValueError(f"{run}: no finished episodes in metrics.jsonl to plot")
    return lines


def finished_figure(fig: Figure, ax, xlabel: str, title: str) -> Figure:
    """The learning curves' axes labelled, titled, gridded and with their legend."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel("return per episode")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    return fig


def learning_curves_figure(runs: Sequence[Path], labels: Sequence[str] | None = None, x: str = "episodes",
                           title: str = "Return per episode during training") -> Figure:
    """The runs' learning curves on one axis (the paper's Figure 6): per run its raw line (faint), its
    smoothed line (labelled), and for several seeds a band of one sample sd."""
    if x not in X_AXES:
        raise ValueError(f"x must be one of {X_AXES}, got {x!r}")
    labels = list(labels) if labels is not None else [Path(r).name for r in runs]
    fig = Figure(figsize=(8, 4.5), dpi=120)
    ax = fig.subplots()
    for i, (run, label) in enumerate(zip(runs, labels, strict=True)):
        lines = finished_lines(run)
        color = f"C{i}"
        xs = np.cumsum([r["episodes"] for r in lines]) if x == "episodes" else np.array([r["env_steps"] for r in lines])
        ys = np.array([r["mean_return"] for r in lines])
        stages = [r["stage"] for r in lines]
        window = max(1, len(ys) // 20)
        mean = smooth_stages(ys, stages, window)
        ax.plot(xs, ys, color=color, alpha=0.2, linewidth=0.8)
        ax.plot(xs, mean, color=color, linewidth=2.0, label=label)
        if "per_seed" in lines[0]:
            sd = smooth_stages(np.array([mean_sd(r["per_seed"]["mean_return"])[1] for r in lines]), stages, window)
            ax.fill_between(xs, mean - sd, mean + sd, color=color, alpha=0.15, linewidth=0)
        starts = [j for j in range(len(stages)) if j == 0 or stages[j] != stages[j - 1]]
        for j in starts if len(starts) > 1 else []:  # a one-stage run has no boundaries to name
            at = xs[max(j - 1, 0)]
            if j > 0:
                ax.axvline(at, color=color, linestyle=":", linewidth=1.0)
            ax.text(at, 0.99 - 0.05 * i, f" {stages[j]}", color=color, va="top", fontsize=8,
                    transform=ax.get_xaxis_transform())
    return finished_figure(fig, ax, "episodes" if x == "episodes" else "env steps", title)


def learning_curves(runs: Sequence[Path], out: Path, labels: Sequence[str] | None = None, x: str = "episodes",
                    title: str = "Return per episode during training") -> Path:
    """`learning_curves_figure` written to `out` as PNG (the paper's Figure 6); returns `out`."""
    return save(learning_curves_figure(runs, labels, x, title), out)


def seed_curves_figure(groups: Sequence[Sequence[Path]], labels: Sequence[str],
                       title: str = "Return per episode during training, over seeds") -> Figure:
    """One curve per group of runs (the seeds of one config): at each chunk that every run of the group
    logged, the mean over them of the chunk's return per episode (each run smoothed over about 5% of it,
    within stages), and a band from the lowest seed to the highest."""
    fig = Figure(figsize=(8, 4.5), dpi=120)
    ax = fig.subplots()
    for i, (runs, label) in enumerate(zip(groups, labels, strict=True)):
        curves = []
        for run in runs:
            lines = finished_lines(run)
            ys = np.array([r["mean_return"] for r in lines])
            smoothed = smooth_stages(ys, [r["stage"] for r in lines], max(1, len(ys) // 20))
            curves.append(dict(zip((r["env_steps"] for r in lines), smoothed, strict=True)))
        steps = sorted(set.intersection(*(set(c) for c in curves)))
        if not steps:
            raise ValueError(f"{label}: its runs share no logged env step (other num_envs or iters_per_chunk?)")
        ys = np.array([[c[s] for s in steps] for c in curves])
        ax.plot(steps, ys.mean(axis=0), color=f"C{i}", linewidth=2.0, label=f"{label} ({len(runs)} seeds)")
        ax.fill_between(steps, ys.min(axis=0), ys.max(axis=0), color=f"C{i}", alpha=0.2, linewidth=0)
    return finished_figure(fig, ax, "env steps", title)


def seed_curves(groups: Sequence[Sequence[Path]], out: Path, labels: Sequence[str]) -> Path:
    """`seed_curves_figure` written to `out` as PNG; returns `out`."""
    return save(seed_curves_figure(groups, labels), out)


def league_curves_figure(run: Path, names: Sequence[str]) -> Figure:
    """A's recent win rate (left) and the draw weight (right) against each league member over training,
    from the `league_win_rate` / `league_weights` lists of a run's metrics.jsonl (the mean over seeds);
    a member is drawn from the first chunk it was played or weighted in."""
    lines = [r for r in MetricsLog(Path(run) / "metrics.jsonl").read() if "league_win_rate" in r]
    if not lines:
        raise ValueError(f"{run}: no league figures in metrics.jsonl to plot")
    xs = np.array([r["env_steps"] for r in lines])
    rates, weights = (np.array([r[k] for r in lines]) for k in ("league_win_rate", "league_weights"))
    games = np.array([r["league_games"] for r in lines])
    fig = Figure(figsize=(11, 4.5), dpi=120)
    ax_w, ax_d = fig.subplots(1, 2)
    for j, name in enumerate(names[: rates.shape[1]]):
        seen = (games[:, j] > 0) | (weights[:, j] > 0)
        if not seen.any():
            continue
        start = int(np.argmax(seen))
        ax_w.plot(xs[start:], rates[start:, j], color=f"C{j % 10}", label=name,
                  linestyle="-" if j < 10 else "--")
        ax_d.plot(xs[start:], weights[start:, j], color=f"C{j % 10}", linestyle="-" if j < 10 else "--")
    stages = [r["stage"] for r in lines]
    for j in range(1, len(stages)):
        if stages[j] != stages[j - 1]:
            for ax in (ax_w, ax_d):
                ax.axvline(xs[j - 1], color="grey", linestyle=":", linewidth=1.0)
                ax.text(xs[j - 1], 0.99, f" {stages[j]}", va="top", fontsize=8, transform=ax.get_xaxis_transform())
    ax_w.set_title("A's recent win rate against each member")
    ax_w.set_ylim(0, 1)
    ax_d.set_title("draw weight of each member")
    for ax in (ax_w, ax_d):
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
    ax_w.legend(loc="lower left", fontsize=7, ncol=2)
    fig.tight_layout()
    return fig


def league_curves(run: Path, out: Path, names: Sequence[str]) -> Path:
    """`league_curves_figure` written to `out` as PNG; returns `out`."""
    return save(league_curves_figure(run, names), out)


def run_curves(run: Path, names: Sequence[str]) -> list[str]:
    """A training run's plots/learning_curve.png and plots/league.png (the league's member `names`), drawn
    as a stage ends; returns a warning per figure that could not be drawn (a figure never costs the run)."""
    plots, warnings = Path(run) / "plots", []
    for out, draw in ((plots / "learning_curve.png", lambda o: learning_curves([run], o, labels=[Path(run).name])),
                      (plots / "league.png", lambda o: league_curves(run, o, names))):
        try:
            draw(out)
        except Exception as e:  # whatever went wrong in drawing, the run goes on
            warnings.append(f"could not draw {out}: {e}")
    return warnings
