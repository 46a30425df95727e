"""A trained actor in plain NumPy, for deployment where JAX is absent (this module imports only NumPy).

    from jaxpursuit.agents import numpy_actor
    policy = numpy_actor.load("policy.npz")      # written by python -m jaxpursuit.export
    obs = policy.observe(me, other, obstacles)    # the env's observation from the raw world state
    action = policy.act(obs)                      # (..., obs_size) -> (..., 2) in [-1, 1]: tanh of the mean
    action, intervened = policy.shield(action, me, obstacles)   # through the safety filter (optional)
    accel, steer = policy.physical(action)        # m/s^2 and rad, as the env maps them

`act` is the deterministic policy the evaluation and self-play use: the actor MLP (ReLU hidden
layers), its mean head, tanh; it matches the JAX actor to float32 rounding. `observe` builds the
observation as the env does (`numpy_observation`, spec `jaxpursuit-obs-v1`) from the constants the
file holds: the arena, v_max, the lidar's range and fan, attack_dist and the car's axle distances.
`shield` is the env's safety filter (`numpy_shield`, equal to `jaxpursuit.env.shield`) with the
constants, horizon and mode the file holds (shield/*). A file of the first format (`jaxpursuit-actor-v1`,
without the observation's constants) or one exported before the filter loads and acts; asked to observe
or to filter, it says to export again.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from jaxpursuit.agents import numpy_observation, numpy_shield

FORMAT = "jaxpursuit-actor-v2"  # v2 adds the observation's spec and constants (obs/*)
FORMATS = ("jaxpursuit-actor-v1", FORMAT)  # what `load` reads


@dataclass(frozen=True)
class NumpyPolicy:
    hidden: tuple[tuple[np.ndarray, np.ndarray], ...]  # (kernel (in, out), bias (out,)) per ReLU layer
    mean: tuple[np.ndarray, np.ndarray]  # the mean head
    action_low: np.ndarray  # (2,) physical (acceleration m/s^2, steering rad) at action -1
    action_high: np.ndarray  # (2,) ... at action +1
    meta: dict[str, str]  # obs_mode, n_rays, run, checkpoint, seed: how the observation must be built
    format: str = FORMAT
    obs_spec: str | None = None  # numpy_observation.SPEC of the constants below (None: a v1 file)
    constants: dict[str, float] = field(default_factory=dict)  # numpy_observation.CONSTANTS
    shield_constants: dict[str, float] = field(default_factory=dict)  # numpy_shield.CONSTANTS (empty: none)
    shield_horizon: int | None = None
    shield_mode: str = "nearest"

    @property
    def obs_size(self) -> int:
        return self.hidden[0][0].shape[0] if self.hidden else self.mean[0].shape[0]

    def act(self, obs: np.ndarray) -> np.ndarray:
        """(..., obs_size) observations -> (..., 2) normalised actions tanh(mean), float32."""
        x = np.asarray(obs, np.float32)
        if x.shape[-1] != self.obs_size:
            raise ValueError(f"obs: last axis must be {self.obs_size} (obs_mode {self.meta.get('obs_mode')}, "
                             f"{self.meta.get('n_rays')} rays), got shape {x.shape}")
        for kernel, bias in self.hidden:
            x = np.maximum(x @ kernel + bias, 0.0)
        return np.tanh(x @ self.mean[0] + self.mean[1])

    def observe(self, me: Mapping, other: Mapping, obstacles: Mapping) -> np.ndarray:
        """The observation of car `me` ({x, y, phi, v, delta}) with `other` and the obstacles ({centers,
        sizes, angles, kinds}), as the env that trained this actor builds it (`numpy_observation`)."""
        if self.obs_spec != numpy_observation.SPEC:
            raise ValueError(f"this file ({self.format}, observation spec {self.obs_spec}) holds no constants of "
                             f"the {numpy_observation.SPEC} observation; export it again with python -m "
                             "jaxpursuit.export")
        return numpy_observation.observe(self.meta["obs_mode"], int(self.meta["n_rays"]), self.constants, me,
                                         other, obstacles)

    def shield(self, action: np.ndarray, me: Mapping, obstacles: Mapping) -> tuple[np.ndarray, bool]:
        """(action, intervened): the normalised `action` (2,) of car `me` where the safety filter finds it
        safe among `obstacles`, else its replacement (`numpy_shield.filter_action`)."""
        if not self.shield_constants or self.shield_horizon is None:
            raise ValueError(f"this file ({self.format}) holds no safety-filter constants (shield/*); export it "
                             "again with python -m jaxpursuit.export")
        return numpy_shield.filter_action(action, me, obstacles, self.shield_constants, self.shield_horizon,
                                          self.shield_mode)

    def physical(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Normalised actions -> (acceleration, steering) in physical units, clipped as the env does."""
        u = np.clip(np.asarray(action, np.float32), -1.0, 1.0)
        p = self.action_low + 0.5 * (u + 1.0) * (self.action_high - self.action_low)
        return p[..., 0], p[..., 1]


def load(path: Path | str) -> NumpyPolicy:
    """The policy in an .npz file from `python -m jaxpursuit.export`."""
    with np.load(Path(path), allow_pickle=False) as z:
        fmt = str(z.get("format", ""))
        if fmt not in FORMATS:
            raise ValueError(f"{path}: format {fmt or 'unknown'} is none of {', '.join(FORMATS)} (write one with "
                             "python -m jaxpursuit.export)")
        spec = str(z["obs/spec"]) if "obs/spec" in z.files else None
        if spec is not None and spec != numpy_observation.SPEC:
            raise ValueError(f"{path}: observation spec {spec} is not this version's {numpy_observation.SPEC}")
        constants = {k: float(z[f"obs/{k}"]) for k in numpy_observation.CONSTANTS if f"obs/{k}" in z.files}
        n = int(z["n_hidden"])
        hidden = tuple((z[f"hidden_{i}/kernel"].astype(np.float32), z[f"hidden_{i}/bias"].astype(np.float32))
                       for i in range(n))
        mean = (z["mean/kernel"].astype(np.float32), z["mean/bias"].astype(np.float32))
        meta = {k[5:]: str(z[k]) for k in z.files if k.startswith("meta/")}
        shield = {k: float(z[f"shield/{k}"]) for k in numpy_shield.CONSTANTS if f"shield/{k}" in z.files}
        horizon = int(z["shield/horizon"]) if "shield/horizon" in z.files else None
        mode = str(z["shield/mode"]) if "shield/mode" in z.files else "nearest"
        return NumpyPolicy(hidden=hidden, mean=mean, action_low=z["action_low"].astype(np.float32),
                           action_high=z["action_high"].astype(np.float32), meta=meta, format=fmt, obs_spec=spec,
                           constants=constants, shield_constants=shield, shield_horizon=horizon, shield_mode=mode)
