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
QUICK = tuple(i for i, (k, _) in enumerate(BACKUPS) if k == 0)  # the grid's other controls' backups
PROPOSAL = tuple(i for i, (k, _) in enumerate(BACKUPS) if k in (0, 4, 8, 12))  # a proposed control's
BRAKING = tuple(i for i, (a, s) in enumerate(GRID) if a == -1.0 and s == 0.0)  # checked with every backup
CLEAR_CAP = 2.0  # m above shield_margin beyond which clearances count alike
# The constants the filter needs (EnvParams fields), stored in an export as shield/<name>.
CONSTANTS = ("x_min", "x_max", "y_min", "y_max", "l_r", "l_f", "dt", "a_min", "a_max", "delta_min", "delta_max",
             "v_min", "v_max", "car_radius", "shield_margin")


def obstacle_distances(x: np.ndarray, y: np.ndarray, obstacles: Mapping) -> np.ndarray:
    """(..., K) signed distance from points (any shape) to each of the K obstacles' surfaces (negative
    inside); K = 0 where there are none."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    o = _shapes(obstacles)
    if o is None:
        return np.zeros(x.shape + (0,))
    rx, ry = x[..., None] - o["cx"], y[..., None] - o["cy"]
    lx, ly = o["cos"] * rx + o["sin"] * ry, -o["sin"] * rx + o["cos"] * ry
    qx, qy = np.abs(lx) - o["ex"], np.abs(ly) - o["ey"]
    return np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0)) + np.minimum(np.maximum(qx, qy), 0.0) - o["er"]


def clearance(x: np.ndarray, y: np.ndarray, obstacles: Mapping, c: Mapping) -> np.ndarray:
    """Distance from points (any shape) to the nearest obstacle surface or arena wall (negative inside)."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    d = np.minimum(np.minimum(x - c["x_min"], c["x_max"] - x), np.minimum(y - c["y_min"], c["y_max"] - y))
    sdf = obstacle_distances(x, y, obstacles)
    return np.minimum(d, np.min(sdf, axis=-1)) if sdf.shape[-1] else d


def _shapes(obstacles: Mapping) -> dict[str, np.ndarray] | None:
    """The obstacles as rounded boxes (a box: half extents, grown by 0; a circle: a point grown by r)."""
    centers = np.asarray(obstacles.get("centers", np.zeros((0, 2))), np.float64).reshape(-1, 2)
    if not len(centers):
        return None
    sizes = np.asarray(obstacles["sizes"], np.float64).reshape(-1, 2)
    angles = np.asarray(obstacles["angles"], np.float64).reshape(-1)
    box = np.asarray(obstacles["kinds"]).reshape(-1) == 1
    return {"cx": centers[:, 0], "cy": centers[:, 1], "cos": np.cos(angles), "sin": np.sin(angles),
            "ex": np.where(box, sizes[:, 0], 0.0), "ey": np.where(box, sizes[:, 1], 0.0),
            "er": np.where(box, 0.0, sizes[:, 0])}


def step_car(car: tuple, accel: np.ndarray, steer: np.ndarray, c: Mapping) -> tuple:
    """One Euler step of eqs (1)-(5), as `jaxpursuit.env.dynamics.step_car`, elementwise over arrays;
    car = (x, y, phi, v)."""
    x, y, phi, v = car
    beta = np.arctan(c["l_r"] / (c["l_r"] + c["l_f"]) * np.tan(steer))
    x, y = x + c["dt"] * v * np.cos(phi + beta), y + c["dt"] * v * np.sin(phi + beta)
    phi = phi + c["dt"] * v * np.sin(beta) / c["l_r"]
    phi = phi - 2.0 * np.pi * np.ceil((phi - np.pi) / (2.0 * np.pi))
    return x, y, phi, np.clip(v + c["dt"] * accel, c["v_min"], c["v_max"])


def physical(u: np.ndarray, c: Mapping) -> tuple[np.ndarray, np.ndarray]:
    """Normalised (..., 2) controls to (acceleration, steering) in physical units."""
    u = np.clip(np.asarray(u, np.float64), -1.0, 1.0)
    return (c["a_min"] + 0.5 * (u[..., 0] + 1.0) * (c["a_max"] - c["a_min"]),
            c["delta_min"] + 0.5 * (u[..., 1] + 1.0) * (c["delta_max"] - c["delta_min"]))


def orbit_clearance(car: tuple, accel: np.ndarray, steer: np.ndarray, obstacles: Mapping, c: Mapping) -> np.ndarray:
    """The clearance of the car's disc on the orbit it keeps from `car` on with (accel, steer) held, in
    closed form as `jaxpursuit.env.shield.orbit_clearance`; NaN where it keeps none (`shield.orbit`)."""
    x, y, phi, v = car
    steady = np.abs(np.clip(v + c["dt"] * accel, c["v_min"], c["v_max"]) - v) <= 1e-6
    stopped = np.abs(v) <= 1e-6
    beta = np.arctan(c["l_r"] / (c["l_r"] + c["l_f"]) * np.tan(steer))
    chord = c["dt"] * v
    turn = chord * np.sin(beta) / c["l_r"]
    turning = np.abs(turn) > 1e-6
    half = np.where(turning, 0.5 * turn, 1.0)
    psi, across = phi + beta, 0.5 * chord / np.tan(half)
    cx = np.where(stopped, x, x + 0.5 * chord * np.cos(psi) - across * np.sin(psi))
    cy = np.where(stopped, y, y + 0.5 * chord * np.sin(psi) + across * np.cos(psi))
    radius = np.where(stopped, 0.0, np.abs(0.5 * chord / np.sin(half)))
    walls = np.minimum(np.minimum(cx - c["x_min"], c["x_max"] - cx), np.minimum(cy - c["y_min"], c["y_max"] - cy))
    clear = walls - radius
    o = _shapes(obstacles)
    if o is not None:
        rx, ry = cx[..., None] - o["cx"], cy[..., None] - o["cy"]
        lx, ly = np.abs(o["cos"] * rx + o["sin"] * ry), np.abs(-o["sin"] * rx + o["cos"] * ry)
        near = np.maximum(np.hypot(np.maximum(lx - o["ex"], 0.0), np.maximum(ly - o["ey"], 0.0)) - o["er"], 0.0)
        far = np.hypot(lx + o["ex"], ly + o["ey"]) + o["er"]
        clear = np.minimum(clear, np.min(np.maximum(near - radius[..., None], radius[..., None] - far), axis=-1))
    return np.where(steady & (stopped | turning), clear - c["car_radius"], np.nan)


def path_clearance(car: tuple, first: tuple, straight: np.ndarray, steer: np.ndarray, obstacles: Mapping,
                   c: Mapping, horizon: int) -> np.ndarray:
    """The smallest clearance of the car's disc over `horizon` steps (`first`, then full braking: `straight`
    steps straight, then at `steer`) and the orbit it then keeps, at most shield_margin + CLEAR_CAP,
    elementwise over the broadcast arguments; its path's less UNCERTIFIED where it keeps no orbit clear."""
    ahead = physical(np.array([-1.0, 0.0]), c)[1]
    shape = np.broadcast_shapes(np.shape(first[0]), np.shape(first[1]), np.shape(straight), np.shape(steer))
    car = tuple(np.broadcast_to(np.asarray(v, np.float64), shape) for v in car)
    smallest = np.full(shape, np.inf)
    for t in range(horizon):
        control = first if t == 0 else (c["a_min"], np.where(t <= straight, ahead, steer))
        car = step_car(car, *control, c)
        smallest = np.minimum(smallest, clearance(car[0], car[1], obstacles, c))
    path = np.minimum(smallest - c["car_radius"], c["shield_margin"] + CLEAR_CAP)
    ring = orbit_clearance(car, c["a_min"], steer, obstacles, c)
    ok = ~np.isnan(ring) & (np.nan_to_num(ring, nan=-np.inf) > c["shield_margin"])
    return np.where(ok, np.minimum(path, np.nan_to_num(ring)), path - UNCERTIFIED)


def margins(car: tuple, accel: np.ndarray, steer: np.ndarray, obstacles: Mapping, c: Mapping,
            horizon: int, backups: tuple[int, ...] | None = None) -> np.ndarray:
    """(N,) the best clearance over the backups (all, or those indexed by `backups`) after one step with
    each of N controls (physical)."""
    chosen = list(range(len(BACKUPS))) if backups is None else list(backups)
    straight = np.array([BACKUPS[i][0] for i in chosen])
    turn = physical(np.array([(-1.0, BACKUPS[i][1]) for i in chosen]), c)[1]
    first = (np.asarray(accel, np.float64)[:, None], np.asarray(steer, np.float64)[:, None])
    return np.max(path_clearance(car, first, straight[None], turn[None], obstacles, c, horizon), axis=1)


def grid_margins(car: tuple, obstacles: Mapping, c: Mapping, horizon: int) -> np.ndarray:
    """(len(GRID),) each grid control's margin: straight braking's over every backup, the others' over
    QUICK's, as `jaxpursuit.env.shield.grid_margins`."""
    ga, gs = physical(np.asarray(GRID), c)
    rest = [i for i in range(len(GRID)) if i not in BRAKING]
    m = np.empty(len(GRID))
    m[list(BRAKING)] = margins(car, ga[list(BRAKING)], gs[list(BRAKING)], obstacles, c, horizon)
    m[rest] = margins(car, ga[rest], gs[rest], obstacles, c, horizon, QUICK)
    return m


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
    if margins(car, *physical(u[None], c), obstacles, c, horizon, PROPOSAL)[0] > c["shield_margin"]:
        return u.astype(np.float32), False
    if mode == "backup":
        straight = np.array([k for k, _ in BACKUPS])
        locks = np.array([s for _, s in BACKUPS])
        firsts = np.stack([np.full(len(BACKUPS), -1.0), np.where(straight > 0, 0.0, locks)], -1)  # their own
        scores = path_clearance(car, physical(firsts, c), np.maximum(straight - 1, 0),
                                physical(np.stack([np.full(len(BACKUPS), -1.0), locks], -1), c)[1], obstacles, c,
                                horizon)
        return firsts[int(np.argmax(scores))].astype(np.float32), True
    grid = np.asarray(GRID)
    m = grid_margins(car, obstacles, c, horizon)
    if not np.any(m > c["shield_margin"]):  # none safe by its own backups: every control gets every backup
        m = margins(car, *physical(grid, c), obstacles, c, horizon)
    safe = m > c["shield_margin"]
    distance = np.sum((grid - u) ** 2, axis=-1)
    best = int(np.argmin(np.where(safe, distance, np.inf))) if safe.any() else int(np.argmax(m))
    return grid[best].astype(np.float32), True
