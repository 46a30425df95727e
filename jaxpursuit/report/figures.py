"""The paper's episode figures from a recorded `Episode`, written as PNG (atomically):

- `trajectory`: Figures 7-9 and 11(a)-(c) - the arena and obstacles to scale, both paths, the cars
  drawn and numbered at sampled instants (the same number is the same time), B's attack sector and
  best attack point p0,B at those instants.
- `timeseries`: Figures 8(c)-(d), 10 and 11(d)-(e) - the distance between the cars and both attack
  angles over the episode, shaded where A has the advantage (Delta I1 > 0, eq 30).
- `snapshot`: the scene at one instant with A's lidar rays (solid to a hit, dotted where nothing is
  in range) and B's attack sector.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure  # not pyplot: no global backend or figure state, headless anywhere

from jaxpursuit.report import draw
from jaxpursuit.report.record import Episode
from jaxpursuit.runs.atomic import replacing


def save(fig: Figure, out: Path | str) -> Path:
    """Write `fig` to `out` (format from the suffix) atomically: never a half-written image."""
    with replacing(out) as tmp:
        fig.savefig(tmp)
    return Path(out)


def view_box(ep: Episode, margin: float = 12.0) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1): a square around both paths with `margin`, inside the arena."""
    p = ep.params
    xy = ep.pos.reshape(-1, 2)
    lo, hi = xy.min(0) - margin, xy.max(0) + margin
    side = max(hi - lo)
    mid = (lo + hi) / 2
    x0, x1 = max(p["x_min"] - 2, mid[0] - side / 2), min(p["x_max"] + 2, mid[0] + side / 2)
    y0, y1 = max(p["y_min"] - 2, mid[1] - side / 2), min(p["y_max"] + 2, mid[1] + side / 2)
    return x0, x1, y0, y1


def frame(ax, ep: Episode, labels: bool = True) -> None:
    """Square axes in metres around both paths (`view_box`)."""
    x0, x1, y0, y1 = view_box(ep)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    if labels:
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")


def instants(ep: Episode, marks: int) -> np.ndarray:
    """`marks` state indices evenly spread from the start to the end of the episode."""
    return np.unique(np.linspace(0, ep.steps, max(marks, 1)).round().astype(int))


def outcome(ep: Episode) -> str:
    adv = float(np.sum(ep.delta_i1))
    who = "A" if adv > 0 else "B" if adv < 0 else "neither"
    ended = {(True, False): "A collided", (False, True): "B collided", (True, True): "both collided"}
    captured = {(True, False): "A captured B", (False, True): "B captured A"}
    rewarded = ep.params.get("capture_reward", 0.0) > 0  # a capture ends an episode only where it is rewarded
    end = ended.get(ep.collided) or (rewarded and captured.get(ep.captured)) or "time limit"
    return f"{ep.steps} steps ({end}); advantage to {who}, p1 {np.mean(ep.delta_i1 > 0):.0%}"


def trajectory_figure(ep: Episode, marks: int = 6, title: str | None = None) -> Figure:
    """Both cars' paths among the obstacles, the cars numbered at `marks` instants, B's attack sector."""
    fig = Figure(figsize=(6.4, 6.4), dpi=110)
    ax = fig.subplots()
    draw.arena(ax, ep.params)
    draw.obstacles(ax, ep.obstacles)
    for car, name in ((0, "Car A"), (1, "Car B")):
        ax.plot(*ep.pos[car].T, color=draw.COLORS[car], linewidth=1.4, label=name, zorder=3)
    for number, i in enumerate(instants(ep, marks), start=1):
        draw.attack_sector(ax, ep.pos[1, i], ep.psi[1, i], ep.params, alpha=0.08)
        for car in (0, 1):
            draw.car(ax, ep.pos[car, i], ep.phi[car, i], draw.COLORS[car], number)
    for car in (0, 1):
        if ep.collided[car]:
            ax.plot(*ep.pos[car, -1], marker="X", color="black", markersize=10, zorder=7)
    frame(ax, ep)
    ax.set_title(title or outcome(ep), fontsize=9)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return fig


def trajectory(ep: Episode, out: Path | str, marks: int = 6, title: str | None = None) -> Path:
    """`trajectory_figure` written to `out` as PNG."""
    return save(trajectory_figure(ep, marks, title), out)


def _shade(ax, t: np.ndarray, where: np.ndarray, label: str | None) -> None:
    ax.fill_between(t, 0, 1, where=where, step="post", color="pink", alpha=0.6, linewidth=0,
                    transform=ax.get_xaxis_transform(), label=label)


def timeseries_figure(ep: Episode, title: str | None = None) -> Figure:
    """Distance between the cars and both attack angles against time, A's advantage shaded."""
    fig = Figure(figsize=(7.5, 5.5), dpi=110)
    ax_d, ax_a = fig.subplots(2, 1, sharex=True)
    t_step = ep.t[1:]  # Delta I1 belongs to the state after each step
    ahead = ep.delta_i1 > 0
    _shade(ax_d, t_step, ahead, "A has the advantage")
    ax_d.plot(ep.t, ep.distance, color="black", linewidth=1.3, label="distance")
    ax_d.axhline(ep.params["attack_dist"], color="0.4", linestyle="--", linewidth=0.8, label="attack distance")
    ax_d.set_ylabel("distance (m)")
    ax_d.legend(loc="upper right", fontsize=8)
    _shade(ax_a, t_step, ahead, None)
    angles = np.degrees(ep.attack_angle)
    for car, name in ((0, "Car A"), (1, "Car B")):
        ax_a.plot(ep.t, angles[car], color=draw.COLORS[car], linewidth=1.2, label=name)
    ax_a.axhline(np.degrees(ep.params["attack_angle"]), color="0.4", linestyle="--", linewidth=0.8,
                 label="attack angle")
    ax_a.set_ylim(0, 180)
    ax_a.set_ylabel("attack angle (deg)")
    ax_a.set_xlabel("time (s)")
    ax_a.legend(loc="upper right", fontsize=8)
    ax_d.set_title(title or outcome(ep), fontsize=9)
    for ax in (ax_d, ax_a):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def timeseries(ep: Episode, out: Path | str, title: str | None = None) -> Path:
    """`timeseries_figure` written to `out` as PNG."""
    return save(timeseries_figure(ep, title), out)


def snapshot_figure(ep: Episode, i: int = 0, title: str | None = None) -> Figure:
    """The scene at state `i`: both cars, their paths so far, A's lidar rays and B's attack sector."""
    fig = Figure(figsize=(6.4, 6.4), dpi=110)
    ax = fig.subplots()
    draw.arena(ax, ep.params)
    draw.obstacles(ax, ep.obstacles)
    lidar = ep.lidar[0, i]
    segments = draw.ray_segments(ep.pos[0, i], ep.psi[0, i], lidar, ep.ray_offsets, ep.params["lidar_range"])
    draw.rays(ax, segments, np.isfinite(lidar))
    draw.attack_sector(ax, ep.pos[1, i], ep.psi[1, i], ep.params)
    for car in (0, 1):
        ax.plot(*ep.pos[car, : i + 1].T, color=draw.COLORS[car], linewidth=1.2, label=("Car A", "Car B")[car])
        draw.car(ax, ep.pos[car, i], ep.phi[car, i], draw.COLORS[car])
    frame(ax, ep)
    seen = ", ".join("-" if not np.isfinite(d) else f"{d:.1f}" for d in lidar)
    ax.set_title(title or f"t = {ep.t[i]:.1f} s; A's lidar (m): {seen}", fontsize=8)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return fig


def snapshot(ep: Episode, out: Path | str, i: int = 0, title: str | None = None) -> Path:
    """`snapshot_figure` written to `out` as PNG."""
    return save(snapshot_figure(ep, i, title), out)
