"""Crash forensics (jaxpursuit/report/crashes.py) on scripted crashes: a car driven straight into a box and
one turned into a wall, recorded step by step from the env itself."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpursuit.env import CarState, Obstacles, PursuitEnv, dynamics
from jaxpursuit.report import crashes, record

ENV = PursuitEnv(max_obstacles=2, n_rays=9, max_steps=200)
PARAMS = ENV.make_params(n_obstacles_min=0, n_obstacles_max=2)
STEP = jax.jit(ENV.step_env)


def car(x, y, phi, v):
    f = jnp.float32
    return CarState(x=f(x), y=f(y), phi=f(phi), v=f(v), delta=f(0.0))


def obstacles(rows):
    """Up to 2 obstacles (cx, cy, hx, hy, angle, kind), padded with unused slots."""
    a = np.asarray(list(rows) + [(0.0, 0.0, 1.0, 1.0, 0.0, 0)] * (2 - len(rows)), np.float64)
    return Obstacles.make(a[:, :2], a[:, 2:4], a[:, 4], a[:, 5].astype(int), np.arange(2) < len(rows))


def scripted(state, actions) -> record.Episode:
    """Step the env from `state` with A's `actions(i)` (B brakes, parked) until the episode ends, and keep
    what `record.to_episodes` keeps."""
    keep = {"x": [], "y": [], "phi": [], "psi": [], "v": [], "lidar": []}

    def snap(s):
        for name, c in (("A", s.car_a), ("B", s.car_b)):
            for k in ("x", "y", "phi", "v"):
                keep[k].append(float(getattr(c, k)))
            keep["psi"].append(float(dynamics.heading(c, PARAMS.l_r, PARAMS.l_f)))
            keep["lidar"].append(np.asarray(ENV.lidar(s, PARAMS, name)))

    snap(state)
    i1, reward, control = [], [], []
    for i in range(ENV.max_steps):
        _, state, r, done, info = STEP(jax.random.key(0), state, jnp.asarray(actions(i), jnp.float32), PARAMS,
                                       jnp.array([-1.0, 0.0]))
        snap(state)
        i1.append([float(info["I1_A"]), float(info["I1_B"])])
        reward.append(float(r))
        control.append([[float(info["accel_A"]), float(info["steer_A"])],
                        [float(info["accel_B"]), float(info["steer_B"])]])
        if bool(done):
            break

    def series(k):  # (T + 1) x 2 cars -> (2, T + 1, ...)
        a = np.asarray(keep[k])
        return a.reshape(-1, 2, *a.shape[1:]).swapaxes(0, 1)

    steps = len(reward)
    return record.Episode(
        t=np.arange(steps + 1) * float(PARAMS.dt), pos=np.stack([series("x"), series("y")], -1), phi=series("phi"),
        psi=series("psi"), v=series("v"), lidar=series("lidar"), ray_offsets=np.zeros(ENV.n_rays),
        i1=np.asarray(i1).T, reward=np.asarray(reward),
        collided=(bool(info["collision_A"]), bool(info["collision_B"])),
        obstacles=record.used_obstacles(state.obstacles), params={"dt": float(PARAMS.dt)},
        control=np.asarray(control).swapaxes(0, 1))


def start(car_a, car_b, rows):
    _, state = ENV.reset(jax.random.key(0), PARAMS)
    return state.replace(car_a=car_a, car_b=car_b, obstacles=obstacles(rows))


def test_a_car_driven_straight_into_a_box():
    # A accelerates along +x at a box whose face is at x = 17 (centre 20, half extents 3 x 8); B is parked
    # ahead and to the left of A, facing away from it: A chases
    ep = scripted(start(car(0.0, 0.0, 0.0, 8.0), car(30.0, 30.0, 0.0, 0.0), [(20.0, 0.0, 3.0, 8.0, 0.0, 1)]),
                  lambda i: (1.0, 0.0))
    assert ep.collided == (True, False)
    assert ep.pos[0, -1, 0] + float(PARAMS.car_radius) > 17.0 > ep.pos[0, -2, 0] + float(PARAMS.car_radius)
    (row,) = crashes.crash_rows([ep], PARAMS, ENV.shield_horizon)
    back = ep.steps - 10  # the state one second (10 steps) before the crash step's end
    assert row["car"] == "A" and row["episode"] == 0
    assert row["time"] == pytest.approx(ep.steps * 0.1)
    assert row["situation"] == "chasing" and row["maneuver"] == "cruising"
    assert row["speed"] == pytest.approx(min(8.0 + 0.3 * (ep.steps - 1), 10.0), abs=1e-4)
    assert row["obstacle"] == {"kind": "box", "which": 0, "size": [3.0, 8.0]}
    # its front ray meets the box's face square on: the nearest return is the distance to it
    assert row["lidar_1s"] == pytest.approx(17.0 - ep.pos[0, back, 0], abs=1e-3)
    # 10 m short of the face at 10 m/s a braking full-lock turn clears it; under 1 m short nothing does
    assert row["safe_1s"] and not row["safe_last"]
    summary = crashes.tally([row], 1)
    assert summary["A"] == {"crashes": 1, "rate": 1.0, "situation": {"chasing": 1}, "maneuver": {"cruising": 1},
                            "obstacle": {"box": 1}, "avoidable_1s": 1, "avoidable_last": 0}
    assert summary["B"]["crashes"] == 0
    table = crashes.markdown([row], summary, "t")
    assert "| 0 | A |" in table and "| box | 3.0 x 8.0 m |" in table


def test_a_car_turned_into_a_wall():
    # A runs north at 9 m/s 6 m from the wall x = 50, then turns right into it at full lock; B follows
    ep = scripted(start(car(44.0, -20.0, np.pi / 2, 9.0), car(20.0, -40.0, np.pi / 2, 0.0), []),
                  lambda i: (0.0, 0.0) if i < 20 else (0.0, -1.0))
    assert ep.collided == (True, False) and ep.steps > 20
    (row,) = crashes.crash_rows([ep], PARAMS, ENV.shield_horizon)
    assert row["situation"] == "chased" and row["maneuver"] == "full lock"
    assert row["speed"] == pytest.approx(9.0)
    assert row["obstacle"] == {"kind": "wall", "which": "x_max", "size": None}
    assert ep.steps - 10 < 20  # one second before, A still ran straight, parallel to the wall
    assert row["safe_1s"] and not row["safe_last"]
    cut = crashes.last_seconds(ep, 1.0)
    assert cut.steps == 10 and cut.pos.shape[1] == 11 and cut.control.shape == (2, 10, 2)
    np.testing.assert_array_equal(cut.pos, ep.pos[:, -11:])
    assert crashes.last_seconds(ep).steps == ep.steps < 30  # a crash within 3 s of the start: all of it


def test_a_crash_free_episode_has_no_row():
    ep = scripted(start(car(0.0, 0.0, 0.0, 2.0), car(-20.0, 0.0, 0.0, 0.0), []), lambda i: (-1.0, 0.0))
    assert ep.collided == (False, False)
    assert crashes.crash_rows([ep], PARAMS, ENV.shield_horizon) == []
    assert crashes.tally([], 1)["A"]["crashes"] == 0
