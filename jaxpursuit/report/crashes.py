"""Crash forensics: where and why a car hit an obstacle or a wall, one row per crash of a recorded episode.

Each row (`crash_row`) gives, for the car that crashed:

- situation: what the two cars were doing at the last step before the crash, from their attack angles
  (the angle between a car's movement direction and the line of sight to the other): ``chasing`` (B lies
  ahead of the car, the car behind B), ``chased`` (the other way round), ``head-on`` (each ahead of the
  other) or ``apart`` (neither);
- maneuver: its last applied control: ``full lock`` (|steering| >= 95% of the limit), ``braking``
  (acceleration < 0), both, or ``cruising``;
- speed: the speed it hit with (m/s, the speed of the crash step);
- obstacle: what it hit, the obstacle or wall nearest to where it ended (``circle``: its radius;
  ``box``: its half extents, m; ``wall``: which one);
- lidar_1s: its lidar's nearest return one second before the crash (m; None: no ray saw anything);
- safe_1s, safe_last: whether one control of the safety filter's grid (`jaxpursuit.env.shield.GRID`)
  was safe by the filter's rule (its predicted path with a backup maneuver keeps clear of everything over
  the filter's horizon) one second before, and at the last step before, the crash: a crash with
  ``safe_1s`` true was avoidable by steering or braking a second earlier.

`crash_rows` builds the table of a list of episodes, `markdown` lays it out and `last_seconds` cuts an
episode to its last 3 s for a picture.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxpursuit.agents import numpy_shield
from jaxpursuit.env import CarState, EnvParams, Obstacles, shield
from jaxpursuit.report.record import Episode

CARS = ("A", "B")
FULL_LOCK = 0.95  # of the steering limit


def situation(ep: Episode, car: int, i: int) -> str:
    """What the cars were doing at state `i` (see the module's docstring)."""
    angles = ep.attack_angle[:, i]
    mine, theirs = angles[car] < np.pi / 2, angles[1 - car] < np.pi / 2
    return {(True, False): "chasing", (False, True): "chased", (True, True): "head-on"}.get((mine, theirs), "apart")


def maneuver(control: np.ndarray, params: EnvParams) -> str:
    """The kind of one applied (acceleration, steering) (see the module's docstring)."""
    lock = abs(control[1]) >= FULL_LOCK * max(abs(float(params.delta_min)), abs(float(params.delta_max)))
    braking = control[0] < 0
    return {(True, True): "full lock, braking", (True, False): "full lock", (False, True): "braking"}.get(
        (bool(lock), bool(braking)), "cruising")


def struck(ep: Episode, car: int, params: EnvParams) -> dict:
    """The obstacle or wall nearest to where the car ended: its kind and size."""
    x, y = ep.pos[car, -1]
    walls = {"wall x_min": x - float(params.x_min), "wall x_max": float(params.x_max) - x,
             "wall y_min": y - float(params.y_min), "wall y_max": float(params.y_max) - y}
    best = min(walls, key=walls.get)
    out, nearest = {"kind": "wall", "which": best[5:], "size": None}, walls[best]
    o = ep.obstacles
    d = numpy_shield.obstacle_distances(x, y, o)
    if d.shape[-1] and d.min() < nearest:
        k = int(np.argmin(d))
        box = o["kinds"][k] == 1
        out = {"kind": "box" if box else "circle", "which": k,
               "size": [float(v) for v in o["sizes"][k]] if box else float(o["sizes"][k, 0])}
    return out


def make_safe_anywhere(params: EnvParams, horizon: int):
    """A jitted `safe_anywhere(car, obstacles) -> bool`: whether any control of the filter's grid is safe."""
    def safe_anywhere(car: CarState, obstacles: Obstacles) -> jax.Array:
        return jnp.any(shield.grid_margins(car, obstacles, params, horizon) > params.shield_margin)

    return jax.jit(safe_anywhere)


def obstacles_of(ep: Episode) -> Obstacles:
    o = ep.obstacles
    n = max(len(o["kinds"]), 1)  # one unused slot where there is none
    pad = n - len(o["kinds"])
    return Obstacles.make(np.concatenate([o["centers"], np.zeros((pad, 2))]),
                          np.concatenate([o["sizes"], np.ones((pad, 2))]), np.concatenate([o["angles"], np.zeros(pad)]),
                          np.concatenate([o["kinds"], np.zeros(pad, int)]).astype(int), np.arange(n) < len(o["kinds"]))


def crash_row(ep: Episode, car: int, params: EnvParams, safe_anywhere, episode: int) -> dict:
    """The forensics of `car`'s crash in `ep` (it must have crashed): see the module's docstring."""
    steps = ep.steps
    last = steps - 1  # the state the crash step started from
    back = max(last - int(round(1.0 / float(params.dt))) + 1, 0)  # one second (10 steps) before the crash
    obstacles = obstacles_of(ep)

    def car_at(i: int) -> CarState:
        f = jnp.float32
        return CarState(x=f(ep.pos[car, i, 0]), y=f(ep.pos[car, i, 1]), phi=f(ep.phi[car, i]), v=f(ep.v[car, i]),
                        delta=f(0.0))

    lidar = ep.lidar[car, back]
    return {"episode": episode, "car": CARS[car], "time": float(ep.t[-1]), "situation": situation(ep, car, last),
            "maneuver": maneuver(ep.control[car, last], params) if ep.control is not None else None,
            "speed": float(ep.v[car, last]), "obstacle": struck(ep, car, params),
            "lidar_1s": float(np.min(lidar)) if np.isfinite(lidar).any() else None,
            "safe_1s": bool(safe_anywhere(car_at(back), obstacles)),
            "safe_last": bool(safe_anywhere(car_at(last), obstacles))}


def crash_rows(episodes: Sequence[Episode], params: EnvParams, horizon: int) -> list[dict]:
    """One row per crash (of A, then of B) in `episodes`, in episode order."""
    safe_anywhere = make_safe_anywhere(params, horizon)
    return [crash_row(ep, car, params, safe_anywhere, e) for e, ep in enumerate(episodes) for car in (0, 1)
            if ep.collided[car]]


def tally(rows: list[dict], episodes: int) -> dict:
    """Per car: its crashes, their share of the episodes, and how many were in each situation and
    maneuver, against each kind of obstacle, and avoidable a second before (safe_1s)."""
    out = {}
    for car in CARS:
        mine = [r for r in rows if r["car"] == car]

        def count(key, mine=mine):
            values = [r[key] if key != "obstacle" else r[key]["kind"] for r in mine]
            return {v: values.count(v) for v in sorted(set(values), key=str)}

        out[car] = {"crashes": len(mine), "rate": len(mine) / max(episodes, 1), "situation": count("situation"),
                    "maneuver": count("maneuver"), "obstacle": count("obstacle"),
                    "avoidable_1s": sum(r["safe_1s"] for r in mine),
                    "avoidable_last": sum(r["safe_last"] for r in mine)}
    return out


def markdown(rows: list[dict], summary: dict, title: str) -> str:
    """The crash table: one line per crash, then the tally per car."""
    def size(o: dict) -> str:
        if o["kind"] == "wall":
            return o["which"]
        return f"r {o['size']:.1f} m" if o["kind"] == "circle" else f"{o['size'][0]:.1f} x {o['size'][1]:.1f} m"

    def yes(b: bool) -> str:
        return "yes" if b else "no"

    lines = [f"# {title}\n", "| episode | car | at (s) | situation | maneuver | speed (m/s) | obstacle | size | "
             "lidar 1 s before (m) | safe action 1 s before | at the last step |",
             "|---:|---|---:|---|---|---:|---|---|---:|---|---|"]
    for r in rows:
        lidar = "–" if r["lidar_1s"] is None else f"{r['lidar_1s']:.1f}"
        lines.append(f"| {r['episode']} | {r['car']} | {r['time']:.1f} | {r['situation']} | {r['maneuver']} | "
                     f"{r['speed']:.1f} | {r['obstacle']['kind']} | {size(r['obstacle'])} | {lidar} | "
                     f"{yes(r['safe_1s'])} | {yes(r['safe_last'])} |")
    lines.append("")
    for car, s in summary.items():
        lines.append(f"- {car}: {s['crashes']} crashes ({s['rate']:.0%} of the episodes); situation {s['situation']}; "
                     f"maneuver {s['maneuver']}; obstacle {s['obstacle']}; a safe action existed 1 s before in "
                     f"{s['avoidable_1s']}, at the last step in {s['avoidable_last']}.")
    return "\n".join(lines) + "\n"


def last_seconds(ep: Episode, seconds: float = 3.0) -> Episode:
    """`ep` cut to its last `seconds` (states and steps), to draw a crash."""
    n = int(round(seconds / ep.params["dt"]))
    s = max(ep.steps - n, 0)
    return dataclasses.replace(
        ep, t=ep.t[s:], pos=ep.pos[:, s:], phi=ep.phi[:, s:], psi=ep.psi[:, s:], v=ep.v[:, s:], lidar=ep.lidar[:, s:],
        i1=ep.i1[:, s:], reward=ep.reward[s:], control=None if ep.control is None else ep.control[:, s:])
