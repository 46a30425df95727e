"""The paper's performance indexes (30)-(33) over fixed-seed episodes: one rollout, its counts, their summaries.

`make_rollout(env, act, record)` builds a pure function that plays one episode per key in parallel (no
auto-reset) with a deterministic policy for A, counting per episode; `make_evaluator` is its counts
alone and `jaxpursuit.report.record` its per-step trace. `summarise` turns the counts into the `eval` record:

- A.time_ratio = p1 and B.time_ratio = p3, eq (31): the share of an episode's steps with
  Delta I1 = I1_A - I1_B > 0 (resp. < 0), averaged over episodes; ties.time_ratio = p2. M is the
  number of steps the episode lasted (M = max_steps unless a collision ended it).
- A.episode_ratio = P1, B.episode_ratio = P3, ties.episode_ratio = P2, eq (33): the share of
  episodes whose cumulative advantage (32) is > 0 (< 0, = 0).
- collision_rate: the share of episodes that ended with that car hitting an obstacle or a wall.
- A.mean_return: the mean undiscounted return of A, eq (25).

P1 counts an episode as A's by the accumulated index alone, so an A that crashes early with a positive
sum "wins" it. Beside P1 each record also gives the outcome of each episode (`outcomes`):

- A.win_rate: sum Delta I1 > 0 and A did not collide; B.win_rate: sum Delta I1 < 0 and B did not
  collide (A's loss rate); ties.draw_rate: the rest (a tie in the sum, or the leader crashed).
- A.capture_rate (B.capture_rate): the share of episodes in which that car held the other in its
  attack sector within attack_dist for capture_time seconds in a row.
- standoff_rate: the share of episodes whose last STANDOFF_TIME seconds both cars spent under
  STANDOFF_SPEED (an episode shorter than that is no standoff).
- A.clearance (B.clearance): over the episodes, the median and 5th percentile of each episode's smallest
  clearance, the distance from that car's disc to the nearest obstacle or wall (<= 0: it collided), so
  that near misses show before they become crashes.
- A.intervention_rate (B.intervention_rate): the share of that car's steps in which the safety filter
  (`jaxpursuit.env.shield`, on where EnvParams.shield / shield_b) replaced its action; 0 with it off.

Over several seeds, `summarise_seeds` gives each figure's mean and its sample standard deviation
(ddof=1, `mean_sd`): with 3 seeds the population formula would understate the spread by 1.22x.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxpursuit.env import EnvState, PursuitEnv, rewards
from jaxpursuit.env.params import EnvParams

# act(actor_params, obs) -> action in [-1, 1]^2, e.g. SAC.deterministic_action (tanh of the mean).
Act = Callable[[Any, jax.Array], jax.Array]
# record(state, env_params, info, reward, alive) -> what a trace keeps of one step (after it), per env.
Record = Callable[[EnvState, EnvParams, dict, jax.Array, jax.Array], Any]

STANDOFF_SPEED = 0.5  # m/s: both cars slower than this ...
STANDOFF_TIME = 10.0  # s: ... over the episode's last this many seconds is a standoff


def empty_counts(episodes: int) -> dict:
    """The per-episode counts before the first step."""
    zeros_i = jnp.zeros(episodes, jnp.int32)
    zeros_b = jnp.zeros(episodes, bool)
    return {"steps": zeros_i, "m1": zeros_i, "m2": zeros_i, "m3": zeros_i, "advantage": jnp.zeros(episodes),
            "return": jnp.zeros(episodes), "collision_A": zeros_b, "collision_B": zeros_b,
            "hold_A": zeros_i, "hold_B": zeros_i, "capture_A": zeros_b, "capture_B": zeros_b, "slow": zeros_i,
            "clearance_A": jnp.full(episodes, jnp.inf), "clearance_B": jnp.full(episodes, jnp.inf),
            "shield_A": zeros_i, "shield_B": zeros_i}


def holds(info: dict, params: EnvParams) -> tuple[jax.Array, jax.Array]:
    """Whether A (B) holds the other in its attack sector within attack_dist at this step."""
    return (rewards.holding(info["in_sector_A"], info["distance"], params),
            rewards.holding(info["in_sector_B"], info["distance"], params))


def count_step(acc: dict, alive: jax.Array, info: dict, reward: jax.Array, params: EnvParams) -> dict:
    """Add one step to the counts of the episodes still `alive`: delta = Delta I1 (30) goes to m1/m2/m3
    by its sign (31) and to the cumulative advantage (32); the runs of steps in which a car holds the
    other (a capture once one lasts capture_time) and of steps with both cars slow (a standoff if the
    episode ends in one of STANDOFF_TIME)."""
    live = alive.astype(jnp.int32)
    delta = info["I1_A"] - info["I1_B"]
    hold_a, hold_b = holds(info, params)
    slow = (jnp.abs(info["speed_A"]) < STANDOFF_SPEED) & (jnp.abs(info["speed_B"]) < STANDOFF_SPEED)

    def run(count, on):
        return jnp.where(alive, jnp.where(on, count + 1, 0), count)

    run_a, run_b = run(acc["hold_A"], hold_a), run(acc["hold_B"], hold_b)
    return {
        "steps": acc["steps"] + live,
        "m1": acc["m1"] + live * (delta > 0), "m2": acc["m2"] + live * (delta == 0),
        "m3": acc["m3"] + live * (delta < 0),
        "advantage": acc["advantage"] + jnp.where(alive, delta, 0.0),
        "return": acc["return"] + jnp.where(alive, reward, 0.0),
        "collision_A": acc["collision_A"] | (alive & info["collision_A"]),
        "collision_B": acc["collision_B"] | (alive & info["collision_B"]),
        "hold_A": run_a, "hold_B": run_b,
        "capture_A": acc["capture_A"] | rewards.captured(run_a, params),
        "capture_B": acc["capture_B"] | rewards.captured(run_b, params),
        "slow": run(acc["slow"], slow),
        "clearance_A": jnp.where(alive, jnp.minimum(acc["clearance_A"], info["clearance_A"]), acc["clearance_A"]),
        "clearance_B": jnp.where(alive, jnp.minimum(acc["clearance_B"], info["clearance_B"]), acc["clearance_B"]),
        "shield_A": acc["shield_A"] + live * info["shield_A"],
        "shield_B": acc["shield_B"] + live * info["shield_B"],
    }


def finish_counts(acc: dict, params: EnvParams) -> dict:
    """The per-episode counts an evaluation keeps: the running counters become the standoff flag."""
    out = {k: v for k, v in acc.items() if k not in ("hold_A", "hold_B", "slow")}
    out["standoff"] = acc["slow"] >= rewards.steps_of(jnp.float32(STANDOFF_TIME), params)
    return out


def outcomes(advantage: jax.Array | np.ndarray, collision_a, collision_b) -> tuple:
    """(A won, B won) per episode: the sign of the summed advantage (32), and the winner did not crash."""
    return (advantage > 0) & ~collision_a, (advantage < 0) & ~collision_b


def make_rollout(env: PursuitEnv, act: Act, record: Record | None = None) -> Callable:
    """A pure `rollout(actor_params, env_params, keys) -> (counts, trace, first_state)`: one episode per
    key, `env.max_steps` steps, each episode counted only while alive; `trace` stacks `record` of every
    step (None without one), `first_state` is the batched state after the reset. Jit it."""
    vreset = jax.vmap(env.reset, in_axes=(0, None))
    vstep = jax.vmap(env.step_env, in_axes=(0, 0, 0, None))

    def rollout(actor_params: Any, env_params: EnvParams, keys: jax.Array) -> tuple[dict, Any, EnvState]:
        episodes = keys.shape[0]
        obs, first = vreset(keys, env_params)

        def step(carry, _):
            obs, state, alive, acc = carry
            obs, state, reward, done, info = vstep(keys, state, act(actor_params, obs), env_params)
            acc = count_step(acc, alive, info, reward, env_params)
            out = None if record is None else record(state, env_params, info, reward, alive)
            return (obs, state, alive & ~done, acc), out

        init = (obs, first, jnp.ones(episodes, bool), empty_counts(episodes))
        (_, _, _, acc), trace = jax.lax.scan(step, init, None, length=env.max_steps)
        return finish_counts(acc, env_params), trace, first

    return rollout


def episode_keys(key: jax.Array, episodes: int) -> jax.Array:
    """The keys of the `episodes` episodes an evaluation with `key` plays (their first n: the first n episodes)."""
    return jax.random.split(key, episodes)


def make_evaluator(env: PursuitEnv, act: Act, episodes: int) -> Callable[[Any, EnvParams, jax.Array], dict]:
    """A pure `evaluate(actor_params, env_params, key) -> per-episode counts` of `episodes` episodes; jit it."""
    rollout = make_rollout(env, act)

    def evaluate(actor_params: Any, env_params: EnvParams, key: jax.Array) -> dict:
        return rollout(actor_params, env_params, episode_keys(key, episodes))[0]

    return evaluate


# The figures of an `eval` record (`summarise`), as dotted paths: what a stage's `until` criteria may name.
RECORD_FIGURES = ("A.time_ratio", "A.episode_ratio", "A.collision_rate", "A.mean_return", "A.win_rate",
                  "A.capture_rate", "A.clearance.median", "A.clearance.p5", "A.intervention_rate",
                  "B.time_ratio", "B.episode_ratio", "B.collision_rate", "B.win_rate", "B.capture_rate",
                  "B.clearance.median", "B.clearance.p5", "B.intervention_rate",
                  "ties.time_ratio", "ties.episode_ratio", "ties.draw_rate", "standoff_rate", "mean_length")


def figure(record: dict, path: str) -> float:
    """The figure at dotted `path` ("A.episode_ratio") of an eval record."""
    for part in path.split("."):
        record = record[part]
    return float(record)


def summarise(per_episode: dict) -> dict:
    """The `eval` record of eqs (31) and (33) from `make_evaluator`'s per-episode arrays (host side)."""
    e = {k: np.asarray(v) for k, v in jax.device_get(per_episode).items()}
    steps = np.maximum(e["steps"], 1)
    adv = e["advantage"]

    def f(x):
        return float(np.mean(x))

    win_a, win_b = outcomes(adv, e["collision_A"], e["collision_B"])
    total = float(np.sum(e["steps"]))

    def safety(car: str) -> dict:
        return {"clearance": clearance_figures(e[f"clearance_{car}"]),
                "intervention_rate": float(np.sum(e[f"shield_{car}"])) / max(total, 1.0)}

    return {
        "episodes": int(len(steps)),
        "A": {"time_ratio": f(e["m1"] / steps), "episode_ratio": f(adv > 0), "collision_rate": f(e["collision_A"]),
              "mean_return": f(e["return"]), "win_rate": f(win_a), "capture_rate": f(e["capture_A"]),
              **safety("A")},
        "B": {"time_ratio": f(e["m3"] / steps), "episode_ratio": f(adv < 0), "collision_rate": f(e["collision_B"]),
              "win_rate": f(win_b), "capture_rate": f(e["capture_B"]), **safety("B")},
        "ties": {"time_ratio": f(e["m2"] / steps), "episode_ratio": f(adv == 0), "draw_rate": f(~win_a & ~win_b)},
        "standoff_rate": f(e["standoff"]),
        "mean_length": f(e["steps"]),
    }


def clearance_figures(smallest: np.ndarray) -> dict:
    """The median and 5th percentile (linear interpolation) of the episodes' smallest clearances (m)."""
    x = np.asarray(smallest, dtype=float)
    return {"median": float(np.median(x)), "p5": float(np.percentile(x, 5))}


def side(record: dict, car: str) -> dict:
    """One player's outcome in a summarised record where it plays `car` ("A" or "B"): its episode ratio
    (P1, or P3 as B, eq 33), win and collision rates, and the record's standoff rate."""
    return {"episode_ratio": record[car]["episode_ratio"], "win_rate": record[car]["win_rate"],
            "collision_rate": record[car]["collision_rate"], "standoff_rate": record["standoff_rate"]}


def mean_sd(values: Sequence[float] | np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(mean, sample standard deviation with ddof=1) along `axis`; the sd of a single value is 0."""
    x = np.asarray(values, dtype=float)
    sd = np.std(x, axis=axis, ddof=1) if x.shape[axis] > 1 else np.zeros_like(np.mean(x, axis=axis))
    return np.mean(x, axis=axis), sd


def summarise_seeds(per_episode: dict) -> dict:
    """The `eval` record of per-episode arrays with a leading seed axis: one seed's record, or for K > 1
    seeds the mean of each figure over the seeds, with "spread" (their sample standard deviation,
    ddof=1, same layout), "seeds" and "per_seed" (each seed's record)."""
    e = {k: np.asarray(v) for k, v in jax.device_get(per_episode).items()}
    seeds = len(e["steps"])
    records = [summarise({k: v[i] for k, v in e.items()}) for i in range(seeds)]
    if seeds == 1:
        return records[0]
    figures = [{k: v for k, v in r.items() if k != "episodes"} for r in records]
    return {"episodes": records[0]["episodes"], "seeds": seeds,
            **jax.tree.map(lambda *xs: float(mean_sd(xs)[0]), *figures),
            "spread": jax.tree.map(lambda *xs: float(mean_sd(xs)[1]), *figures), "per_seed": records}
