"""PursuitEnv: the one-to-one confrontation with obstacles, gymnax-style pure functions.

``reset(key, params)`` and ``step_env`` / ``step`` work on one env; vmap them over thousands. Static
options (shapes and modes) are constructor arguments; every value lives in the traced `EnvParams`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from jaxpursuit.env import dynamics, fastmath, hashrng, observation, opponents, rewards, scene, shield, subbatch
from jaxpursuit.env import params as params_lib
from jaxpursuit.env.dynamics import CarState
from jaxpursuit.env.params import B_POLICY, EnvParams
from jaxpursuit.env.scene import Obstacles

# apply(opponent_params, obs) -> normalised action in [-1, 1]^2 (deterministic), e.g. a tanh-mean actor;
# with pool_size > 1, apply(opponent_params, obs, member), member the episode's int32 pool index.
OpponentApply = Callable[..., jax.Array]
Info = dict[str, jax.Array]
# How many headings a car's start may try where params.start_check: every eighth of a turn.
START_HEADINGS = 8

@struct.dataclass
class EnvState:
    car_a: CarState
    car_b: CarState
    obstacles: Obstacles
    opponent: opponents.OpponentState
    time: jax.Array  # int32 steps taken in this episode
    # B's avoidance field at its position (2,), computed with its collision check (see
    # opponents.body_sense).
    b_push: jax.Array
    # int32 steps in a row that A (B) has held the other in its attack sector within attack_dist.
    held_a: jax.Array
    held_b: jax.Array
    # b_push is derived from car B and the obstacles: after editing either by hand, recompute it with
    # `env.refresh(state, params)`.


class PursuitEnv:
    """Car A (the learner) pursues car B among obstacles.

    Args:
        max_obstacles: static size of the obstacle arrays (the mask marks those in use).
        n_rays: lidar rays per car; ray 0 is the paper's front ray along psi.
        max_steps: episode length M; reaching it truncates the episode.
        obs_mode: "egocentric" (default), "egocentric_near" (with the nearest surface all round) or "paper"
            (eq (22)); see `jaxpursuit.env.observation`.
        opponent_apply: the self-play actor's apply function ``apply(params, obs) -> action``, static;
            its parameters travel in ``EnvParams.opponent_params`` so a new opponent never recompiles.
        opponent_params: a template of those parameters, used by `default_params`.
        pool_size: members of a pool opponent (an opponent league): an episode whose B is the policy
            draws its member from ``EnvParams.b_pool`` at reset, and B plays
            ``apply(params, obs, member)``; 1 (default) is one policy, ``apply(params, obs)``.
        shield_horizon: steps over which the safety filter (`jaxpursuit.env.shield`) predicts a path, at
            most max_steps; None (default): `shield.DEFAULT_HORIZON` or max_steps, whichever is fewer. The
            filter itself is switched on by value (``EnvParams.shield``, ``shield_b``), never recompiling.
        shield_mode: what replaces an unsafe action, one of `shield.MODES`.
    """

    action_size = 2

    def __init__(
        self,
        max_obstacles: int = 20,
        n_rays: int = 9,
        max_steps: int = 500,
        obs_mode: str = "egocentric",
        opponent_apply: OpponentApply | None = None,
        opponent_params: Any = None,
        pool_size: int = 1,
        shield_horizon: int | None = None,
        shield_mode: str = "nearest",
    ) -> None:
        if shield_horizon is None and isinstance(max_steps, int):
            shield_horizon = min(shield.DEFAULT_HORIZON, max_steps)
        for name, value, least in (("max_obstacles", max_obstacles, 0), ("n_rays", n_rays, 1),
                                   ("max_steps", max_steps, 1), ("pool_size", pool_size, 1),
                                   ("shield_horizon", shield_horizon, 1)):
            if not isinstance(value, int) or isinstance(value, bool) or value < least:
                raise ValueError(f"PursuitEnv.{name} must be an int >= {least}, got {value!r}")
        if shield_horizon > max_steps:
            raise ValueError(f"PursuitEnv.shield_horizon must be <= max_steps={max_steps} (an episode), got "
                             f"{shield_horizon}")
        if shield_mode not in shield.MODES:
            raise ValueError(f"PursuitEnv.shield_mode must be one of {list(shield.MODES)}, got {shield_mode!r}")
        self.obs_size = observation.obs_size(obs_mode, n_rays)
        if (opponent_apply is None) != (opponent_params is None):
            raise ValueError("PursuitEnv.opponent_apply and opponent_params must be given together")
        self.max_obstacles = max_obstacles
        self.n_rays = n_rays
        self.max_steps = max_steps
        self.obs_mode = obs_mode
        self.opponent_apply = opponent_apply
        self._opponent_template = opponent_params
        self.pool_size = pool_size
        self.shield_horizon = shield_horizon
        self.shield_mode = shield_mode

    def with_opponent(self, opponent_apply: OpponentApply, opponent_params: Any, pool_size: int = 1) -> PursuitEnv:
        """This env's static options with another policy opponent (its apply function, a params template)."""
        return PursuitEnv(max_obstacles=self.max_obstacles, n_rays=self.n_rays, max_steps=self.max_steps,
                          obs_mode=self.obs_mode, opponent_apply=opponent_apply, opponent_params=opponent_params,
                          pool_size=pool_size, shield_horizon=self.shield_horizon, shield_mode=self.shield_mode)

    # ------------------------------------------------------------------ params
    @property
    def default_params(self) -> EnvParams:
        return self.make_params()

    def make_params(self, **overrides: Any) -> EnvParams:
        """Defaults with `overrides`, cast to fixed dtypes and validated (ValueError names the field)."""
        return self.validate(EnvParams.create(**self._with_opponent_slots(overrides)))

    def check_params(self, **overrides: Any) -> None:
        """The checks of `make_params(**overrides)` on the host alone (NumPy leaves, no device arrays): how a
        config checks its many stages' values. ValueError names the field."""
        params_lib.validate(EnvParams.create_host(**self._with_opponent_slots(overrides)), self.max_obstacles,
                            self.opponent_apply is not None, self.pool_size)

    def _with_opponent_slots(self, overrides: dict[str, Any]) -> dict[str, Any]:
        """`overrides` with this env's opponent template and a uniform pool where they are not given."""
        return {"opponent_params": self._opponent_template, "b_pool": (1.0,) * self.pool_size, **overrides}

    def validate(self, params: EnvParams) -> EnvParams:
        """Check values on the host; return `params` with every leaf cast to its fixed dtype."""
        params = params_lib.canonicalize(params)
        params_lib.validate(params, self.max_obstacles, self.opponent_apply is not None, self.pool_size)
        return params

    # ------------------------------------------------------------------ api
    @property
    def n_reset_uniforms(self) -> int:
        return scene.N_START_UNIFORMS + scene.n_obstacle_uniforms(self.max_obstacles) + opponents.N_UNIFORMS

    def reset(self, key: jax.Array, params: EnvParams) -> tuple[jax.Array, EnvState]:
        """A fresh episode drawn from `key`."""
        return self.reset_from_uniforms(hashrng.uniforms(key, self.n_reset_uniforms), params)

    def reset_from_uniforms(self, u: jax.Array, params: EnvParams) -> tuple[jax.Array, EnvState]:
        """A fresh episode from `n_reset_uniforms` numbers uniform in [0, 1)."""
        n_obs = scene.n_obstacle_uniforms(self.max_obstacles)
        u_start, u_obs, u_opp = jnp.split(u, [scene.N_START_UNIFORMS, scene.N_START_UNIFORMS + n_obs])
        x, y, phi, v = scene.sample_starts(u_start, params)
        zero = jnp.zeros((), jnp.float32)
        obstacles = scene.sample_obstacles(u_obs, params, self.max_obstacles, x, y)
        phi, v = self.certified_starts(x, y, phi, v, obstacles, params)
        state = EnvState(
            car_a=CarState(x=x[0], y=y[0], phi=phi[0], v=v[0], delta=zero),
            car_b=CarState(x=x[1], y=y[1], phi=phi[1], v=v[1], delta=zero),
            obstacles=obstacles,
            opponent=opponents.sample(u_opp, params),
            time=jnp.zeros((), jnp.int32),
            b_push=opponents.body_sense(x[1], y[1], obstacles, params)[1],
            held_a=jnp.zeros((), jnp.int32),
            held_b=jnp.zeros((), jnp.int32),
        )
        return self.observe(state, params), state

    def certified_starts(self, x: jax.Array, y: jax.Array, phi: jax.Array, v: jax.Array, obstacles: Obstacles,
                         params: EnvParams) -> tuple[jax.Array, jax.Array]:
        """Both cars' start headings and speeds (2,): the drawn ones, or where params.start_check, for each
        car the first of `START_HEADINGS` headings (the drawn one, then turned by multiples of a full turn
        over `START_HEADINGS`) at the drawn speed, then the same at v_init_min, from which the safety filter
        certifies a way out over its horizon (a grid control with a backup that keeps clear for good,
        `shield.grid_margins` above shield_margin); the drawn ones where none is. A drawn start the filter
        certifies is kept as it is, so the check changes only the starts that no control could save."""

        def check(op):
            phi, v = op
            turn = jnp.arange(START_HEADINGS, dtype=jnp.float32) * (2.0 * jnp.pi / START_HEADINGS)
            heads = jnp.mod(phi[:, None] + turn + jnp.pi, 2.0 * jnp.pi) - jnp.pi  # (2, H) in [-pi, pi)
            heads = jnp.concatenate([phi[:, None], heads[:, 1:]], axis=1)  # the drawn heading exactly
            cand_phi = jnp.concatenate([heads, heads], axis=1)  # (2, 2H)
            cand_v = jnp.concatenate([jnp.broadcast_to(v[:, None], heads.shape),
                                      jnp.broadcast_to(params.v_init_min, heads.shape)], axis=1)
            shape = cand_phi.shape
            cars = CarState(x=jnp.broadcast_to(x[:, None], shape), y=jnp.broadcast_to(y[:, None], shape),
                            phi=cand_phi, v=cand_v, delta=jnp.zeros(shape, jnp.float32))

            def best(car: CarState) -> jax.Array:
                return jnp.max(shield.grid_margins(car, obstacles, params, self.shield_horizon))

            ok = jax.vmap(jax.vmap(best))(cars) > params.shield_margin
            pick = jnp.where(jnp.any(ok, axis=1), jnp.argmax(ok, axis=1), 0)[:, None]
            return tuple(jnp.take_along_axis(c, pick, axis=1)[:, 0] for c in (cand_phi, cand_v))

        return jax.lax.cond(params.start_check > 0, check, lambda op: op, (phi, v))

    def step_env(
        self,
        key: jax.Array,
        state: EnvState,
        action: jax.Array,
        params: EnvParams,
        action_b: jax.Array | None = None,
    ) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, Info]:
        """One step without auto-reset. `action` (and `action_b`, which overrides B's own policy) are
        normalised in [-1, 1]^2 as (acceleration, steering); `key` is unused (B's maneuver is drawn
        at reset) and kept for the gymnax signature."""
        del key
        if action_b is None:
            accel_b, steer_b = self._opponent_controls(state, params)
        else:
            accel_b, steer_b = self._physical(action_b, params)
        accel_a, steer_a = self._physical(action, params)
        accel_b = jnp.clip(accel_b, params.a_min, params.a_max)
        steer_b = jnp.clip(steer_b, params.delta_min, params.delta_max)
        (accel_a, accel_b), (steer_a, steer_b), (shield_a, shield_b) = self._shielded_pair(
            (state.car_a, state.car_b), (accel_a, accel_b), (steer_a, steer_b), state, params)

        def move(car, accel, steer):
            return dynamics.step_car(car, accel, steer, params.l_r, params.l_f, params.dt, params.v_min, params.v_max)

        accel_b, steer_b = jax.lax.optimization_barrier((accel_b, steer_b))
        car_a, ca, sa = move(state.car_a, accel_a, steer_a)
        car_b, cb, sb = move(state.car_b, accel_b, steer_b)
        car_a, ca, sa, car_b, cb, sb = jax.lax.optimization_barrier((car_a, ca, sa, car_b, cb, sb))
        obstacles = state.obstacles
        lidar_a = scene.cast_lidar(car_a.x, car_a.y, ca, sa, self.n_rays, obstacles, params)
        clear_a, clear_b, b_push = self._sense(car_a, car_b, obstacles, params)
        collision_a, collision_b = clear_a <= 0.0, clear_b <= 0.0

        pa, pb = (car_a.x, car_a.y, ca, sa), (car_b.x, car_b.y, cb, sb)
        i1_a = rewards.attack_index(*pa, *pb, params)
        i1_b = rewards.attack_index(*pb, *pa, params)
        i2_a = rewards.obstacle_index(car_a.v, lidar_a[0], params.d0)
        gx, gy = car_b.x - car_a.x, car_b.y - car_a.y
        distance = jnp.sqrt(gx * gx + gy * gy)
        penalty = rewards.distance_penalty(distance, params)
        sector_a, sector_b = rewards.in_attack_sector(*pa, *pb, params), rewards.in_attack_sector(*pb, *pa, params)
        held_a = jnp.where(rewards.holding(sector_a, distance, params), state.held_a + 1, 0)
        held_b = jnp.where(rewards.holding(sector_b, distance, params), state.held_b + 1, 0)
        capture_a, capture_b = rewards.captured(held_a, params), rewards.captured(held_b, params)
        capture = capture_a.astype(jnp.float32) - capture_b.astype(jnp.float32)
        reward = rewards.reward(i1_a, i2_a, penalty, collision_a, params, i1_b, car_a.v, capture)
        reward = reward - params.shield_penalty * shield_a.astype(jnp.float32)

        time = state.time + 1
        # A capture ends the game only where it is rewarded; with capture_reward = 0 it is only measured.
        terminated = collision_a | collision_b | ((params.capture_reward > 0) & (capture_a | capture_b))
        truncated = (time >= self.max_steps) & ~terminated
        obs = observation.observe(self.obs_mode, car_a, (ca, sa), car_b, (cb, sb), lidar_a, params,
                                  self._near(car_a, obstacles, params))
        info = {
            "I1_A": i1_a,
            "I1_B": i1_b,
            "I2_A": i2_a,
            "lidar_A": lidar_a[0],
            "distance": distance,
            "penalty": penalty,
            "collision_A": collision_a,
            "collision_B": collision_b,
            "in_sector_A": sector_a,
            "in_sector_B": sector_b,
            "capture_A": capture_a,
            "capture_B": capture_b,
            "speed_A": car_a.v,
            "speed_B": car_b.v,
            "clearance_A": clear_a,
            "clearance_B": clear_b,
            "shield_A": shield_a,
            "shield_B": shield_b,
            # the controls as applied (after the filter), in physical units
            "accel_A": accel_a,
            "steer_A": steer_a,
            "accel_B": accel_b,
            "steer_B": steer_b,
            "terminated": terminated,
            "truncated": truncated,
        }
        new_state = state.replace(car_a=car_a, car_b=car_b, time=time, b_push=b_push, held_a=held_a, held_b=held_b)
        return obs, new_state, reward.astype(jnp.float32), terminated | truncated, info

    def step(
        self,
        key: jax.Array,
        state: EnvState,
        action: jax.Array,
        params: EnvParams,
        action_b: jax.Array | None = None,
    ) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, Info]:
        """`step_env`, then a fresh episode drawn from `key` where it ended: the returned obs and state
        are the new episode's, reward, done and info belong to the step that ended the old one."""
        obs, state, reward, done, info, _ = self.step_transition(key, state, action, params, action_b)
        return obs, state, reward, done, info

    def step_transition(
        self,
        key: jax.Array,
        state: EnvState,
        action: jax.Array,
        params: EnvParams,
        action_b: jax.Array | None = None,
    ) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, Info, jax.Array]:
        """`step`, also returning the observation the step reached before any reset (the s' a
        replay buffer needs to bootstrap through truncation)."""
        final_obs, state, reward, done, info = self.step_env(key, state, action, params, action_b)
        obs, state = self.auto_reset(done, key, state, final_obs, params)
        return obs, state, reward, done, info, final_obs

    def refresh(self, state: EnvState, params: EnvParams) -> EnvState:
        """`state` with its derived fields recomputed from the cars and obstacles (after hand edits)."""
        b_push = opponents.body_sense(state.car_b.x, state.car_b.y, state.obstacles, params)[1]
        return state.replace(b_push=b_push)

    # ------------------------------------------------------------------ views
    def lidar(self, state: EnvState, params: EnvParams, car: str = "A") -> jax.Array:
        """All n_rays lidar distances of car "A" or "B" in `state`."""
        c = state.car_a if car == "A" else state.car_b
        u = dynamics.heading_vector(c, params.l_r, params.l_f)
        return scene.cast_lidar(c.x, c.y, *u, self.n_rays, state.obstacles, params)

    def observe(self, state: EnvState, params: EnvParams) -> jax.Array:
        """A's observation of `state`."""
        return self._observe(state.car_a, state.car_b, state.obstacles, params)

    def observe_b(self, state: EnvState, params: EnvParams) -> jax.Array:
        """B's observation of `state`: the same function as A's, from B's side."""
        return self._observe(state.car_b, state.car_a, state.obstacles, params)

    # ------------------------------------------------------------------ internals
    def _observe(self, me: CarState, other: CarState, obstacles: Obstacles, params: EnvParams) -> jax.Array:
        u_me = dynamics.heading_vector(me, params.l_r, params.l_f)
        u_other = dynamics.heading_vector(other, params.l_r, params.l_f)
        lidar = scene.cast_lidar(me.x, me.y, *u_me, self.n_rays, obstacles, params)
        return observation.observe(self.obs_mode, me, u_me, other, u_other, lidar, params,
                                   self._near(me, obstacles, params))

    def _near(self, car: CarState, obstacles: Obstacles, params: EnvParams) -> tuple | None:
        """The car's nearest surface where the observation takes it (`observation.needs_near`)."""
        return scene.nearest_surface(car.x, car.y, obstacles, params) if observation.needs_near(self.obs_mode) else None

    @staticmethod
    def _sense(car_a: CarState, car_b: CarState, obstacles: Obstacles,
               params: EnvParams) -> tuple[jax.Array, jax.Array, jax.Array]:
        """Both cars' clearances (the distance from the car's disc to the nearest obstacle or wall: a
        collision where <= 0) and B's avoidance field at its position (opponents.body_sense)."""
        clear_a = scene.clearance(car_a.x, car_a.y, obstacles, params) - params.car_radius
        clear_b, b_push = opponents.body_sense(car_b.x, car_b.y, obstacles, params)
        return clear_a, clear_b - params.car_radius, b_push

    def _shielded_pair(self, cars: tuple[CarState, CarState], accel: tuple[jax.Array, jax.Array],
                       steer: tuple[jax.Array, jax.Array], state: EnvState, params: EnvParams) -> tuple[tuple, ...]:
        """((accel_a, accel_b), (steer_a, steer_b), (intervened_a, intervened_b)): `_shielded` for A (on
        where params.shield) and for B (params.shield_b), in a loop of two steps over the cars, so that
        the filter, most of an env step's program, is traced and compiled once rather than once per car."""
        car = jax.tree.map(lambda a, b: jnp.stack([a, b]), *cars)
        on = jnp.stack([params.shield, params.shield_b])

        def one(i, out):
            a, s, hit = self._shielded(on[i], jax.tree.map(lambda x: x[i], car), out[0][i], out[1][i], state, params)
            return out[0].at[i].set(a), out[1].at[i].set(s), out[2].at[i].set(hit)

        a, s, hit = jax.lax.fori_loop(0, 2, one, (jnp.stack(accel), jnp.stack(steer), jnp.zeros(2, bool)))
        return (a[0], a[1]), (s[0], s[1]), (hit[0], hit[1])

    def _shielded(self, on: jax.Array, car: CarState, accel: jax.Array, steer: jax.Array, state: EnvState,
                  params: EnvParams) -> tuple[jax.Array, jax.Array, jax.Array]:
        """(accel, steer, intervened): the safety filter's control where `on` (a value of params), else the
        proposed one. The predicate is unbatched under a vmap over envs, so with the filter off it costs nothing."""

        def filtered(op):
            return shield.filter_controls(*op, params, self.shield_horizon, self.shield_mode)

        def unfiltered(op):
            return op[1], op[2], jnp.zeros((), bool)

        return jax.lax.cond(on > 0, filtered, unfiltered, (car, accel, steer, state.obstacles))

    @staticmethod
    def _physical(action: jax.Array, params: EnvParams) -> tuple[jax.Array, jax.Array]:
        """Normalised actions in [-1, 1] to acceleration and steering; a non-finite entry (a diverged
        policy's) counts as 0, so that no action can put NaN or inf into the state."""
        action = jnp.where(jnp.isfinite(action), action, 0.0)
        accel = dynamics.scale_action(action[..., 0], params.a_min, params.a_max)
        steer = dynamics.scale_action(action[..., 1], params.delta_min, params.delta_max)
        return accel, steer

    def _opponent_controls(self, state: EnvState, params: EnvParams) -> tuple[jax.Array, jax.Array]:
        car = state.car_b
        t = state.time.astype(jnp.float32) * params.dt
        accel, steer = opponents.scripted_controls(state.opponent, car, t, params)
        sin_phi, cos_phi = fastmath.sincos(car.phi)
        accel, steer = opponents.avoid(accel, steer, car, cos_phi, sin_phi, state.obstacles, params, state.b_push)
        if self.opponent_apply is None:
            return accel, steer

        def policy(_):
            args = (params.opponent_params, self.observe_b(state, params))
            if self.pool_size > 1:
                args = (*args, state.opponent.member)
            return self._physical(self.opponent_apply(*args), params)

        # The predicate depends on params alone, so under a vmap over envs it stays unbatched and a
        # scripted stage skips the network instead of computing it and selecting.
        pa, ps = jax.lax.cond(params.b_mix[B_POLICY] > 0, policy, lambda _: (accel, steer), None)
        use = state.opponent.kind == B_POLICY
        return jnp.where(use, pa, accel), jnp.where(use, ps, steer)

    # ------------------------------------------------------------------ auto-reset
    def auto_reset(
        self, done: jax.Array, key: jax.Array, state: EnvState, obs: jax.Array, params: EnvParams
    ) -> tuple[jax.Array, EnvState]:
        """(obs, state), or a fresh episode drawn from `key` (`reset`'s) where `done`: the reset half of
        `step_transition`, for callers that step with `step_env` and reset apart.

        Under vmap a plain select would draw a new episode for every env at every step (costlier than
        the step itself), so `subbatch.where_some` draws episodes only for the envs that are done, a
        batch of a 32nd of the envs at a time (all of them in a step where more are done at once, e.g.
        all envs truncating together), and skips the draw when none is.
        """
        return subbatch.where_some(done, lambda op: self.reset(*op), (obs, state), (key, params), divisor=32)
