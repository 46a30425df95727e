"""Drawing primitives on a matplotlib Axes, in metres: the arena, obstacles to scale (circles and
rotated boxes), a car, B's attack sector and best attack point, A's lidar rays."""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.patches import Circle, Polygon, Rectangle, Wedge

COLORS = ("tab:red", "tab:blue")  # car A, car B
CAR_LENGTH, CAR_WIDTH = 4.0, 1.8  # drawn size (m); the collision disc is params["car_radius"]
SECTOR_RADIUS = 3.0  # the attack sector is drawn out to this many attack_dist behind the car


def box_corners(center: np.ndarray, half: np.ndarray, angle: float) -> np.ndarray:
    """(4, 2) corners of a box of half-extents `half` rotated by `angle` about `center`."""
    c, s = np.cos(angle), np.sin(angle)
    local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half
    return center + local @ np.array([[c, s], [-s, c]])


def arena(ax: Axes, params: dict) -> None:
    ax.add_patch(Rectangle((params["x_min"], params["y_min"]), params["x_max"] - params["x_min"],
                           params["y_max"] - params["y_min"], fill=False, edgecolor="black", linewidth=1.5))


def obstacles(ax: Axes, obs: dict) -> None:
    """Each obstacle to scale: a circle of radius sizes[:, 0], or a box of half-extents sizes rotated by angle."""
    style = {"facecolor": "0.55", "edgecolor": "0.25", "linewidth": 0.8, "zorder": 2}
    for center, size, angle, kind in zip(obs["centers"], obs["sizes"], obs["angles"], obs["kinds"], strict=True):
        if kind == 1:
            ax.add_patch(Polygon(box_corners(center, size, angle), closed=True, **style))
        else:
            ax.add_patch(Circle(center, size[0], **style))


def car_outline(xy: np.ndarray, phi: float) -> np.ndarray:
    """(5, 2) outline of a car at `xy` with body angle `phi`: a box with a pointed nose."""
    c, s = np.cos(phi), np.sin(phi)
    h, w = CAR_LENGTH / 2, CAR_WIDTH / 2
    local = np.array([[-h, -w], [0.6 * h, -w], [h, 0.0], [0.6 * h, w], [-h, w]])
    return xy + local @ np.array([[c, s], [-s, c]])


def car(ax: Axes, xy: np.ndarray, phi: float, color: str, number: int | None = None, alpha: float = 1.0) -> Polygon:
    patch = ax.add_patch(Polygon(car_outline(xy, phi), closed=True, facecolor=color, edgecolor="black",
                                 linewidth=0.6, alpha=alpha, zorder=5))
    if number is not None:
        ax.annotate(str(number), xy, xytext=(4, 4), textcoords="offset points", fontsize=8, color=color,
                    fontweight="bold", zorder=6)
    return patch


def sector_angles(psi: float, params: dict) -> tuple[float, float]:
    """(theta1, theta2) in degrees of the rear attack sector of a car moving along psi: half-angle
    attack_angle about -psi (rewards.in_attack_sector)."""
    back, half = np.degrees(psi) + 180.0, np.degrees(params["attack_angle"])
    return back - half, back + half


def attack_sector(ax: Axes, xy: np.ndarray, psi: float, params: dict, color: str = COLORS[1],
                  alpha: float = 0.12) -> Wedge:
    """The attack sector behind a car (apex at the car) and its best attack point p0 (eq 6)."""
    wedge = ax.add_patch(Wedge(tuple(xy), SECTOR_RADIUS * params["attack_dist"], *sector_angles(psi, params),
                               facecolor=color, edgecolor=color, alpha=alpha, zorder=1))
    p0 = xy - params["attack_dist"] * np.array([np.cos(psi), np.sin(psi)])
    ax.plot(*p0, marker="x", color=color, markersize=5, zorder=4)
    return wedge


def ray_segments(xy: np.ndarray, psi: float, lidar: np.ndarray, offsets: np.ndarray, reach: float) -> np.ndarray:
    """(n_rays, 2, 2) segments from the car to each ray's hit, or to `reach` where it sees nothing."""
    d = np.where(np.isfinite(lidar), lidar, reach)
    ang = psi + offsets
    ends = xy + d[:, None] * np.stack([np.cos(ang), np.sin(ang)], -1)
    return np.stack([np.broadcast_to(xy, ends.shape), ends], axis=1)


def rays(ax: Axes, segments: np.ndarray, hit: np.ndarray, color: str = COLORS[0]) -> LineCollection:
    """Lidar rays: solid to a hit, dotted where nothing is within range."""
    styles = ["solid" if h else "dotted" for h in hit]
    lines = LineCollection(segments, colors=color, linewidths=0.7, linestyles=styles, alpha=0.6, zorder=3)
    return ax.add_collection(lines)
