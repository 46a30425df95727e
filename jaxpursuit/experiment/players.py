"""Cross-play players: every kind of player (a trained actor, a classical controller, a random player) as
one `Player` value, so that every pairing of a set plays in one compiled program (its kind picks the
branch of `act`: changing players changes values only). `play_all` plays every pairing, `verdict` reads
one player's results against the classical controllers."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxpursuit import metrics
from jaxpursuit.baselines import controllers
from jaxpursuit.env import hashrng
from jaxpursuit.env.params import B_POLICY
from jaxpursuit.experiment.compile_counter import CompileCounter, named
from jaxpursuit.experiment.setup import Setup

ACTOR, CONTROLLER, RANDOM = 0, 1, 2
CONTROLLER_LABELS = {"pure_pursuit": "pure pursuit", "proportional_navigation": "prop. navigation",
                     "evasive": "evasive"}
PROGRAM = "play_pairing"  # the name of the one compiled program of `play_all`
# What a matrix keeps of each pairing's eval record: name -> (car, key) (car None: a figure of the episode).
FIELDS = {"P1_A": ("A", "episode_ratio"), "P1_B": ("B", "episode_ratio"), "p1_A": ("A", "time_ratio"),
          "collision_A": ("A", "collision_rate"), "collision_B": ("B", "collision_rate"),
          "return_A": ("A", "mean_return"), "win_A": ("A", "win_rate"), "win_B": ("B", "win_rate"),
          "draw": ("ties", "draw_rate"), "capture_A": ("A", "capture_rate"), "capture_B": ("B", "capture_rate"),
          "standoff": (None, "standoff_rate"), "intervention_A": ("A", "intervention_rate"),
          "intervention_B": ("B", "intervention_rate")}


@struct.dataclass
class Player:
    kind: jax.Array  # int32: ACTOR, CONTROLLER or RANDOM
    actor: Any  # actor parameters (a template where kind != ACTOR)
    controller: controllers.ControllerParams  # (a template where kind != CONTROLLER)


def random_action(obs: jax.Array) -> jax.Array:
    """Uniform actions in [-1, 1]^2 drawn from a hash of the observation's bits: a random player that
    needs no RNG state, deterministic in what it sees (and so reproducible across runs)."""
    bits = jax.lax.bitcast_convert_type(obs, jnp.uint32)
    salt = jnp.arange(obs.shape[-1], dtype=jnp.uint32) * jnp.uint32(0x9E3779B9)
    h = hashrng.lowbias32(jnp.sum(hashrng.lowbias32(bits ^ salt), axis=-1, dtype=jnp.uint32))
    u = jnp.stack([hashrng.lowbias32(h ^ jnp.uint32(0x243F6A88)), hashrng.lowbias32(h ^ jnp.uint32(0x85A308D3))],
                  -1)
    return (u >> 8).astype(jnp.float32) * (2.0 / 2**24) - 1.0


def make_act(actor_apply: Callable[[Any, jax.Array], jax.Array]) -> Callable[[Player, jax.Array], jax.Array]:
    """act(player, obs) -> action: the player's kind picks the actor, a controller or random."""
    branches = (lambda p, o: actor_apply(p.actor, o), lambda p, o: controllers.act(p.controller, o),
                lambda p, o: random_action(o))

    def act(player: Player, obs: jax.Array) -> jax.Array:
        return jax.lax.switch(player.kind, branches, player, obs)

    return act


def play_all(setup: Setup, env_params: Any, labels: list[str], roster: list[Player], episodes: int,
             key: jax.Array, shielded: Sequence[int] = ()) -> dict:
    """Every pairing (row player as A, column player as B) over the same episodes, in one program;
    "compilations" is XLA's count of its compilations (from its compile events). With `shielded` (indices
    into the roster) every pairing is played again with those players' safety filter on (EnvParams.shield
    where one plays A, shield_b where one plays B: values, so the same program), under "shielded"."""
    act = make_act(setup.agent.deterministic_action)
    env = setup.env.with_opponent(act, roster[0])
    params = env.validate(env_params.replace(opponent_params=roster[0]))
    params = params.replace(b_mix=jnp.zeros(4, jnp.float32).at[B_POLICY].set(1.0))
    evaluator = jax.jit(named(metrics.make_evaluator(env, act, episodes), PROGRAM))
    n = len(roster)

    def play(on: Sequence[int]) -> dict:
        fields = {k: np.zeros((n, n)) for k in FIELDS}
        for i, a in enumerate(roster):
            for j, b in enumerate(roster):
                filters = {"shield": jnp.float32(i in on), "shield_b": jnp.float32(j in on)}
                rec = metrics.summarise(evaluator(a, params.replace(opponent_params=b, **filters), key))
                for name, (car, key_) in FIELDS.items():
                    fields[name][i, j] = rec[key_] if car is None else rec[car][key_]
        return {k: v.tolist() for k, v in fields.items()}

    with CompileCounter((PROGRAM,)) as compiled:
        record = {"players": labels, "episodes": episodes, "rows": "A", "columns": "B", **play(())}
        if shielded:
            record["shielded"] = {"filtered": [labels[i] for i in shielded], **play(tuple(shielded))}
    return {**record, "compilations": compiled.counts[PROGRAM]}


def filtered(record: dict) -> dict:
    """`play_all`'s record as its "shielded" pass saw it (the filtered players' filter on), in the same
    layout as the raw one (for `verdict` and the tables)."""
    return {**record, **{k: v for k, v in record["shielded"].items() if k in FIELDS}}


def verdict(record: dict, player: str) -> dict:
    """`player` against each classical controller, as A (its row) and as B (its column): P1 (P3 as B),
    win, draw and loss rates, its collisions and the standoffs; `beats`: P1 above 50% both ways."""
    names = record["players"]
    i = names.index(player)
    out = {}
    for label in CONTROLLER_LABELS.values():
        j = names.index(label)

        def at(key: str, row: int, col: int) -> float:
            return record[key][row][col]

        as_a, as_b = at("P1_A", i, j), at("P1_B", j, i)
        out[label] = {"P1_as_A": as_a, "P1_as_B": as_b, "beats": bool(as_a > 0.5 and as_b > 0.5)}
        if "win_A" in record:
            out[label].update(
                win_as_A=at("win_A", i, j), draw_as_A=at("draw", i, j), loss_as_A=at("win_B", i, j),
                collision_as_A=at("collision_A", i, j), standoff_as_A=at("standoff", i, j),
                win_as_B=at("win_B", j, i), draw_as_B=at("draw", j, i), loss_as_B=at("win_A", j, i),
                collision_as_B=at("collision_B", j, i), standoff_as_B=at("standoff", j, i))
        if "intervention_A" in record:
            out[label].update(intervention_as_A=at("intervention_A", i, j),
                              intervention_as_B=at("intervention_B", j, i))
    return out
