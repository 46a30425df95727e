"""Record whole episodes for pictures: every state of both cars, their lidar, I1 (6) and the outcome.

`make_recorder(env, act)` builds a pure function that plays one episode per key with the evaluation's own
rollout (`metrics.make_rollout`: `episode_keys(key, n)` are the keys of the first n episodes of
`metrics.make_evaluator`'s evaluation with `key`) and stacks what the figures need; `record` runs it
jitted and returns one host-side `Episode` per key, cut at the step that ended it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxpursuit import metrics
from jaxpursuit.env import EnvParams, PursuitEnv, dynamics, scene
from jaxpursuit.metrics import Act


@dataclass(frozen=True)
class Episode:
    """One episode on the host. Car axis 0 is A, 1 is B; T is the number of steps it lasted, states
    have T + 1 entries (the start included), per-step values T."""

    t: np.ndarray  # (T + 1,) time in s
    pos: np.ndarray  # (2, T + 1, 2) x, y in m
    phi: np.ndarray  # (2, T + 1) body angle
    psi: np.ndarray  # (2, T + 1) movement direction psi = phi + beta, eq (5)
    v: np.ndarray  # (2, T + 1) speed in m/s
    lidar: np.ndarray  # (2, T + 1, n_rays) distances, inf where a ray sees nothing in range
    ray_offsets: np.ndarray  # (n_rays,) ray angles about psi (ray 0 is the paper's front ray)
    i1: np.ndarray  # (2, T) I1 of A on B and of B on A after each step, eq (6)
    reward: np.ndarray  # (T,) A's reward, eq (25)
    collided: tuple[bool, bool]  # how it ended: A, B hit an obstacle or a wall
    obstacles: dict[str, np.ndarray]  # the slots in use: centers (K,2), sizes (K,2), angles (K,), kinds (K,)
    params: dict[str, float]  # the values the figures draw with (arena, attack sector, lidar, car size)
    captured: tuple[bool, bool] = (False, False)  # A, B had captured the other at the last step
    control: np.ndarray | None = None  # (2, T, 2) each step's applied (acceleration, steering), physical

    @property
    def steps(self) -> int:
        return len(self.reward)

    @property
    def delta_i1(self) -> np.ndarray:
        """Delta I1 = I1_A - I1_B per step, eq (30): A has the advantage where it is > 0."""
        return self.i1[0] - self.i1[1]

    @property
    def distance(self) -> np.ndarray:
        """(T + 1,) distance between the cars."""
        return np.linalg.norm(self.pos[1] - self.pos[0], axis=-1)

    @property
    def attack_angle(self) -> np.ndarray:
        """(2, T + 1) each car's attack angle: between its movement direction and the line of sight to
        the other (the paper's <v_A, p_B - p_A>), in radians in [0, pi]."""
        out = []
        for me, other in ((0, 1), (1, 0)):
            los = self.pos[other] - self.pos[me]
            u = np.stack([np.cos(self.psi[me]), np.sin(self.psi[me])], axis=-1)
            n = np.maximum(np.linalg.norm(los, axis=-1), 1e-9)
            out.append(np.arccos(np.clip(np.sum(u * los, axis=-1) / n, -1.0, 1.0)))
        return np.stack(out)

    def best_attack_point(self, car: int) -> np.ndarray:
        """(T + 1, 2) the best attack point behind `car`, p0 = p - attack_dist * (cos psi, sin psi) (6)."""
        u = np.stack([np.cos(self.psi[car]), np.sin(self.psi[car])], axis=-1)
        return self.pos[car] - self.params["attack_dist"] * u


def used_obstacles(obstacles: Any) -> dict[str, np.ndarray]:
    """The slots of one env's (unbatched, host-side) `Obstacles` in use, as the drawing code takes them."""
    used = np.asarray(obstacles.mask)
    return {name: np.asarray(getattr(obstacles, name))[used] for name in ("centers", "sizes", "angles", "kinds")}


def episode_keys(key: jax.Array, n: int, episodes: int = 100) -> jax.Array:
    """The keys of the first `n` of the `episodes` episodes an evaluation with `key` plays."""
    return metrics.episode_keys(key, episodes)[:n]


def make_recorder(env: PursuitEnv, act: Act) -> Callable[[Any, EnvParams, jax.Array], dict]:
    """A pure `recorder(actor_params, env_params, keys) -> stacked arrays`, one episode per key: the
    evaluation's rollout (`metrics.make_rollout`) with every step's states kept; jit it."""

    def snapshot(state, params):
        cars = []
        for name, car in (("A", state.car_a), ("B", state.car_b)):
            cars.append({"x": car.x, "y": car.y, "phi": car.phi, "v": car.v,
                         "psi": dynamics.heading(car, params.l_r, params.l_f),
                         "lidar": env.lidar(state, params, name)})
        return jax.tree.map(lambda a, b: jnp.stack([a, b]), *cars)

    vsnap = jax.vmap(snapshot, in_axes=(0, None))

    def keep(state, params, info, reward, alive):
        return {"state": vsnap(state, params), "i1": jnp.stack([info["I1_A"], info["I1_B"]], -1),
                "reward": reward, "collided": jnp.stack([info["collision_A"], info["collision_B"]], -1),
                "captured": jnp.stack([info["capture_A"], info["capture_B"]], -1), "alive": alive,
                "control": jnp.stack([jnp.stack([info["accel_A"], info["steer_A"]], -1),
                                       jnp.stack([info["accel_B"], info["steer_B"]], -1)], -2)}

    rollout = metrics.make_rollout(env, act, keep)

    def recorder(actor_params: Any, env_params: EnvParams, keys: jax.Array) -> dict:
        _, trace, first = rollout(actor_params, env_params, keys)
        return {"start": vsnap(first, env_params), "trace": trace, "obstacles": first.obstacles}

    return recorder


def to_episodes(stacked: dict, env_params: EnvParams, n_rays: int) -> list[Episode]:
    """Cut `make_recorder`'s stacked arrays into one `Episode` per env (host side)."""
    s = jax.device_get(stacked)
    p = jax.device_get(env_params)
    o = s["obstacles"]
    offsets = np.asarray(scene.ray_offsets(n_rays, jnp.float32(p.lidar_fov)))
    values = {k: float(getattr(p, k)) for k in ("x_min", "x_max", "y_min", "y_max", "attack_angle", "attack_dist",
                                                  "car_radius", "lidar_range", "dt", "capture_reward")}
    out = []
    for e in range(len(s["trace"]["reward"][0])):
        steps = int(np.sum(s["trace"]["alive"][:, e]))  # alive before each step: the steps it played

        def car_series(key, e=e, steps=steps):
            start = s["start"][key][e]  # (2, ...)
            trace = s["trace"]["state"][key][:steps, e]  # (T, 2, ...)
            return np.concatenate([start[None], trace]).swapaxes(0, 1)  # (2, T + 1, ...)

        out.append(Episode(
            t=np.arange(steps + 1) * values["dt"],
            pos=np.stack([car_series("x"), car_series("y")], -1),
            phi=car_series("phi"), psi=car_series("psi"), v=car_series("v"), lidar=car_series("lidar"),
            ray_offsets=offsets,
            i1=s["trace"]["i1"][:steps, e].T, reward=s["trace"]["reward"][:steps, e],
            collided=tuple(bool(c) for c in s["trace"]["collided"][steps - 1, e]) if steps else (False, False),
            obstacles=used_obstacles(jax.tree.map(lambda x, e=e: x[e], o)),
            params=values,
            captured=tuple(bool(c) for c in s["trace"]["captured"][steps - 1, e]) if steps else (False, False),
            control=s["trace"]["control"][:steps, e].swapaxes(0, 1),
        ))
    return out


def record(env: PursuitEnv, act: Act, actor_params: Any, env_params: EnvParams, keys: jax.Array) -> list[Episode]:
    """Play and record one episode per key (`act` drives A, B plays as `env_params` says)."""
    stacked = jax.jit(make_recorder(env, act))(actor_params, env_params, keys)
    return to_episodes(stacked, env_params, env.n_rays)
