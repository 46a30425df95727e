"""The env's observation in plain NumPy, from the raw world state, for a deployed actor (this module imports
only NumPy): what `jaxpursuit.env.observation.observe` and the lidar of `jaxpursuit.env.scene` compute,
with the constants an export file holds (`SPEC` names their layout).

    from jaxpursuit.agents import numpy_actor
    policy = numpy_actor.load("policy.npz")
    obs = policy.observe(me={"x": 3.0, "y": -2.0, "phi": 0.4, "v": 5.0, "delta": 0.0},
                         other={"x": 20.0, "y": 1.0, "phi": 2.0, "v": 4.0, "delta": 0.1},
                         obstacles={"centers": [[10, 0]], "sizes": [[2, 2]], "angles": [0], "kinds": [0]})
    action = policy.act(obs)

A car is its position (m), body angle phi (rad), speed v (m/s) and steering angle delta (rad); its
movement direction psi = phi + beta, with the slip angle beta of eq (5). An obstacle is a circle (kind 0,
radius in sizes[:, 0]) or an oriented box (kind 1, half-extents in sizes, rotated by its angle).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

SPEC = "jaxpursuit-obs-v1"  # the layout below: its order, scaling and constants
MODES = ("egocentric", "paper", "egocentric_near")
# The constants the observation needs (EnvParams fields), stored in an export as obs/<name>.
CONSTANTS = ("x_min", "x_max", "y_min", "y_max", "v_max", "lidar_range", "lidar_fov", "attack_dist", "l_r", "l_f")
_EPS, _BIG = 1e-9, 1e30


def obs_size(mode: str, n_rays: int) -> int:
    return (8 if mode == "paper" else 12) + n_rays + (3 if mode == "egocentric_near" else 0)


def heading(car: Mapping, c: Mapping) -> float:
    """psi = phi + beta, beta = atan(l_r / (l_r + l_f) tan(delta)) (eq (5))."""
    return float(car["phi"]) + np.arctan(c["l_r"] / (c["l_r"] + c["l_f"]) * np.tan(float(car["delta"])))


def ray_offsets(n_rays: int, fov: float) -> np.ndarray:
    """Ray 0 along psi; rays 1..n-1 evenly over [-fov/2, fov/2] (fov = 2 pi: evenly round, skipping ray 0)."""
    if n_rays == 1:
        return np.zeros(1, np.float32)
    m = n_rays - 1
    if fov >= 2.0 * np.pi - 1e-6:
        rest = 2.0 * np.pi * np.arange(1, n_rays) / n_rays
    else:
        rest = fov * (np.arange(m) / max(m - 1, 1) - 0.5) if m > 1 else np.array([0.5 * fov])
    return np.concatenate([[0.0], rest]).astype(np.float32)


def _inverse(d: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return np.where(np.abs(d) < _EPS, np.where(d < 0.0, -_BIG, _BIG), 1.0 / np.where(d == 0.0, 1.0, d))


def ray_distances(ox: float, oy: float, dx: np.ndarray, dy: np.ndarray, obstacles: Mapping,
                  c: Mapping) -> np.ndarray:
    """The lidar reading of each unit ray (R,) from (ox, oy): the nearest wall or obstacle, inf beyond
    lidar_range, 0 from inside an obstacle or outside the arena."""
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(dx > _EPS, (c["x_max"] - ox) / np.where(dx > _EPS, dx, 1.0),
                      np.where(dx < -_EPS, (c["x_min"] - ox) / np.where(dx < -_EPS, dx, -1.0), np.inf))
        ty = np.where(dy > _EPS, (c["y_max"] - oy) / np.where(dy > _EPS, dy, 1.0),
                      np.where(dy < -_EPS, (c["y_min"] - oy) / np.where(dy < -_EPS, dy, -1.0), np.inf))
    inside = c["x_min"] <= ox <= c["x_max"] and c["y_min"] <= oy <= c["y_max"]
    t = np.minimum(tx, ty) if inside else np.zeros_like(dx)
    centers = np.asarray(obstacles.get("centers", np.zeros((0, 2))), np.float64).reshape(-1, 2)
    if len(centers):
        sizes = np.asarray(obstacles["sizes"], np.float64).reshape(-1, 2)
        angles = np.asarray(obstacles["angles"], np.float64).reshape(-1)
        box = np.asarray(obstacles["kinds"]).reshape(-1) == 1
        ddx, ddy = dx[:, None], dy[:, None]  # (R, 1) against (K,)
        rx, ry = ox - centers[:, 0], oy - centers[:, 1]
        r = sizes[:, 0]
        b = rx * ddx + ry * ddy
        cc = rx * rx + ry * ry - r * r
        disc = b * b - cc
        tc = -b - np.sqrt(np.maximum(disc, 0.0))
        t_circle = np.where(cc <= 0.0, 0.0, np.where((disc >= 0.0) & (tc >= 0.0), tc, np.inf))
        cos, sin = np.cos(angles), np.sin(angles)
        lx, ly = cos * rx + sin * ry, -sin * rx + cos * ry
        ldx, ldy = cos * ddx + sin * ddy, -sin * ddx + cos * ddy
        ix, iy = _inverse(ldx), _inverse(ldy)
        hx, hy = sizes[:, 0], sizes[:, 1]
        tx1, tx2 = (-hx - lx) * ix, (hx - lx) * ix
        ty1, ty2 = (-hy - ly) * iy, (hy - ly) * iy
        near = np.maximum(np.minimum(tx1, tx2), np.minimum(ty1, ty2))
        far = np.minimum(np.maximum(tx1, tx2), np.maximum(ty1, ty2))
        in_box = (np.abs(lx) <= hx) & (np.abs(ly) <= hy)
        t_box = np.where(in_box, 0.0, np.where((near <= far) & (far >= 0.0), np.maximum(near, 0.0), np.inf))
        t = np.minimum(t, np.min(np.where(box, t_box, t_circle), axis=-1))
    return np.where(t <= c["lidar_range"], t, np.inf)


def nearest_surface(x: float, y: float, obstacles: Mapping, c: Mapping) -> tuple[float, float, float]:
    """(distance, nx, ny): the distance from (x, y) to the nearest obstacle surface or wall and that
    surface's unit outward normal there (a circle is a box of no extent grown by its radius)."""
    d = [x - c["x_min"], c["x_max"] - x, y - c["y_min"], c["y_max"] - y]
    nx, ny = [1.0, -1.0, 0.0, 0.0], [0.0, 0.0, 1.0, -1.0]
    centers = np.asarray(obstacles.get("centers", np.zeros((0, 2))), np.float64).reshape(-1, 2)
    if len(centers):
        sizes = np.asarray(obstacles["sizes"], np.float64).reshape(-1, 2)
        angles = np.asarray(obstacles["angles"], np.float64).reshape(-1)
        box = np.asarray(obstacles["kinds"]).reshape(-1) == 1
        ex, ey = np.where(box, sizes[:, 0], 0.0), np.where(box, sizes[:, 1], 0.0)
        er = np.where(box, 0.0, sizes[:, 0])
        cos, sin = np.cos(angles), np.sin(angles)
        rx, ry = x - centers[:, 0], y - centers[:, 1]
        lx, ly = cos * rx + sin * ry, -sin * rx + cos * ry
        qx, qy = np.abs(lx) - ex, np.abs(ly) - ey
        mx, my = np.maximum(qx, 0.0), np.maximum(qy, 0.0)
        out = np.hypot(mx, my)
        sx, sy = np.where(lx < 0.0, -1.0, 1.0), np.where(ly < 0.0, -1.0, 1.0)
        inv = 1.0 / np.maximum(out, 1e-6)
        gx = np.where(out > 0.0, sx * mx * inv, np.where(qx >= qy, sx, 0.0))
        gy = np.where(out > 0.0, sy * my * inv, np.where(qx >= qy, 0.0, sy))
        d += list(out + np.minimum(np.maximum(qx, qy), 0.0) - er)
        nx += list(cos * gx - sin * gy)
        ny += list(sin * gx + cos * gy)
    i = int(np.argmin(d))
    return float(d[i]), float(nx[i]), float(ny[i])


def lidar(car: Mapping, obstacles: Mapping, n_rays: int, c: Mapping) -> np.ndarray:
    """The car's n_rays lidar distances about its movement direction."""
    psi = heading(car, c)
    angles = psi + ray_offsets(n_rays, float(c["lidar_fov"])).astype(np.float64)
    return ray_distances(float(car["x"]), float(car["y"]), np.cos(angles), np.sin(angles), obstacles, c)


def observe(mode: str, n_rays: int, constants: Mapping, me: Mapping, other: Mapping,
            obstacles: Mapping) -> np.ndarray:
    """The observation of car `me` (float32, `obs_size(mode, n_rays)` entries), as the env builds it."""
    if mode not in MODES:
        raise ValueError(f"obs_mode must be one of {MODES}, got {mode!r}")
    c = {k: float(constants[k]) for k in CONSTANTS}
    cx, cy = 0.5 * (c["x_min"] + c["x_max"]), 0.5 * (c["y_min"] + c["y_max"])
    half_w, half_h = 0.5 * (c["x_max"] - c["x_min"]), 0.5 * (c["y_max"] - c["y_min"])

    def scaled(car: Mapping) -> list[float]:
        return [(float(car["x"]) - cx) / half_w, (float(car["y"]) - cy) / half_h]

    scan = np.minimum(lidar(me, obstacles, n_rays, c), c["lidar_range"]) / c["lidar_range"]
    if mode == "paper":
        parts = [*scaled(me), float(me["phi"]) / np.pi, float(me["v"]) / c["v_max"],
                 *scaled(other), float(other["phi"]) / np.pi, float(other["v"]) / c["v_max"]]
        return np.concatenate([np.asarray(parts), scan]).astype(np.float32)
    psi_me, psi_other = heading(me, c), heading(other, c)
    cos, sin = np.cos(psi_me), np.sin(psi_me)
    c_o, s_o = np.cos(psi_other), np.sin(psi_other)

    def local(x: float, y: float) -> list[float]:
        return [cos * x + sin * y, -sin * x + cos * y]

    dx, dy = float(other["x"]) - float(me["x"]), float(other["y"]) - float(me["y"])
    diagonal = np.hypot(c["x_max"] - c["x_min"], c["y_max"] - c["y_min"])
    head = [*local(dx, dy), *local(dx - c["attack_dist"] * c_o, dy - c["attack_dist"] * s_o)]
    parts = [*(np.asarray(head) / diagonal), *local(c_o, s_o), float(me["v"]) / c["v_max"],
             float(other["v"]) / c["v_max"], *scaled(me), cos, sin]
    near = []
    if mode == "egocentric_near":  # the nearest surface all round, toward it in my frame
        d, nx, ny = nearest_surface(float(me["x"]), float(me["y"]), obstacles, c)
        seen = float(d < c["lidar_range"])
        out = 1.0 if d < 0.0 else -1.0
        near = [min(max(d, 0.0), c["lidar_range"]) / c["lidar_range"], *(seen * v for v in local(out * nx, out * ny))]
    return np.concatenate([np.asarray(parts), scan, np.asarray(near)]).astype(np.float32)
