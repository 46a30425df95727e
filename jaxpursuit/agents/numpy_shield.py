"""The safety filter of `jaxpursuit.env.shield` in plain NumPy, for a deployed actor (this module imports only
NumPy): the same rule, backups, grid and modes, on the raw world state and the constants an export holds.

    from jaxpursuit.agents import numpy_actor
    policy = numpy_actor.load("policy.npz")
    action = policy.act(policy.observe(me, other, obstacles))
    action, intervened = policy.shield(action, me, obstacles)   # the nearest safe action

A car and the obstacles are given as for `numpy_observation.observe`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

MODES = ("nearest", "backup")
STRAIGHT_STEPS = 12
BACKUPS = tuple((k, s) for k in range(STRAIGHT_STEPS + 1) for s in (-1.0, 1.0)) + ((0, 0.0),)  # (k, steering)
UNCERTIFIED = 1.0e3
GRID = tuple((a, s) for a in (-1.0, 0.0, 1.0) for s in (-1.0, -0.5, 0.0, 0.5, 1.0))
# The constants the filter needs (EnvParams fields), stored in an export as shield/<name>.
CONSTANTS = ("x_min", "x_max", "y_min", "y_max", "l_r", "l_f", "dt", "a_min", "a_max", "delta_min", "delta_max",
             "v_min", "v_max", "car_radius", "shield_margin")


def clearance(x: float, y: float, obstacles: Mapping, c: Mapping) -> float:
    """Distance from a point to the nearest obstacle surface or arena wall (negative inside)."""
    d = min(x - c["x_min"], c["x_max"] - x, y - c["y_min"], c["y_max"] - y)
    centers = np.asarray(obstacles.get("centers", np.zeros((0, 2))), np.float64).reshape(-1, 2)
    if not len(centers):
        return float(d)
    sizes = np.asarray(obstacles["sizes"], np.float64).reshape(-1, 2)
    angles = np.asarray(obstacles["angles"], np.float64).reshape(-1)
    box = np.asarray(obstacles["kinds"]).reshape(-1) == 1
    cos, sin = np.cos(angles), np.sin(angles)
    rx, ry = x - centers[:, 0], y - centers[:, 1]
    lx, ly = cos * rx + sin * ry, -sin * rx + cos * ry
    qx, qy = np.abs(lx) - sizes[:, 0], np.abs(ly) - sizes[:, 1]
    box_d = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0)) + np.minimum(np.maximum(qx, qy), 0.0)
    circle_d = np.hypot(rx, ry) - sizes[:, 0]
    return float(min(d, np.min(np.where(box, box_d, circle_d))))


def step_car(car: tuple, accel: float, steer: float, c: Mapping) -> tuple:
    """One Euler step of eqs (1)-(5), as `jaxpursuit.env.dynamics.step_car`; car = (x, y, phi, v)."""
    x, y, phi, v = car
    beta = np.arctan(c["l_r"] / (c["l_r"] + c["l_f"]) * np.tan(steer))
    x, y = x + c["dt"] * v * np.cos(phi + beta), y + c["dt"] * v * np.sin(phi + beta)
    phi = phi + c["dt"] * v * np.sin(beta) / c["l_r"]
    phi = phi - 2.0 * np.pi * np.ceil((phi - np.pi) / (2.0 * np.pi))
    return x, y, phi, float(np.clip(v + c["dt"] * accel, c["v_min"], c["v_max"]))


def physical(u: np.ndarray, c: Mapping) -> tuple[float, float]:
    u = np.clip(np.asarray(u, np.float64), -1.0, 1.0)
    return (c["a_min"] + 0.5 * (u[0] + 1.0) * (c["a_max"] - c["a_min"]),
            c["delta_min"] + 0.5 * (u[1] + 1.0) * (c["delta_max"] - c["delta_min"]))


def orbit_clearance(car: tuple, hold: tuple, obstacles: Mapping, c: Mapping) -> float | None:
    """The clearance of the car's disc on the orbit it keeps from `car` on with `hold` held, in closed
    form as `jaxpursuit.env.shield.orbit_clearance`; None where it keeps none (`shield.orbit`)."""
    x, y, phi, v = car
    accel, steer = hold
    if abs(float(np.clip(v + c["dt"] * accel, c["v_min"], c["v_max"])) - v) > 1e-6:
        return None
    if abs(v) <= 1e-6:
        return clearance(x, y, obstacles, c) - c["car_radius"]
    beta = np.arctan(c["l_r"] / (c["l_r"] + c["l_f"]) * np.tan(steer))
    chord = c["dt"] * v
    turn = chord * np.sin(beta) / c["l_r"]
    if abs(turn) <= 1e-6:
        return None
    psi, across = phi + beta, 0.5 * chord / np.tan(0.5 * turn)
    cx = x + 0.5 * chord * np.cos(psi) - across * np.sin(psi)
    cy = y + 0.5 * chord * np.sin(psi) + across * np.cos(psi)
    radius = abs(0.5 * chord / np.sin(0.5 * turn))
    walls = min(cx - c["x_min"], c["x_max"] - cx, cy - c["y_min"], c["y_max"] - cy) - radius
    centers = np.asarray(obstacles.get("centers", np.zeros((0, 2))), np.float64).reshape(-1, 2)
    if not len(centers):
        return float(walls - c["car_radius"])
    sizes = np.asarray(obstacles["sizes"], np.float64).reshape(-1, 2)
    angles = np.asarray(obstacles["angles"], np.float64).reshape(-1)
    box = np.asarray(obstacles["kinds"]).reshape(-1) == 1
    ex, ey = np.where(box, sizes[:, 0], 0.0), np.where(box, sizes[:, 1], 0.0)  # a circle: a point grown by r
    er = np.where(box, 0.0, sizes[:, 0])
    rx, ry = cx - centers[:, 0], cy - centers[:, 1]
    lx, ly = np.cos(angles) * rx + np.sin(angles) * ry, -np.sin(angles) * rx + np.cos(angles) * ry
    near = np.maximum(np.hypot(np.maximum(np.abs(lx) - ex, 0.0), np.maximum(np.abs(ly) - ey, 0.0)) - er, 0.0)
    far = np.hypot(np.abs(lx) + ex, np.abs(ly) + ey) + er
    return float(min(walls, np.min(np.maximum(near - radius, radius - far))) - c["car_radius"])


def path_clearance(car: tuple, first: tuple, straight: int, steer: float, obstacles: Mapping, c: Mapping,
                   horizon: int) -> float:
    """The smallest clearance of the car's disc over `horizon` steps (`first`, then full braking: `straight`
    steps straight, then at `steer`) and the orbit it then keeps; its path's less UNCERTIFIED where it
    keeps none clear."""
    ahead = physical((-1.0, 0.0), c)[1]
    smallest = np.inf
    for t in range(horizon):
        control = first if t == 0 else (c["a_min"], ahead if t <= straight else steer)
        car = step_car(car, *control, c)
        smallest = min(smallest, clearance(car[0], car[1], obstacles, c))
    path = smallest - c["car_radius"]
    ring = orbit_clearance(car, (c["a_min"], steer), obstacles, c)
    return path - UNCERTIFIED if ring is None or ring <= c["shield_margin"] else min(path, ring)


def margin(car: tuple, control: tuple, obstacles: Mapping, c: Mapping, horizon: int) -> float:
    return max(path_clearance(car, control, k, physical((-1.0, s), c)[1], obstacles, c, horizon) for k, s in BACKUPS)


def filter_action(action: np.ndarray, me: Mapping, obstacles: Mapping, constants: Mapping, horizon: int,
                  mode: str = "nearest") -> tuple[np.ndarray, bool]:
    """(action, intervened): the normalised `action` (2,) where it is safe, else its replacement, by the
    rule of `jaxpursuit.env.shield`."""
    if mode not in MODES:
        raise ValueError(f"shield_mode must be one of {MODES}, got {mode!r}")
    if not isinstance(horizon, int) or horizon < 1:
        raise ValueError(f"shield_horizon must be an int >= 1, got {horizon!r}")
    c = {k: float(constants[k]) for k in CONSTANTS}
    car = (float(me["x"]), float(me["y"]), float(me["phi"]), float(me["v"]))
    u = np.clip(np.asarray(action, np.float64).reshape(2), -1.0, 1.0)
    if margin(car, physical(u, c), obstacles, c, horizon) > c["shield_margin"]:
        return u.astype(np.float32), False
    if mode == "backup":
        firsts = [(-1.0, 0.0 if k > 0 else s) for k, s in BACKUPS]  # each backup's own first control
        scores = [path_clearance(car, physical(f, c), max(k - 1, 0), physical((-1.0, s), c)[1], obstacles, c, horizon)
                  for f, (k, s) in zip(firsts, BACKUPS, strict=True)]
        return np.asarray(firsts[int(np.argmax(scores))], np.float32), True
    grid = np.asarray(GRID)
    m = np.array([margin(car, physical(g, c), obstacles, c, horizon) for g in grid])
    safe = m > c["shield_margin"]
    distance = np.sum((grid - u) ** 2, axis=-1)
    best = int(np.argmin(np.where(safe, distance, np.inf))) if safe.any() else int(np.argmax(m))
    return grid[best].astype(np.float32), True
