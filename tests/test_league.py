"""The opponent league: per-episode draws that follow the weights (and never a zero weight), exact PFSP
counters and weights on hand-made episodes, snapshots equal to A's actor bit for bit, and the loop counting
each finished episode against the member it was drawn against."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpursuit.agents.sac import SAC, SACHyper
from jaxpursuit.env import EnvParams, PursuitEnv, hashrng, opponents
from jaxpursuit.loop import league
from jaxpursuit.loop.fused import make_train, member_index
from jaxpursuit.loop.league import LEAGUE, N_ANCHORS, LeagueParams
from tests.conftest import pool_env

K = 3  # snapshot slots
M = N_ANCHORS + K


def draws(b_mix, b_pool, n=40000, seed=0):
    """The member (index into league.member_names) of n episodes' resets."""
    u = jax.vmap(lambda k: hashrng.uniforms(k, opponents.N_UNIFORMS))(jax.random.split(jax.random.key(seed), n))
    params = EnvParams.create(b_mix=b_mix, b_pool=b_pool)
    opp = jax.jit(jax.vmap(opponents.sample, in_axes=(0, None)))(u, params)
    return np.asarray(member_index(opp))


@pytest.mark.parametrize("b_mix,b_pool", [
    ((0.1, 0.0, 0.3, 0.6), (0.5, 0.0, 0.25, 0.125, 0.125, 0.0)),
    ((0.0, 0.0, 0.0, 1.0), (0.0, 1e-3, 0.0, 0.0, 0.999, 0.0)),
])
def test_the_per_episode_draw_follows_the_weights_and_never_draws_a_zero(b_mix, b_pool):
    n = 40000
    got = np.bincount(draws(b_mix, b_pool, n), minlength=3 + len(b_pool)) / n
    want = np.concatenate([b_mix[:3], b_mix[3] * np.asarray(b_pool) / sum(b_pool)])
    assert np.all(got[want == 0] == 0)  # never, not merely rarely
    sd = np.sqrt(want * (1 - want) / n)
    assert np.all(np.abs(got - want) <= 5 * sd + 1e-12), (got, want)


def test_a_weight_next_to_zeros_is_the_only_one_drawn():
    for j in range(4):
        pool = np.zeros(4)
        pool[j] = 1.0
        assert set(draws((0.0, 0.0, 0.0, 1.0), pool, n=2000, seed=j)) == {3 + j}


def lp(**kw) -> LeagueParams:
    return LeagueParams.create(mode=LEAGUE, snapshots=K, base=(0.0, 0.0, 1.0, 1.0, 1.0, 1.0), **kw)


def fresh(valid=(True, True, False), newest=1):
    state = league.init({"w": jnp.zeros((2,))}, K)
    return state.replace(valid=jnp.asarray(valid), newest=jnp.int32(newest))


def test_counters_are_exact_on_hand_made_episodes():
    params = lp(window=4.0)  # decay 0.75 per episode against a member
    state = fresh()
    # step 1: envs 0-2 finish against member 2 (random): win, loss, draw; env 3 is still running
    state = league.record_episodes(state, params, done=jnp.array([True, True, True, False]),
                                   member=jnp.array([2, 2, 2, 7]), won=jnp.array([True, False, False, True]),
                                   lost=jnp.array([False, True, False, False]))
    # step 2: one win against member 2, one win against snapshot 1 (member 7)
    state = league.record_episodes(state, params, done=jnp.array([True, False, False, True]),
                                   member=jnp.array([2, 0, 0, 7]), won=jnp.array([True, False, False, True]),
                                   lost=jnp.zeros(4, bool))
    g, w = np.asarray(state.games), np.asarray(state.wins)
    assert g[2] == pytest.approx(3 * 0.75 + 1) and w[2] == pytest.approx(1 * 0.75 + 1)
    assert state.losses[2] == pytest.approx(0.75) and state.draws[2] == pytest.approx(0.75)
    assert g[7] == 1.0 and w[7] == 1.0 and np.sum(g) == pytest.approx(4.25)
    np.testing.assert_array_equal(state.total_games, [0, 0, 4, 0, 0, 0, 0, 1, 0])
    rate = np.asarray(league.win_rate(state))
    assert rate[2] == pytest.approx((1.75 + 1) / (3.25 + 2)) and rate[0] == 0.5 and rate[7] == pytest.approx(2 / 3)


@pytest.mark.parametrize("rule", ["hard", "variance", "uniform"])
def test_weights_are_exact(rule):
    params = lp(rule=rule, power=2.0, newest_share=0.2, anchor_share=0.3)
    state = fresh().replace(games=jnp.asarray([0, 0, 4, 2, 0, 6, 8, 2, 0], jnp.float32),
                            wins=jnp.asarray([0, 0, 3, 0, 0, 6, 1, 2, 0], jnp.float32))
    w = (np.asarray(state.wins) + 1) / (np.asarray(state.games) + 2)
    f = {"hard": (1 - w) ** 2, "variance": w * (1 - w), "uniform": np.ones(M)}[rule]
    member = np.array([0, 0, 1, 1, 1, 1, 1, 1, 0], bool)  # anchors with base > 0, valid snapshots 0 and 1
    pri = f * member
    anchors = pri * (np.arange(M) < N_ANCHORS)
    newest = np.eye(M)[N_ANCHORS + 1]
    want = 0.5 * pri / pri.sum() + 0.3 * anchors / anchors.sum() + 0.2 * newest
    got = np.asarray(league.league_weights(state, params))
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)
    assert got[0] == got[1] == got[8] == 0.0 and got.sum() == pytest.approx(1.0)
    b_mix, b_pool = (np.asarray(x) for x in league.pool_weights(jnp.asarray(got)))
    np.testing.assert_allclose(b_mix, [0, 0, got[2], got[3:].sum()], rtol=1e-6)
    np.testing.assert_array_equal(b_pool, got[3:])


def test_a_share_with_no_member_to_go_to_is_spread_over_the_rest():
    no_anchors = lp(newest_share=0.2, anchor_share=0.3).replace(base=jnp.zeros(N_ANCHORS))
    got = np.asarray(league.league_weights(fresh(), no_anchors))
    np.testing.assert_allclose(got[N_ANCHORS:], [0.5 * 0.5 / 0.7, (0.5 * 0.5 + 0.2) / 0.7, 0.0], rtol=1e-6)
    assert got[:N_ANCHORS].sum() == 0.0


def test_fixed_weights_are_the_stage_mix_with_the_newest_snapshot_as_the_policy():
    got = np.asarray(league.fixed_weights(fresh(newest=1), jnp.array([0.1, 0.2, 0.3, 0.4])))
    np.testing.assert_allclose(got, [0.1, 0.2, 0.3, 0, 0, 0, 0, 0.4, 0], rtol=1e-6)


def test_a_snapshot_fills_a_free_slot_then_replaces_the_weakest():
    params = lp()
    state = league.init({"w": jnp.zeros((2,))}, K)
    for i in range(K):
        state = league.add_snapshot(state, params, {"w": jnp.full((2,), float(i))}, jnp.int32(100 * i))
        assert int(state.newest) == i and bool(state.valid[i]) and int(state.born[i]) == 100 * i
    state = state.replace(weights=jnp.asarray([0, 0, 0, 0, 0, 0, 0.3, 0.1, 0.6], jnp.float32),
                          games=jnp.full(M, 5.0), total_games=jnp.full(M, 5, jnp.int32))
    state = league.add_snapshot(state, params, {"w": jnp.full((2,), 9.0)}, jnp.int32(900))
    assert int(state.newest) == 1 and int(state.born[1]) == 900  # slot 1 had the lowest weight
    np.testing.assert_array_equal(state.snapshots["w"][1], [9.0, 9.0])
    assert state.games[N_ANCHORS + 1] == 0 and state.total_games[N_ANCHORS + 1] == 0 and state.games[0] == 5
    # the newest is never the one replaced, even at the lowest weight
    state = state.replace(weights=jnp.asarray([0, 0, 0, 0, 0, 0, 0.5, 0.0, 0.5], jnp.float32))
    state = league.add_snapshot(state, params, {"w": jnp.full((2,), 7.0)}, jnp.int32(1000))
    assert int(state.newest) in (0, 2)
    np.testing.assert_array_equal(state.snapshots["w"][1], [9.0, 9.0])
    np.testing.assert_array_equal(league.newest_actor(state)["w"], [7.0, 7.0])


@pytest.fixture(scope="module")
def loop():
    plain = PursuitEnv(max_obstacles=2, max_steps=20)
    agent = SAC(plain.obs_size, plain.action_size, hidden=(8,))
    env = pool_env(plain, agent, max_snapshots=K)
    init, chunk = make_train(env, agent, num_envs=8, buffer_size=512, batch_size=16, learning_starts=0,
                             iters_per_chunk=40, max_snapshots=K)
    params = env.make_params(n_obstacles_max=2)
    return env, jax.jit(init)(jax.random.key(0), params), jax.jit(chunk), params


def test_the_snapshot_is_as_actor_bit_for_bit_when_taken_and_the_loop_counts_every_episode(loop):
    env, runner, chunk, params = loop
    start = lp(snapshot_every=8 * 40, newest_share=0.3, anchor_share=0.3).replace(snapshot_now=jnp.bool_(True))
    before = jax.tree.map(np.asarray, runner.agent.actor_params)
    runner1, _ = chunk(runner, params, start, SACHyper.create(), jnp.int32(1))
    state = runner1.league
    assert bool(state.valid[0]) and int(state.born[0]) == 0
    for a, b in zip(jax.tree.leaves(jax.tree.map(lambda x: x[0], state.snapshots)), jax.tree.leaves(before),
                    strict=True):
        np.testing.assert_array_equal(np.asarray(a), b)  # A as it was when the chunk began
    # the chunk's end was due a periodic snapshot (one chunk = snapshot_every): A after its updates
    after = jax.tree.map(np.asarray, runner1.agent.actor_params)
    assert int(state.newest) == 1 and int(state.born[1]) == 320 and int(state.next_snapshot) == 2 * 320
    assert int(np.sum(np.asarray(state.valid))) == 2
    for a, b in zip(jax.tree.leaves(league.newest_actor(state)), jax.tree.leaves(after), strict=True):
        np.testing.assert_array_equal(np.asarray(a), b)
    # every episode that finishes is counted against one member: in the next chunk, whose episodes were
    # all drawn from the league, only members in the pool
    runner2, m = chunk(runner1, params, start.replace(snapshot_now=jnp.bool_(False)), SACHyper.create(),
                       jnp.int32(1))
    played = np.asarray(runner2.league.total_games) - np.asarray(state.total_games)
    assert played.sum() == int(m["episodes"]) > 8
    assert played[0] == played[1] == 0  # straight and circle have base weight 0
    weights = np.asarray(runner2.league.weights)
    assert weights.sum() == pytest.approx(1.0) and weights[N_ANCHORS + int(runner2.league.newest)] >= 0.3
    np.testing.assert_allclose(m["league_weights"], weights)


def test_only_one_controller_drawn_means_every_episode_against_it(loop):
    env, runner, chunk, params = loop
    one = lp().replace(base=jnp.asarray([0, 0, 0, 0, 1.0, 0], jnp.float32), anchor_share=jnp.float32(1.0))
    runner, _ = chunk(runner, params, one, SACHyper.create(), jnp.int32(1))  # the reset's episodes end
    before = np.asarray(runner.league.total_games)
    runner, m = chunk(runner, params, one, SACHyper.create(), jnp.int32(1))
    games = np.asarray(runner.league.total_games) - before
    assert games[4] == int(m["episodes"]) > 0 and games.sum() == games[4]


def test_the_default_curriculum_s_league_stage_and_paper_observations():
    from jaxpursuit import config
    from jaxpursuit.experiment.setup import Setup

    for mode, controllers_in in (("egocentric", True), ("paper", False)):
        setup = Setup.create(config.load(["stage=all", f"env.obs_mode={mode}"]))
        vi = setup.stages[-1]
        assert vi.spec.league and int(vi.league.mode) == LEAGUE and int(vi.league.snapshot_every) == 200000
        assert [int(s.league.mode) for s in setup.stages[:-1]] == [league.FIXED] * 5
        base = np.asarray(vi.league.base)
        assert base[2] == 1.0 and bool(np.all(base[3:] > 0)) == controllers_in  # random, then the controllers
        assert setup.train_env.pool_size == league.pool_size(8) and setup.env.pool_size == 1


@pytest.mark.parametrize("n_rays", [1, 9])
def test_a_chunk_on_the_papers_observation_traces_without_the_controllers(n_rays):
    """With env.obs_mode=paper (protocol=paper: n_rays 1) the controllers, which read the egocentric
    observation, are never built into the pool's policy; the training chunk traces (shapes only, nothing
    compiles) and B's actions for controller members are zeros."""
    plain = PursuitEnv(max_obstacles=2, max_steps=20, obs_mode="paper", n_rays=n_rays)
    agent = SAC(plain.obs_size, plain.action_size, hidden=(8,))
    env = pool_env(plain, agent, max_snapshots=K)
    init, chunk = make_train(env, agent, num_envs=4, buffer_size=64, batch_size=8, learning_starts=0,
                             iters_per_chunk=2, max_snapshots=K)
    params = env.make_params(n_obstacles_max=2, b_mix=(0.0, 0.0, 0.0, 1.0))
    runner = jax.eval_shape(init, jax.random.key(0), params)
    out, _ = jax.eval_shape(chunk, runner, params, lp(), SACHyper.create(), jnp.int32(1))
    assert out.obs.shape == (4, plain.obs_size)
    act = league.make_act(agent.deterministic_action, controllers_read=False)
    pool = env.validate(params).opponent_params
    a = jax.jit(act)(pool, jnp.ones(plain.obs_size), jnp.int32(0))  # member 0: pure pursuit
    np.testing.assert_array_equal(np.asarray(a), np.zeros(2))
