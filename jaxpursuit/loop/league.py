"""The opponent league: B drawn per episode from a pool, with prioritized fictitious self-play (PFSP), on device.

The pool's members, in this order (`member_names`):

- the scripted kinds of Table 1 (straight, circle, random: the env's own B);
- the classical controllers (pure pursuit, proportional navigation, evasive: `baselines.controllers`);
- `max_snapshots` frozen copies of A's actor, stacked along a leading axis, with a validity mask.

All of it is traced data: `LeagueState` (snapshots, outcome counters, draw weights) lives in the runner
state, `LeagueParams` (the stage's rule and shares) is a traced argument of the chunk, so adding a
snapshot or changing a weight changes values, never shapes. The env plays the policy members through
its pool opponent: `pool_weights` turns the league's weights into the env's `b_mix` (the scripted kinds
and the policy's total) and `b_pool` (the controllers and snapshots), from which each episode draws its
member at reset; `make_act` is the pool's apply function, `act(pool, obs_b, member)`.

PFSP (AlphaStar): A's win rate w against each member, from outcome counts that decay per episode
against it, gives the member the priority f_hard(w) = (1 - w)^p (the members A still loses to) or the
variance rule w (1 - w); a fixed share of the draws goes to the newest snapshot and one to the anchors
(the scripted kinds and controllers), so that A never forgets them. A snapshot of A joins every
`snapshot_every` env steps, into a free slot or in place of the snapshot of lowest weight.

In a stage that is not a league stage (`mode` FIXED) B is drawn as the stage's b_mix says, and a policy
B is the newest snapshot alone (the paper's frozen self-play copy, taken when the stage begins).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxpursuit.baselines import controllers
from jaxpursuit.env import PursuitEnv
from jaxpursuit.env.observation import EGOCENTRIC
from jaxpursuit.env.params import B_KINDS, B_POLICY, EnvParams

SCRIPTED = B_KINDS[:B_POLICY]  # straight, circle, random
ANCHORS = (*SCRIPTED, *controllers.KINDS)  # the fixed members, before the snapshots
N_ANCHORS = len(ANCHORS)
N_CONTROLLERS = len(controllers.KINDS)
FIXED, LEAGUE = 0, 1  # LeagueParams.mode
RULES = ("hard", "variance", "uniform")  # LeagueParams.rule


def member_names(max_snapshots: int) -> list[str]:
    return [*ANCHORS, *(f"snapshot {i}" for i in range(max_snapshots))]


def pool_size(max_snapshots: int) -> int:
    """The env's pool (the policy members): the controllers and the snapshot slots."""
    return N_CONTROLLERS + max_snapshots


@struct.dataclass
class LeagueParams:
    """A stage's league, traced (int32 / float32 scalars, `base` (N_ANCHORS,))."""

    mode: jax.Array  # FIXED or LEAGUE
    rule: jax.Array  # index into RULES
    power: jax.Array  # p of f_hard
    newest_share: jax.Array  # of the draws, to the newest snapshot
    anchor_share: jax.Array  # of the draws, to the anchors (by their own priorities)
    decay: jax.Array  # per episode against a member, of its outcome counts (1 - 1/window)
    snapshot_every: jax.Array  # env steps between snapshots in a league stage
    snapshots: jax.Array  # snapshot slots in use (<= max_snapshots)
    base: jax.Array  # (N_ANCHORS,) the anchors' base weights (0: not in the pool)
    snapshot_now: jax.Array  # bool: take a snapshot of A before this chunk (a self-play stage's first)

    @classmethod
    def create(cls, mode: int = FIXED, rule: str = "hard", power: float = 2.0, newest_share: float = 0.0,
               anchor_share: float = 0.0, window: float = 100.0, snapshot_every: int = 0, snapshots: int = 1,
               base: Any = (1.0,) * N_ANCHORS, snapshot_now: bool = False) -> LeagueParams:
        f, i = jnp.float32, jnp.int32
        return cls(mode=i(mode), rule=i(RULES.index(rule)), power=f(power), newest_share=f(newest_share),
                   anchor_share=f(anchor_share), decay=f(1.0 - 1.0 / window), snapshot_every=i(snapshot_every),
                   snapshots=i(snapshots), base=jnp.asarray(base, jnp.float32), snapshot_now=jnp.bool_(snapshot_now))


@struct.dataclass
class LeagueState:
    """The pool and A's record against each member (arrays over members have N_ANCHORS + K entries)."""

    snapshots: Any  # actor parameters, each leaf (K, ...)
    valid: jax.Array  # (K,) bool
    born: jax.Array  # (K,) int32 env step at which the snapshot was taken (-1: empty)
    newest: jax.Array  # int32 slot of the newest snapshot (-1: none yet)
    next_snapshot: jax.Array  # int32 env step of a league stage's next snapshot
    games: jax.Array  # (M,) float32 decayed counts of finished episodes against each member
    wins: jax.Array  # (M,) A's wins among them (the P1 rule (33), and A did not crash)
    draws: jax.Array  # (M,)
    losses: jax.Array  # (M,)
    total_games: jax.Array  # (M,) int32 episodes against each member, undecayed
    weights: jax.Array  # (M,) float32 the draw weights in force (summing to 1 in a league stage)


@struct.dataclass
class PoolParams:
    """What the env's pool opponent plays: the controllers' values (kind (N_CONTROLLERS,)) and the snapshots;
    `use_controllers` / `use_snapshots` (unbatched bools) let B skip a group that no member of it is drawn from."""

    controllers: controllers.ControllerParams
    snapshots: Any
    use_controllers: jax.Array
    use_snapshots: jax.Array


def init(actor_template: Any, max_snapshots: int) -> LeagueState:
    m = N_ANCHORS + max_snapshots
    zeros = jnp.zeros(m, jnp.float32)
    return LeagueState(
        snapshots=jax.tree.map(lambda x: jnp.zeros((max_snapshots, *x.shape), x.dtype), actor_template),
        valid=jnp.zeros(max_snapshots, bool), born=jnp.full(max_snapshots, -1, jnp.int32),
        newest=jnp.int32(-1), next_snapshot=jnp.int32(0), games=zeros, wins=zeros, draws=zeros, losses=zeros,
        total_games=jnp.zeros(m, jnp.int32), weights=zeros)


def win_rate(state: LeagueState) -> jax.Array:
    """A's recent win rate against each member, with one win and one loss of prior (1/2 when unplayed)."""
    return (state.wins + 1.0) / (state.games + 2.0)


def in_pool(state: LeagueState, lp: LeagueParams) -> jax.Array:
    """(M,) bool: the members that may be drawn in a league stage."""
    k = state.valid.shape[0]
    return jnp.concatenate([lp.base > 0, state.valid & (jnp.arange(k) < lp.snapshots)])


def _normalised(x: jax.Array) -> jax.Array:
    total = jnp.sum(x)
    return jnp.where(total > 0, x / jnp.where(total > 0, total, 1.0), 0.0)


def priorities(state: LeagueState, lp: LeagueParams) -> jax.Array:
    """(M,) the PFSP priority of each member in the pool (0 outside it), times the anchors' base weights."""
    w = win_rate(state)
    f = jnp.select([lp.rule == 0, lp.rule == 1], [(1.0 - w) ** lp.power, w * (1.0 - w)], jnp.ones_like(w))
    k = state.valid.shape[0]
    return f * in_pool(state, lp) * jnp.concatenate([lp.base, jnp.ones(k, jnp.float32)])


def league_weights(state: LeagueState, lp: LeagueParams) -> jax.Array:
    """(M,) draw weights of a league stage, summing to 1: newest_share to the newest snapshot,
    anchor_share to the anchors by priority, the rest to every member by priority; a share with no
    member to go to is spread over the others."""
    pri = priorities(state, lp)
    m = pri.shape[0]
    anchor = jnp.arange(m) < N_ANCHORS
    newest = (jnp.arange(m) == N_ANCHORS + state.newest) & (state.newest >= 0) & in_pool(state, lp)
    w = ((1.0 - lp.newest_share - lp.anchor_share) * _normalised(pri)
         + lp.anchor_share * _normalised(pri * anchor) + lp.newest_share * _normalised(newest.astype(jnp.float32)))
    return _normalised(w)


def fixed_weights(state: LeagueState, b_mix: jax.Array) -> jax.Array:
    """(M,) the draw weights of a stage that is not a league stage: its b_mix's scripted kinds, and its
    policy weight on the newest snapshot."""
    m = state.games.shape[0]
    newest = (jnp.arange(m) == N_ANCHORS + state.newest) & (state.newest >= 0)
    scripted = jnp.zeros(m, jnp.float32).at[: B_POLICY].set(b_mix[:B_POLICY])
    return scripted + b_mix[B_POLICY] * newest


def current_weights(state: LeagueState, lp: LeagueParams, b_mix: jax.Array) -> jax.Array:
    return jnp.where(lp.mode == LEAGUE, league_weights(state, lp), fixed_weights(state, b_mix))


def pool_weights(weights: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(b_mix, b_pool) of the env from the members' (M,) weights."""
    n_scripted = len(SCRIPTED)
    pool = weights[n_scripted:]
    return jnp.concatenate([weights[:n_scripted], jnp.sum(pool, keepdims=True)]), pool


def record_episodes(state: LeagueState, lp: LeagueParams, done: jax.Array, member: jax.Array, won: jax.Array,
                    lost: jax.Array) -> LeagueState:
    """Count the episodes that finished (`done`, per env) against their members (M indices): each member's
    counts decay by `decay` per episode against it, then gain the new outcomes."""
    m = state.games.shape[0]

    def per_member(flags):
        return jax.ops.segment_sum(flags.astype(jnp.float32), member, num_segments=m)

    n = per_member(done)
    keep = lp.decay ** n
    return state.replace(games=state.games * keep + n, wins=state.wins * keep + per_member(done & won),
                         losses=state.losses * keep + per_member(done & lost),
                         draws=state.draws * keep + per_member(done & ~won & ~lost),
                         total_games=state.total_games + n.astype(jnp.int32))


def add_snapshot(state: LeagueState, lp: LeagueParams, actor: Any, env_steps: jax.Array) -> LeagueState:
    """`actor` joins as the newest snapshot: into the first free slot in use, else in place of the
    snapshot (other than the newest) of lowest weight; that member's record starts afresh."""
    k = state.valid.shape[0]
    slots = jnp.arange(k)
    usable = slots < jnp.maximum(lp.snapshots, 1)
    free = usable & ~state.valid
    w = state.weights[N_ANCHORS:]
    candidates = usable & (slots != state.newest) | (usable & (jnp.sum(usable) == 1))
    weakest = jnp.argmin(jnp.where(candidates, w, jnp.inf))
    slot = jnp.where(jnp.any(free), jnp.argmax(free), weakest).astype(jnp.int32)
    snapshots = jax.tree.map(lambda s, a: s.at[slot].set(a), state.snapshots, actor)
    j = N_ANCHORS + slot

    def reset(x):
        return x.at[j].set(jnp.zeros((), x.dtype))

    return state.replace(snapshots=snapshots, valid=state.valid.at[slot].set(True),
                         born=state.born.at[slot].set(env_steps), newest=slot, games=reset(state.games),
                         wins=reset(state.wins), draws=reset(state.draws), losses=reset(state.losses),
                         total_games=reset(state.total_games))


def newest_actor(state: LeagueState) -> Any:
    """The newest snapshot's parameters (zeros before the first)."""
    i = jnp.maximum(state.newest, 0)
    return jax.tree.map(lambda s: jnp.where(state.newest >= 0, s[i], jnp.zeros_like(s[i])), state.snapshots)


def controller_params(env: PursuitEnv, env_params: EnvParams) -> controllers.ControllerParams:
    """The three controllers' values (traceable: built from the traced env params inside the chunk)."""
    if env.obs_mode not in EGOCENTRIC:  # they cannot read it: values of the right shapes, never drawn (config)
        env = PursuitEnv(max_obstacles=0, n_rays=env.n_rays)
    each = [controllers.make(env, env_params, kind) for kind in controllers.KINDS]
    return jax.tree.map(lambda *xs: jnp.stack(xs), *each)


def pool_params(env: PursuitEnv, env_params: EnvParams, state: LeagueState, b_pool: jax.Array) -> PoolParams:
    return PoolParams(controllers=controller_params(env, env_params), snapshots=state.snapshots,
                      use_controllers=jnp.sum(b_pool[:N_CONTROLLERS]) > 0,
                      use_snapshots=jnp.sum(b_pool[N_CONTROLLERS:]) > 0)


def pool_env(env: PursuitEnv, actor_apply: Callable[[Any, jax.Array], jax.Array], actor_template: Any,
             max_snapshots: int) -> PursuitEnv:
    """`env`'s static options with the league's pool as its policy opponent (`make_train`'s env)."""
    defaults = EnvParams.create()  # the controllers' shapes only (their values come from each stage's params)
    shapes = jax.eval_shape(lambda: pool_params(env, defaults, init(actor_template, max_snapshots),
                                                jnp.zeros(pool_size(max_snapshots))))
    template = jax.tree.map(lambda s: np.zeros(s.shape, s.dtype), shapes)
    readable = env.obs_mode in EGOCENTRIC  # the controllers read the egocentric observation's entries alone
    return env.with_opponent(make_act(actor_apply, readable), template, pool_size(max_snapshots))


def make_act(actor_apply: Callable[[Any, jax.Array], jax.Array], controllers_read: bool = True
             ) -> Callable[[PoolParams, jax.Array, jax.Array], jax.Array]:
    """act(pool, obs, member) -> B's action: a controller (members 0..2 of the pool) or a snapshot
    running its own gathered parameters. A group that no member is drawn from is not computed (its
    flag is unbatched, so under vmap the cond stays a cond); within a group every env computes both
    branches' selection, as vmap must. With `controllers_read` false (an observation the controllers
    cannot read, env.obs_mode=paper) they are never built: `setup.league_params` gives them no weight."""

    def act(pool: PoolParams, obs: jax.Array, member: jax.Array) -> jax.Array:
        zeros = jnp.zeros(obs.shape[:-1] + (2,), obs.dtype)

        def by_controller(_):
            cp = jax.tree.map(lambda x: x[jnp.clip(member, 0, N_CONTROLLERS - 1)], pool.controllers)
            return controllers.act(cp, obs)

        def by_snapshot(_):
            k = jax.tree.leaves(pool.snapshots)[0].shape[0]
            params = jax.tree.map(lambda x: x[jnp.clip(member - N_CONTROLLERS, 0, k - 1)], pool.snapshots)
            return actor_apply(params, obs)

        a_ctrl = (jax.lax.cond(pool.use_controllers, by_controller, lambda _: zeros, None) if controllers_read
                  else zeros)
        a_snap = jax.lax.cond(pool.use_snapshots, by_snapshot, lambda _: zeros, None)
        return jnp.where(member < N_CONTROLLERS, a_ctrl, a_snap)

    return act


def metrics(state: LeagueState) -> dict:
    """What a metrics line keeps of the league: per member, A's recent win rate, the draw weights, the
    episodes played; and which snapshot slots hold a snapshot."""
    return {"league_win_rate": win_rate(state), "league_weights": state.weights,
            "league_games": state.total_games, "league_valid": state.valid}
