"""EnvParams: every traced value of the simulator, with fixed dtypes, defaults and host-side validation.

All leaves are jnp arrays of a fixed dtype and shape (float32 scalars unless listed otherwise), so a
change of value - a new curriculum stage, new weights, a new self-play opponent - never retraces.
The defaults are Table 1's curriculum I and the physical choices documented in configs/env.yaml.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

# Index of each opponent kind in `b_mix` and in `OpponentState.kind`.
B_STRAIGHT, B_CIRCLE, B_RANDOM, B_POLICY = 0, 1, 2, 3
B_KINDS = ("straight", "circle", "random", "policy")

INT_FIELDS = ("n_obstacles_min", "n_obstacles_max")
# Switches: float32 leaves holding 0 or 1 (a config spells them true/false).
BOOL_FIELDS = ("shield", "shield_b", "start_check")
VECTOR_FIELDS = {"b_mix": (len(B_KINDS),)}

# name -> default. Units: metres, seconds, radians, m/s, m/s^2.
DEFAULTS: dict[str, Any] = {
    # Reward and indices, eqs (6)-(8), (24), (25).
    "w1": 1.0,
    "w2": 1.0,
    "w4": 1.0,
    "d0": 5.0,
    "k1": 2.5,
    "k2": 0.5,
    "k3": 0.5,
    "collision_penalty": 50.0,
    "attack_angle": math.pi / 6.0,
    "attack_dist": 5.0,
    # Levers against standoffs (all 0 = the paper's reward (25)): the weight of B's attack index in A's
    # reward (1 = zero-sum in I1), and a stall cost per step that falls linearly from stall_cost at
    # standstill to 0 at stall_speed.
    "k_rel": 0.0,
    "stall_cost": 0.0,
    "stall_speed": 2.0,
    # A capture: a car holds the other in its attack sector within attack_dist for capture_time s in a
    # row (an outcome measure). With capture_reward > 0 it also ends the episode, A's reward gaining
    # capture_reward for its capture and losing it for B's (0 = the paper: captures only measured).
    "capture_time": 2.0,
    "capture_reward": 0.0,
    # Kinematic bicycle, eqs (1)-(5), shared by both cars.
    "l_r": 1.25,
    "l_f": 1.25,
    "dt": 0.1,
    "a_min": -3.0,
    "a_max": 3.0,
    "delta_min": -0.6,
    "delta_max": 0.6,
    "v_min": 0.0,
    "v_max": 10.0,
    "car_radius": 1.5,
    # Arena (its bounds are walls) and lidar.
    "x_min": -50.0,
    "x_max": 50.0,
    "y_min": -50.0,
    "y_max": 50.0,
    "lidar_range": 25.0,
    "lidar_fov": math.pi,
    # Scene: Table 1 curriculum I, start area, initial speeds.
    "n_obstacles_min": 1,
    "n_obstacles_max": 3,
    "obstacle_size_min": 1.0,
    "obstacle_size_max": 4.0,
    "box_fraction": 0.5,
    "start_size": 30.0,
    "start_clearance": 2.0,
    "v_init_min": 0.0,
    "v_init_max": 5.0,
    # Car B: per-episode mix over (straight, circle, random, policy) and the scripted maneuvers.
    "b_mix": (0.5, 0.5, 0.0, 0.0),
    "b_varying_prob": 0.5,
    "b_speed_min": 3.0,
    "b_speed_max": 7.0,
    "b_circle_radius_min": 10.0,
    "b_circle_radius_max": 30.0,
    "b_maneuver_period_min": 4.0,
    "b_maneuver_period_max": 20.0,
    "b_avoid": 1.0,
    "b_avoid_dist": 8.0,
    "b_avoid_lookahead": 1.0,
    # The safety filter (env/shield.py): on for A (shield) and for B (shield_b), 0 = off; the penalty
    # subtracted from A's reward per step its filter replaces its action; the clearance (m) a predicted
    # path must keep beyond the car's disc to count as safe.
    "shield": 0.0,
    "shield_b": 0.0,
    "shield_penalty": 0.0,
    "shield_margin": 0.1,
    # 1: each car's start is one from which the filter certifies a way out (PursuitEnv.certified_starts).
    "start_check": 0.0,
}


@struct.dataclass
class EnvParams:
    """Traced simulator parameters (see DEFAULTS for values and units).

    Build with `EnvParams.create(**overrides)` or `PursuitEnv.make_params`, which cast every leaf to
    its fixed dtype and validate on the host; `.replace` works but should be given jnp arrays.
    ``opponent_params`` holds the policy opponent's parameters (None when the env has no policy
    opponent); ``b_pool`` (pool_size,) the draw weights of the members of a pool opponent, from which
    an episode with a policy B draws its member at reset (one member, weight 1, by default).
    """

    w1: jax.Array
    w2: jax.Array
    w4: jax.Array
    d0: jax.Array
    k1: jax.Array
    k2: jax.Array
    k3: jax.Array
    collision_penalty: jax.Array
    attack_angle: jax.Array
    attack_dist: jax.Array
    k_rel: jax.Array
    stall_cost: jax.Array
    stall_speed: jax.Array
    capture_time: jax.Array
    capture_reward: jax.Array
    l_r: jax.Array
    l_f: jax.Array
    dt: jax.Array
    a_min: jax.Array
    a_max: jax.Array
    delta_min: jax.Array
    delta_max: jax.Array
    v_min: jax.Array
    v_max: jax.Array
    car_radius: jax.Array
    x_min: jax.Array
    x_max: jax.Array
    y_min: jax.Array
    y_max: jax.Array
    lidar_range: jax.Array
    lidar_fov: jax.Array
    n_obstacles_min: jax.Array
    n_obstacles_max: jax.Array
    obstacle_size_min: jax.Array
    obstacle_size_max: jax.Array
    box_fraction: jax.Array
    start_size: jax.Array
    start_clearance: jax.Array
    v_init_min: jax.Array
    v_init_max: jax.Array
    b_mix: jax.Array
    b_varying_prob: jax.Array
    b_speed_min: jax.Array
    b_speed_max: jax.Array
    b_circle_radius_min: jax.Array
    b_circle_radius_max: jax.Array
    b_maneuver_period_min: jax.Array
    b_maneuver_period_max: jax.Array
    b_avoid: jax.Array
    b_avoid_dist: jax.Array
    b_avoid_lookahead: jax.Array
    shield: jax.Array
    shield_b: jax.Array
    shield_penalty: jax.Array
    shield_margin: jax.Array
    start_check: jax.Array
    b_pool: Any = None
    opponent_params: Any = None

    @classmethod
    def create(cls, **overrides: Any) -> EnvParams:
        """Defaults updated by `overrides`, every leaf cast to its dtype (no validation of values)."""
        host = cls.create_host(**overrides)
        return host.replace(**{k: jnp.asarray(getattr(host, k)) for k in DEFAULTS}, b_pool=jnp.asarray(host.b_pool))

    @classmethod
    def create_host(cls, **overrides: Any) -> EnvParams:
        """`create` with NumPy leaves: for checks on the host, which need no device arrays."""
        unknown = set(overrides) - set(DEFAULTS) - {"opponent_params", "b_pool"}
        if unknown:
            raise ValueError(f"unknown EnvParams field(s): {sorted(unknown)}")
        values = {**DEFAULTS, **overrides}
        opponent = values.pop("opponent_params", None)
        pool = host_pool(values.pop("b_pool", None))
        return cls(**{k: host_field(k, v) for k, v in values.items()}, b_pool=pool, opponent_params=opponent)

    @property
    def diagonal(self) -> jax.Array:
        return jnp.sqrt((self.x_max - self.x_min) ** 2 + (self.y_max - self.y_min) ** 2)


def field_dtype(name: str) -> Any:
    return jnp.int32 if name in INT_FIELDS else jnp.float32


def cast_field(name: str, value: Any) -> jax.Array:
    """Cast one field to its fixed dtype and check its shape; the error names the field."""
    return jnp.asarray(host_field(name, value))


def host_field(name: str, value: Any) -> np.ndarray:
    """`cast_field` as a NumPy array."""
    arr = np.asarray(value)
    if name in INT_FIELDS and arr.dtype.kind == "f":
        if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise ValueError(f"EnvParams.{name} must be an integer, got {value!r}")
    if arr.dtype.kind not in "biuf":
        raise ValueError(f"EnvParams.{name} must be numeric, got {value!r}")
    shape = VECTOR_FIELDS.get(name, ())
    if shape and arr.shape[arr.ndim - len(shape) :] != shape:
        raise ValueError(f"EnvParams.{name} must have trailing shape {shape}, got {arr.shape}")
    return np.asarray(arr, dtype=field_dtype(name))


def cast_pool(value: Any) -> jax.Array:
    """`b_pool` as float32 of shape (pool_size,) (default: one member of weight 1)."""
    return jnp.asarray(host_pool(value))


def host_pool(value: Any) -> np.ndarray:
    """`cast_pool` as a NumPy array."""
    arr = np.ones(1) if value is None else np.asarray(value)
    if arr.dtype.kind not in "biuf" or arr.ndim < 1 or arr.shape[-1] < 1:
        raise ValueError(f"EnvParams.b_pool must be a non-empty vector of weights, got {value!r}")
    return np.asarray(arr, dtype=np.float32)


def canonicalize(params: EnvParams) -> EnvParams:
    """Re-cast every leaf of `params` to its fixed dtype (e.g. after `.replace(d0=3.0)`)."""
    return params.replace(**{k: cast_field(k, getattr(params, k)) for k in DEFAULTS}, b_pool=cast_pool(params.b_pool))


def validate(params: EnvParams, max_obstacles: int, has_policy_opponent: bool = False, pool_size: int = 1) -> None:
    """Refuse impossible params on the host with a ValueError that names the field."""
    v = {k: np.asarray(jax.device_get(getattr(params, k))) for k in (*DEFAULTS, "b_pool")}
    for name, arr in v.items():
        expected = VECTOR_FIELDS.get(name, ())
        if arr.shape[arr.ndim - len(expected) :] != expected:
            raise ValueError(f"EnvParams.{name} must have trailing shape {expected}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"EnvParams.{name} must be finite, got {arr}")

    def need(cond: Any, name: str, what: str) -> None:
        if not np.all(cond):
            raise ValueError(f"EnvParams.{name} {what} (got {v[name] if name in v else name})")

    for name in ("dt", "l_r", "l_f", "d0", "car_radius", "lidar_range", "start_size", "obstacle_size_min",
                 "attack_dist", "b_avoid_dist", "b_maneuver_period_min", "b_circle_radius_min", "stall_speed"):
        need(v[name] > 0, name, "must be > 0")
    for name in ("w4", "start_clearance", "collision_penalty", "b_avoid_lookahead", "b_speed_min", "v_init_min",
                 "k_rel", "stall_cost", "capture_time", "capture_reward", "shield_penalty", "shield_margin"):
        need(v[name] >= 0, name, "must be >= 0")
    for lo, hi in (("x_min", "x_max"), ("y_min", "y_max")):
        need(v[lo] < v[hi], lo, f"must be < {hi}")
        need(v[hi] - v[lo] > 2 * v["car_radius"], hi, f"must exceed {lo} by more than a car (2 car_radius)")
    for lo, hi in (("a_min", "a_max"), ("delta_min", "delta_max"), ("v_min", "v_max"),
                   ("n_obstacles_min", "n_obstacles_max"), ("obstacle_size_min", "obstacle_size_max"),
                   ("b_speed_min", "b_speed_max"), ("v_init_min", "v_init_max"),
                   ("b_circle_radius_min", "b_circle_radius_max"),
                   ("b_maneuver_period_min", "b_maneuver_period_max")):
        need(v[lo] <= v[hi], lo, f"must be <= {hi}")
    need(v["n_obstacles_min"] >= 0, "n_obstacles_min", "must be >= 0")
    need(v["n_obstacles_max"] <= max_obstacles, "n_obstacles_max", f"must be <= max_obstacles={max_obstacles}")
    need((v["delta_min"] > -np.pi / 2) & (v["delta_max"] < np.pi / 2), "delta_max",
         "steering must lie in (-pi/2, pi/2)")
    need((v["box_fraction"] >= 0) & (v["box_fraction"] <= 1), "box_fraction", "must lie in [0, 1]")
    need((v["b_varying_prob"] >= 0) & (v["b_varying_prob"] <= 1), "b_varying_prob", "must lie in [0, 1]")
    need((v["attack_angle"] > 0) & (v["attack_angle"] <= np.pi), "attack_angle", "must lie in (0, pi]")
    need((v["lidar_fov"] > 0) & (v["lidar_fov"] <= 2 * np.pi + 1e-6), "lidar_fov", "must lie in (0, 2*pi]")
    for name in BOOL_FIELDS:
        need((v[name] == 0) | (v[name] == 1), name, "must be 0 or 1 (false or true)")
    need(v["b_mix"] >= 0, "b_mix", "must be non-negative")
    need(np.sum(v["b_mix"], axis=-1) > 0, "b_mix", "must have a positive sum")
    need(v["b_speed_max"] <= v["v_max"], "b_speed_max", "must be <= v_max")
    need(v["v_init_max"] <= v["v_max"], "v_init_max", "must be <= v_max")
    need(v["v_init_min"] >= v["v_min"], "v_init_min", "must be >= v_min")
    need(v["b_circle_radius_min"] > v["l_r"], "b_circle_radius_min", "must exceed l_r (tightest circle)")
    need(v["b_pool"].shape[-1:] == (pool_size,), "b_pool", f"must have pool_size={pool_size} entries")
    need(v["b_pool"] >= 0, "b_pool", "must be non-negative")
    need((v["b_mix"][..., B_POLICY] == 0) | (np.sum(v["b_pool"], axis=-1) > 0), "b_pool",
         "must have a positive sum where b_mix gives the policy opponent weight")
    if not has_policy_opponent:
        need(v["b_mix"][..., B_POLICY] == 0, "b_mix",
             "gives weight to the policy opponent but the env was built without opponent_apply")
