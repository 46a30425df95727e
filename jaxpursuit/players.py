"""Cross-play players: every kind of player (a trained actor, a classical controller, a random player) as
one `Player` value, so that every pairing of a set plays in one compiled program (its kind picks the
branch of `act`: changing players changes values only). `play_all` plays every pairing, `verdict` reads
one player's results against the classical controllers."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxpursuit import config, metrics
from jaxpursuit.baselines import controllers
from jaxpursuit.env import hashrng
from jaxpursuit.env.params import B_POLICY
from jaxpursuit.experiment import CompileCounter, Setup, named

ACTOR, CONTROLLER, RANDOM = 0, 1, 2
CONTROLLER_LABELS = {"pure_pursuit": "pure pursuit", "proportional_navigation": "prop. navigation",
                     "evasive": "evasive"}
PROGRAM = "play_pairing"  # the name of the one compiled program of `play_all`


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
             key: jax.Array) -> dict:
    """Every pairing (row player as A, column player as B) over the same episodes, in one program;
    "compilations" is XLA's count of its compilations (from its compile events)."""
    act = make_act(setup.agent.deterministic_action)
    env = config.make_env(setup.cfg, opponent=(act, roster[0]))
    params = env.validate(env_params.replace(opponent_params=roster[0]))
    params = params.replace(b_mix=jnp.zeros(4, jnp.float32).at[B_POLICY].set(1.0))
    evaluator = jax.jit(named(metrics.make_evaluator(env, act, episodes), PROGRAM))
    n = len(roster)
    fields = {k: np.zeros((n, n)) for k in ("P1_A", "P1_B", "p1_A", "collision_A", "collision_B", "return_A")}
    with CompileCounter((PROGRAM,)) as compiled:
        for i, a in enumerate(roster):
            for j, b in enumerate(roster):
                rec = metrics.summarise(evaluator(a, params.replace(opponent_params=b), key))
                fields["P1_A"][i, j], fields["P1_B"][i, j] = rec["A"]["episode_ratio"], rec["B"]["episode_ratio"]
                fields["p1_A"][i, j], fields["return_A"][i, j] = rec["A"]["time_ratio"], rec["A"]["mean_return"]
                fields["collision_A"][i, j] = rec["A"]["collision_rate"]
                fields["collision_B"][i, j] = rec["B"]["collision_rate"]
    return {"players": labels, "episodes": episodes, "rows": "A", "columns": "B",
            **{k: v.tolist() for k, v in fields.items()}, "compilations": compiled.counts[PROGRAM]}


def verdict(record: dict, player: str) -> dict:
    """`player` against each classical controller: its P1 as A (row) and as B (column), and whether it
    wins (> 50%) both ways."""
    names = record["players"]
    i = names.index(player)
    out = {}
    for label in CONTROLLER_LABELS.values():
        j = names.index(label)
        as_a, as_b = record["P1_A"][i][j], record["P1_B"][j][i]
        out[label] = {"P1_as_A": as_a, "P1_as_B": as_b, "beats": bool(as_a > 0.5 and as_b > 0.5)}
    return out
