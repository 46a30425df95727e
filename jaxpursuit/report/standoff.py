"""Why the self-play stage ends in standoffs: what A earns while both cars stand, against what it earns moving.

    python -m jaxpursuit.report standoff RUN OUT.json     # RUN: a run or policy directory (its last stage's evaluation)

Plays the run's own end-of-run evaluation episodes (`eval.seed`, its last stage's scene and B) recorded whole
(`jaxpursuit.report.record`), and splits them as the evaluation record's `standoff_rate` does: a standoff is an
episode whose last 10 s both cars spent under 0.5 m/s. For the standoffs' last 10 s it gives A's mean reward
per step (25) and its parts k1 I1_A, k2 I2_A (0 at standstill: I2 = -|v| / (d + d0)), B's attack index I1_B,
the distance between the cars and the share of steps A holds B in its attack sector; for the other episodes
the same over the whole episode, and how many of them A ended by a collision.
"""

from pathlib import Path

import jax
import numpy as np

from jaxpursuit.metrics import STANDOFF_SPEED, STANDOFF_TIME
from jaxpursuit.report import record
from jaxpursuit.runs import loading
from jaxpursuit.runs.atomic import write_json_atomic


def standoff_record(run: str, out: Path) -> dict:
    loaded = loading.load_actor(run)
    setup, cfg = loaded.setup, loaded.config
    first = jax.tree.map(lambda x: x[0], (loaded.actor, loaded.opponent))
    params = loaded.env_params.replace(opponent_params=first[1])
    episodes = record.record(setup.env, setup.agent.deterministic_action, first[0], params,
                             record.episode_keys(jax.random.key(cfg.eval.seed), cfg.eval.episodes, cfg.eval.episodes))
    p = {k: float(getattr(params, k)) for k in ("k1", "k2", "k_rel", "stall_cost", "dt", "attack_dist", "attack_angle")}
    last = int(round(STANDOFF_TIME / p["dt"]))

    def standing(e):
        return e.steps >= last and bool((np.abs(e.v[:, -last:]) < STANDOFF_SPEED).all())

    def summary(group, window):
        if not group:
            return None
        cut = [(e, slice(-window, None) if window else slice(None)) for e in group]

        def mean(f):
            return float(np.mean(np.concatenate([f(e)[w] for e, w in cut])))

        def in_sector(e):  # A pointing at B from B's rear sector, within attack_dist (the capture condition)
            psi_b = e.psi[1, 1:]
            rel = e.pos[0, 1:] - e.pos[1, 1:]
            behind = -(rel[:, 0] * np.cos(psi_b) + rel[:, 1] * np.sin(psi_b)) / np.maximum(
                np.hypot(*rel.T), 1e-6) >= np.cos(p["attack_angle"])
            aim = ((-rel[:, 0]) * np.cos(e.psi[0, 1:]) + (-rel[:, 1]) * np.sin(e.psi[0, 1:])) / np.maximum(
                np.hypot(*rel.T), 1e-6) >= np.cos(p["attack_angle"])
            return behind & aim & (np.hypot(*rel.T) <= p["attack_dist"])

        return {"episodes": len(group), "A_reward_per_step": mean(lambda e: e.reward),
                "k1_I1_A_per_step": p["k1"] * mean(lambda e: e.i1[0]), "I1_B_per_step": mean(lambda e: e.i1[1]),
                "distance_m": mean(lambda e: e.distance[1:]), "A_holds_B_share": mean(in_sector),
                "A_collided": int(sum(e.collided[0] for e in group))}

    stand = [e for e in episodes if standing(e)]
    moving = [e for e in episodes if not standing(e)]
    result = {"command": f"python -m jaxpursuit.report standoff {run} {out}", "run": str(loading.resolve(run)),
              "stage": setup.stages[-1].name, "episodes": len(episodes), "standoffs": len(stand),
              "reward": {k: p[k] for k in ("k1", "k2", "k_rel", "stall_cost")},
              "standoff_last_10s": summary(stand, last), "other_episodes": summary(moving, 0)}
    write_json_atomic(out, result)
    return result

