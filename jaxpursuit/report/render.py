"""One env state as an RGB image (the wrappers' ``render_mode="rgb_array"``): the whole arena to scale,
obstacles, both cars, A's lidar rays and B's attack sector with its best attack point."""

from __future__ import annotations

import jax
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from jaxpursuit.env import EnvParams, PursuitEnv, dynamics, scene
from jaxpursuit.env.pursuit import EnvState
from jaxpursuit.report import draw
from jaxpursuit.report.record import used_obstacles


def rgb_array(env: PursuitEnv, state: EnvState, params: EnvParams, size: int = 400) -> np.ndarray:
    """(size, size, 3) uint8 picture of one (unbatched) `state`."""
    state, params = jax.device_get((state, params))
    p = {k: float(getattr(params, k)) for k in ("x_min", "x_max", "y_min", "y_max", "attack_angle", "attack_dist",
                                                  "lidar_range")}
    fig = Figure(figsize=(size / 100, size / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_axis_off()
    ax.set_xlim(p["x_min"] - 2, p["x_max"] + 2)
    ax.set_ylim(p["y_min"] - 2, p["y_max"] + 2)
    ax.set_aspect("equal")
    draw.arena(ax, p)
    draw.obstacles(ax, used_obstacles(state.obstacles))
    cars = (state.car_a, state.car_b)
    xy = [np.array([float(c.x), float(c.y)]) for c in cars]
    psi = [float(dynamics.heading(c, params.l_r, params.l_f)) for c in cars]
    lidar = np.asarray(env.lidar(state, params, "A"))
    offsets = np.asarray(scene.ray_offsets(env.n_rays, params.lidar_fov))
    draw.rays(ax, draw.ray_segments(xy[0], psi[0], lidar, offsets, p["lidar_range"]), np.isfinite(lidar))
    draw.attack_sector(ax, xy[1], psi[1], p, alpha=0.15)
    for i, c in enumerate(cars):
        draw.car(ax, xy[i], float(c.phi), draw.COLORS[i])
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
