"""A plain vectorised NumPy implementation of the same env step, as a user without JAX would write it.

It is the baseline of `bench.env_throughput` and is checked against `PursuitEnv.step_env` on the same
states in tests/test_numpy_reference.py. Everything the JAX step does is here, vectorised over envs,
obstacles and rays with broadcasting (no Python loop over envs): both cars' bicycle dynamics, B's
scripted maneuver and avoidance layer, A's lidar fan over circles, boxes and walls, collisions, the
indices (6), (7), (24), the reward (25), the observation, and auto-reset of the envs that are done.
It visits every obstacle in every pass, as the JAX step does.
Arrays are float32 like the JAX env. Random draws use NumPy's generator, so resets follow the same
distributions as the JAX env but not the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jaxpursuit.env.params import B_CIRCLE, B_RANDOM, B_STRAIGHT, DEFAULTS

F32 = np.float32
N_CANDIDATES = 6
N_HARMONICS = 2


@dataclass
class NumpyEnv:
    """N envs in NumPy arrays. `state` is a dict of arrays: cars as a_* / b_* of shape (N,), obstacles
    o_* of shape (N, K), B's maneuver m_* of shape (N,) or (N, H), and `time` (N,)."""

    max_obstacles: int = 20
    n_rays: int = 1
    max_steps: int = 500
    params: dict | None = None

    def __post_init__(self) -> None:
        p = dict(DEFAULTS, **(self.params or {}))
        self.p = {k: (np.asarray(v, F32) if k not in ("n_obstacles_min", "n_obstacles_max") else int(v))
                  for k, v in p.items()}
        pp = self.p
        self.diagonal = F32(np.hypot(pp["x_max"] - pp["x_min"], pp["y_max"] - pp["y_min"]))
        off = np.zeros(self.n_rays, F32)
        if self.n_rays > 1:
            m = self.n_rays - 1
            if pp["lidar_fov"] >= 2 * np.pi - 1e-6:
                off[1:] = 2 * np.pi * np.arange(1, self.n_rays) / self.n_rays
            else:
                steps = np.arange(m) / max(m - 1, 1)
                off[1:] = pp["lidar_fov"] * (steps - 0.5) if m > 1 else 0.5 * pp["lidar_fov"]
        self.ray_cos, self.ray_sin = np.cos(off).astype(F32), np.sin(off).astype(F32)

    # ------------------------------------------------------------------ reset
    def reset(self, rng: np.random.Generator, n: int) -> dict:
        p, k, c, h = self.p, self.max_obstacles, N_CANDIDATES, N_HARMONICS
        def u(*shape):
            return rng.random(shape, dtype=F32)
        s = {}
        half = 0.5 * p["start_size"]
        for axis, lo, hi in (("x", p["x_min"], p["x_max"]), ("y", p["y_min"], p["y_max"])):
            mid = 0.5 * (lo + hi)
            s_lo, s_hi = max(mid - half, lo + p["car_radius"]), min(mid + half, hi - p["car_radius"])
            s[f"a_{axis}"], s[f"b_{axis}"] = (s_lo + u(2, n) * (s_hi - s_lo)).astype(F32)
        s["a_phi"], s["b_phi"] = (np.pi * (2 * u(2, n) - 1)).astype(F32)
        s["a_v"], s["b_v"] = (p["v_init_min"] + u(2, n) * (p["v_init_max"] - p["v_init_min"])).astype(F32)
        s["a_delta"], s["b_delta"] = np.zeros((2, n), F32)

        count = rng.integers(p["n_obstacles_min"], p["n_obstacles_max"] + 1, size=n)
        kinds = (u(n, k) < p["box_fraction"]).astype(np.int32)
        span = p["obstacle_size_max"] - p["obstacle_size_min"]
        hx = 0.5 * (p["obstacle_size_min"] + u(n, k) * span)
        hy = np.where(kinds == 1, 0.5 * (p["obstacle_size_min"] + u(n, k) * span), hx)
        angles = np.pi * (2 * u(n, k) - 1)
        cand_x = p["x_min"] + u(c, n, k) * (p["x_max"] - p["x_min"])
        cand_y = p["y_min"] + u(c, n, k) * (p["y_max"] - p["y_min"])
        keep_out = np.where(kinds == 1, np.sqrt(hx * hx + hy * hy), hx) + p["car_radius"] + p["start_clearance"]
        clear = np.ones((c, n, k), bool)
        for car in "ab":
            gx, gy = cand_x - s[f"{car}_x"][None, :, None], cand_y - s[f"{car}_y"][None, :, None]
            clear &= gx * gx + gy * gy > keep_out * keep_out
        first = np.argmax(clear, axis=0)[None]
        s["o_cx"] = np.take_along_axis(cand_x, first, 0)[0].astype(F32)
        s["o_cy"] = np.take_along_axis(cand_y, first, 0)[0].astype(F32)
        s["o_hx"], s["o_hy"] = hx.astype(F32), hy.astype(F32)
        s["o_cos"], s["o_sin"] = np.cos(angles).astype(F32), np.sin(angles).astype(F32)
        s["o_kind"] = kinds
        s["o_mask"] = (np.arange(k)[None] < count[:, None]) & clear.any(axis=0)

        cdf = np.cumsum(p["b_mix"]) / np.sum(p["b_mix"])
        cdf[np.arange(cdf.size) >= np.flatnonzero(p["b_mix"] > 0).max()] = 1.0
        kind = np.sum(u(n, 1) >= cdf[None, :-1], axis=1).astype(np.int32)
        s["m_kind"] = kind
        s["m_cruise"] = (p["b_speed_min"] + u(n) * (p["b_speed_max"] - p["b_speed_min"])).astype(F32)
        varying = (u(n) < p["b_varying_prob"]) | (kind == B_RANDOM)
        w = u(n, h)
        s["m_speed_amp"] = np.where(varying[:, None], 0.5 * (p["b_speed_max"] - p["b_speed_min"]) * w
                                    / w.sum(1, keepdims=True), 0).astype(F32)
        radius = p["b_circle_radius_min"] + u(n) * (p["b_circle_radius_max"] - p["b_circle_radius_min"])
        beta = np.arcsin(np.clip(p["l_r"] / radius, -1, 1))
        delta = np.clip(np.arctan(np.tan(beta) * (p["l_r"] + p["l_f"]) / p["l_r"]), 0,
                        min(-p["delta_min"], p["delta_max"]))
        s["m_turn"] = np.where(u(n) < 0.5, delta, -delta).astype(F32)
        def period():
            return 2 * np.pi / (p["b_maneuver_period_min"] + u(n, h) * (
                p["b_maneuver_period_max"] - p["b_maneuver_period_min"]))

        s["m_speed_omega"], s["m_speed_phase"] = period().astype(F32), (2 * np.pi * u(n, h)).astype(F32)
        w = u(n, h)
        s["m_steer_amp"] = (w / w.sum(1, keepdims=True)).astype(F32)
        s["m_steer_omega"], s["m_steer_phase"] = period().astype(F32), (2 * np.pi * u(n, h)).astype(F32)
        s["time"] = np.zeros(n, np.int32)
        return s

    # ------------------------------------------------------------------ step
    def _move(self, s: dict, car: str, accel: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = self.p
        beta = np.arctan(p["l_r"] / (p["l_r"] + p["l_f"]) * np.tan(delta))
        v, phi = s[f"{car}_v"], s[f"{car}_phi"]
        psi = phi + beta
        s[f"{car}_x"] = s[f"{car}_x"] + p["dt"] * v * np.cos(psi)
        s[f"{car}_y"] = s[f"{car}_y"] + p["dt"] * v * np.sin(psi)
        phi = phi + p["dt"] * v * np.sin(beta) / p["l_r"]
        s[f"{car}_phi"] = phi - 2 * np.pi * np.ceil((phi - np.pi) / (2 * np.pi))
        s[f"{car}_v"] = np.clip(v + p["dt"] * accel, p["v_min"], p["v_max"])
        s[f"{car}_delta"] = delta
        psi = s[f"{car}_phi"] + beta
        return np.cos(psi), np.sin(psi)

    @staticmethod
    def _sdf(s: dict, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        """Signed distance (N, K) from one point per env to each obstacle."""
        rx, ry = px[:, None] - s["o_cx"], py[:, None] - s["o_cy"]
        lx, ly = s["o_cos"] * rx + s["o_sin"] * ry, -s["o_sin"] * rx + s["o_cos"] * ry
        qx, qy = np.abs(lx) - s["o_hx"], np.abs(ly) - s["o_hy"]
        box = np.hypot(np.maximum(qx, 0), np.maximum(qy, 0)) + np.minimum(np.maximum(qx, qy), 0)
        return np.where(s["o_kind"] == 1, box, np.hypot(rx, ry) - s["o_hx"])

    def _clearance(self, s: dict, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        p = self.p
        d = np.minimum(np.minimum(px - p["x_min"], p["x_max"] - px), np.minimum(py - p["y_min"], p["y_max"] - py))
        if self.max_obstacles:
            d = np.minimum(d, np.where(s["o_mask"], self._sdf(s, px, py), np.inf).min(axis=1))
        return d

    def _lidar(self, s: dict, ox: np.ndarray, oy: np.ndarray, c: np.ndarray, sn: np.ndarray) -> np.ndarray:
        """(N, R) distances along the fan about (c, sn) to the nearest obstacle or wall."""
        p = self.p
        dx = c[:, None] * self.ray_cos - sn[:, None] * self.ray_sin  # (N, R)
        dy = sn[:, None] * self.ray_cos + c[:, None] * self.ray_sin
        with np.errstate(divide="ignore", invalid="ignore"):
            tx = np.where(dx > 1e-9, (p["x_max"] - ox[:, None]) / dx,
                          np.where(dx < -1e-9, (p["x_min"] - ox[:, None]) / dx, np.inf))
            ty = np.where(dy > 1e-9, (p["y_max"] - oy[:, None]) / dy,
                          np.where(dy < -1e-9, (p["y_min"] - oy[:, None]) / dy, np.inf))
        inside = (ox >= p["x_min"]) & (ox <= p["x_max"]) & (oy >= p["y_min"]) & (oy <= p["y_max"])
        t = np.where(inside[:, None], np.minimum(tx, ty), 0)
        if self.max_obstacles:
            def sh(a):  # (N, 1, K) against rays (N, R, 1)
                return a[:, None, :]
            dx3, dy3 = dx[..., None], dy[..., None]
            rx, ry = ox[:, None, None] - sh(s["o_cx"]), oy[:, None, None] - sh(s["o_cy"])
            b = rx * dx3 + ry * dy3
            cc = rx * rx + ry * ry - sh(s["o_hx"]) ** 2
            disc = b * b - cc
            tc = -b - np.sqrt(np.maximum(disc, 0))
            t_circle = np.where(cc <= 0, 0, np.where((disc >= 0) & (tc >= 0), tc, np.inf))
            cs, sn_o = sh(s["o_cos"]), sh(s["o_sin"])
            lx, ly = cs * rx + sn_o * ry, -sn_o * rx + cs * ry
            ldx, ldy = cs * dx3 + sn_o * dy3, -sn_o * dx3 + cs * dy3
            hx, hy = sh(s["o_hx"]), sh(s["o_hy"])
            with np.errstate(divide="ignore", invalid="ignore"):
                ix = np.where(np.abs(ldx) < 1e-9, np.where(ldx < 0, -1e30, 1e30), 1 / ldx)
                iy = np.where(np.abs(ldy) < 1e-9, np.where(ldy < 0, -1e30, 1e30), 1 / ldy)
            tx1, tx2 = (-hx - lx) * ix, (hx - lx) * ix
            ty1, ty2 = (-hy - ly) * iy, (hy - ly) * iy
            near = np.maximum(np.minimum(tx1, tx2), np.minimum(ty1, ty2))
            far = np.minimum(np.maximum(tx1, tx2), np.maximum(ty1, ty2))
            t_box = np.where((np.abs(lx) <= hx) & (np.abs(ly) <= hy), 0,
                             np.where((near <= far) & (far >= 0), np.maximum(near, 0), np.inf))
            t_obs = np.where(sh(s["o_mask"]), np.where(sh(s["o_kind"]) == 1, t_box, t_circle), np.inf)
            t = np.minimum(t, t_obs.min(axis=2))
        return np.where(t <= p["lidar_range"], t, np.inf).astype(F32)

    def _b_controls(self, s: dict) -> tuple[np.ndarray, np.ndarray]:
        p = self.p
        t = (s["time"] * p["dt"]).astype(F32)[:, None]
        v_target = s["m_cruise"] + np.sum(s["m_speed_amp"] * np.sin(s["m_speed_omega"] * t + s["m_speed_phase"]), 1)
        v_target = np.clip(v_target, p["b_speed_min"], p["b_speed_max"])
        steer_max = min(-p["delta_min"], p["delta_max"])
        wander = steer_max * np.sum(s["m_steer_amp"] * np.sin(s["m_steer_omega"] * t + s["m_steer_phase"]), 1)
        kind = s["m_kind"]
        steer = np.where(kind == B_STRAIGHT, 0, np.where(kind == B_CIRCLE, s["m_turn"], wander))
        accel = v_target - s["b_v"]
        # Avoidance: repulsive fields at a look-ahead point and at the car (opponents.avoid).
        ux, uy = np.cos(s["b_phi"]), np.sin(s["b_phi"])
        reach = p["car_radius"] + np.abs(s["b_v"]) * p["b_avoid_lookahead"]
        ax_, ay_ = self._push(s, s["b_x"] + reach * ux, s["b_y"] + reach * uy, p["b_avoid_dist"])
        bx_, by_ = self._push(s, s["b_x"], s["b_y"], p["car_radius"] + 0.5 * p["b_avoid_dist"])
        push_x, push_y = ax_ + bx_, ay_ + by_
        strength = np.minimum(2 * np.hypot(push_x, push_y), 1) * p["b_avoid"]
        want_x, want_y = ux + 2 * push_x, uy + 2 * push_y
        cross, dot = ux * want_y - uy * want_x, ux * want_x + uy * want_y
        sin_turn = cross / np.sqrt(np.maximum(cross * cross + dot * dot, 1e-12))
        turn = np.where(dot >= 0, sin_turn, np.where(cross >= 0, 1, -1) * (2 - np.abs(sin_turn)))
        steer = (1 - strength) * steer + strength * np.clip(turn, p["delta_min"], p["delta_max"])
        accel = (1 - strength) * accel + p["a_min"] * strength * (s["b_v"] > 0.5 * p["b_speed_min"])
        return np.clip(accel, p["a_min"], p["a_max"]), np.clip(steer, p["delta_min"], p["delta_max"])

    def _push(self, s: dict, px: np.ndarray, py: np.ndarray, dist) -> tuple[np.ndarray, np.ndarray]:
        """Walls and obstacles closer than `dist` push along their outward normals, weight (dist - d) / dist."""
        p = self.p
        def weight(clear):
            return np.clip((dist - clear) / dist, 0, None)
        push_x = weight(px - p["x_min"]) - weight(p["x_max"] - px)
        push_y = weight(py - p["y_min"]) - weight(p["y_max"] - py)
        if self.max_obstacles:
            rx, ry = px[:, None] - s["o_cx"], py[:, None] - s["o_cy"]
            lx, ly = s["o_cos"] * rx + s["o_sin"] * ry, -s["o_sin"] * rx + s["o_cos"] * ry
            box = s["o_kind"] == 1
            qx = np.abs(lx) - np.where(box, s["o_hx"], 0)
            qy = np.abs(ly) - np.where(box, s["o_hy"], 0)
            mx, my = np.maximum(qx, 0), np.maximum(qy, 0)
            out = np.hypot(mx, my)
            d = out + np.minimum(np.maximum(qx, qy), 0) - np.where(box, 0, s["o_hx"])
            sx, sy = np.where(lx < 0, -1, 1), np.where(ly < 0, -1, 1)
            with np.errstate(divide="ignore", invalid="ignore"):
                gx = np.where(out > 0, sx * mx / out, np.where(qx >= qy, sx, 0))
                gy = np.where(out > 0, sy * my / out, np.where(qx >= qy, 0, sy))
            w = np.where(s["o_mask"], weight(d), 0)
            push_x = push_x + np.sum(w * (s["o_cos"] * gx - s["o_sin"] * gy), 1)
            push_y = push_y + np.sum(w * (s["o_sin"] * gx + s["o_cos"] * gy), 1)
        return push_x, push_y

    def _attack(self, s: dict, me: str, um: tuple, other: str, uo: tuple) -> np.ndarray:
        p = self.p
        (ux, uy), (wx, wy) = um, uo
        gx, gy = s[f"{other}_x"] - s[f"{me}_x"], s[f"{other}_y"] - s[f"{me}_y"]
        n = np.hypot(gx, gy)
        cos_los = np.where(n > 1e-6, (ux * gx + uy * gy) / np.maximum(n, 1e-6), 0)
        dist_p0 = np.hypot(gx - p["attack_dist"] * wx, gy - p["attack_dist"] * wy)
        return (p["w1"] * (ux * wx + uy * wy) + p["w2"] * cos_los) / (dist_p0 + p["d0"])

    def _observe(self, s: dict, ua: tuple, ub: tuple, lidar: np.ndarray) -> np.ndarray:
        """Egocentric observation of car A (jaxpursuit.env.observation)."""
        p = self.p
        c, sn = ua
        co, so = ub
        def local(x, y):
            return (c * x + sn * y, -sn * x + c * y)
        gx, gy = s["b_x"] - s["a_x"], s["b_y"] - s["a_y"]
        rel = local(gx, gy)
        p0 = local(gx - p["attack_dist"] * co, gy - p["attack_dist"] * so)
        dpsi = local(co, so)
        cx, cy = 0.5 * (p["x_min"] + p["x_max"]), 0.5 * (p["y_min"] + p["y_max"])
        cols = [rel[0] / self.diagonal, rel[1] / self.diagonal, p0[0] / self.diagonal, p0[1] / self.diagonal,
                dpsi[0], dpsi[1], s["a_v"] / p["v_max"], s["b_v"] / p["v_max"],
                (s["a_x"] - cx) / (0.5 * (p["x_max"] - p["x_min"])),
                (s["a_y"] - cy) / (0.5 * (p["y_max"] - p["y_min"])),
                c, sn]
        lidar_n = np.minimum(lidar, p["lidar_range"]) / p["lidar_range"]
        return np.concatenate([np.stack(cols, axis=1), lidar_n], axis=1).astype(F32)

    def step_env(self, s: dict, action: np.ndarray) -> tuple[np.ndarray, dict, np.ndarray, np.ndarray, dict]:
        """One step of every env without auto-reset; `action` (N, 2) normalised in [-1, 1]."""
        p = self.p
        s = dict(s)
        accel_b, steer_b = self._b_controls(s)
        a = np.clip(action, -1, 1).astype(F32)
        accel_a = p["a_min"] + 0.5 * (a[:, 0] + 1) * (p["a_max"] - p["a_min"])
        steer_a = p["delta_min"] + 0.5 * (a[:, 1] + 1) * (p["delta_max"] - p["delta_min"])
        ua = self._move(s, "a", accel_a, steer_a)
        ub = self._move(s, "b", accel_b, steer_b)
        lidar = self._lidar(s, s["a_x"], s["a_y"], *ua)
        coll_a = self._clearance(s, s["a_x"], s["a_y"]) <= p["car_radius"]
        coll_b = self._clearance(s, s["b_x"], s["b_y"]) <= p["car_radius"]
        i1_a = self._attack(s, "a", ua, "b", ub)
        i1_b = self._attack(s, "b", ub, "a", ua)
        front = lidar[:, 0]
        finite = np.isfinite(front)
        i2_a = np.where(finite, -np.abs(s["a_v"]) / (np.where(finite, front, 0) + p["d0"]), 0)
        distance = np.hypot(s["b_x"] - s["a_x"], s["b_y"] - s["a_y"])
        penalty = np.where(distance > 0.5 * self.diagonal, -p["w4"], 0)
        reward = p["k1"] * i1_a + p["k2"] * i2_a + p["k3"] * penalty - p["collision_penalty"] * coll_a
        s["time"] = s["time"] + 1
        terminated = coll_a | coll_b
        truncated = (s["time"] >= self.max_steps) & ~terminated
        info = {"I1_A": i1_a, "I1_B": i1_b, "I2_A": i2_a, "lidar_A": front, "distance": distance,
                "penalty": penalty, "collision_A": coll_a, "collision_B": coll_b, "terminated": terminated,
                "truncated": truncated}
        return self._observe(s, ua, ub, lidar), s, reward.astype(F32), terminated | truncated, info

    def step(self, rng: np.random.Generator, s: dict, action: np.ndarray):
        """`step_env`, then fresh episodes for the envs that are done."""
        obs, s, reward, done, info = self.step_env(s, action)
        n_done = int(done.sum())
        if n_done:
            fresh = self.reset(rng, n_done)
            for name, arr in fresh.items():
                s[name][done] = arr
            obs[done] = self.observe(fresh)
        return obs, s, reward, done, info

    def observe(self, s: dict) -> np.ndarray:
        p = self.p
        ua, ub = [(np.cos(s[f"{c}_phi"] + b), np.sin(s[f"{c}_phi"] + b)) for c, b in
                  (("a", np.arctan(p["l_r"] / (p["l_r"] + p["l_f"]) * np.tan(s["a_delta"]))),
                   ("b", np.arctan(p["l_r"] / (p["l_r"] + p["l_f"]) * np.tan(s["b_delta"]))))]
        return self._observe(s, ua, ub, self._lidar(s, s["a_x"], s["a_y"], *ua))


def from_jax_state(state) -> dict:
    """The NumPy state dict of a batched `jaxpursuit.env.pursuit.EnvState` (for the equivalence test)."""
    def g(a):
        return np.array(a)
    s = {}
    for car, c in (("a", state.car_a), ("b", state.car_b)):
        for f in ("x", "y", "phi", "v", "delta"):
            s[f"{car}_{f}"] = g(getattr(c, f))
    o = state.obstacles
    sizes = g(o.sizes)
    s.update(o_cx=g(o.cx), o_cy=g(o.cy), o_hx=sizes[..., 0], o_hy=sizes[..., 1], o_cos=g(o.cos), o_sin=g(o.sin),
             o_kind=g(o.kinds), o_mask=g(o.mask))
    m = state.opponent
    s.update(m_kind=g(m.kind), m_cruise=g(m.cruise), m_speed_amp=g(m.speed_amp), m_speed_omega=g(m.speed_omega),
             m_speed_phase=g(m.speed_phase), m_turn=g(m.turn), m_steer_amp=g(m.steer_amp),
             m_steer_omega=g(m.steer_omega), m_steer_phase=g(m.steer_phase), time=g(state.time))
    return s
