"""What drawing B from the league costs: env steps/s with B scripted, one frozen snapshot, or the whole pool.

    python -m bench.league_cost [--quick] [--out FILE]

Three settings of the same compiled programs (the default config, stage VI's scene), timed side by side
in alternating runs so that a load on a shared machine falls on all alike:

- scripted: B maneuvers at random (the pool's controllers and snapshots are skipped by their conds);
- frozen: B is one snapshot of A (the paper's self-play: the controllers are skipped);
- league: every member is drawn, the three controllers and all `league.max_snapshots` snapshots, each
  env's B running its own gathered parameters, as in a league stage.

Two programs: the env alone (`vmap(step_transition)` of the training env, random actions for A, at 16
and 1024 envs) and the fused training chunk (env steps and SAC updates, the CPU default of 16 envs).
Each figure is the median over `--repeats` timed runs; `ratio` is each setting's steps/s over scripted's.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import jax
import jax.numpy as jnp

from jaxpursuit import config
from jaxpursuit.experiment.setup import Setup
from jaxpursuit.loop import league
from jaxpursuit.loop.league import LEAGUE, LeagueParams
from jaxpursuit.runs.atomic import write_json_atomic

SETTINGS = ("scripted", "frozen", "league")


def league_params(setting: str, max_snapshots: int) -> LeagueParams:
    if setting == "league":
        return LeagueParams.create(mode=LEAGUE, snapshots=max_snapshots, newest_share=0.2, anchor_share=0.3)
    return LeagueParams.create()


def stage_b_mix(setting: str) -> jax.Array:
    return jnp.asarray((0.0, 0.0, 1.0, 0.0) if setting == "scripted" else (0.0, 0.0, 0.0, 1.0), jnp.float32)


def full_pool(runner, actor, k: int):
    """Every slot of the runner's league holding a snapshot of `actor` (per seed), the newest in slot 0."""
    snaps = jax.tree.map(lambda a: jnp.broadcast_to(a[:, None], (a.shape[0], k, *a.shape[1:])), actor)
    return runner.league.replace(snapshots=snaps, valid=jnp.ones_like(runner.league.valid),
                                 newest=jnp.zeros_like(runner.league.newest))


def env_case(setup: Setup, num_envs: int, n_steps: int):
    """setting -> a timed function running n_steps of num_envs training envs (B as the setting says)."""
    env, k = setup.train_env, setup.max_snapshots
    base = setup.stages[-1].env_params
    actor = setup.agent.init(jax.random.key(0)).actor_params
    state = league.init(actor, k)
    state = state.replace(snapshots=jax.tree.map(lambda a: jnp.broadcast_to(a, (k, *a.shape)), actor),
                          valid=jnp.ones(k, bool), newest=jnp.int32(0))
    vreset = jax.vmap(env.reset, in_axes=(0, None))
    vstep = jax.vmap(env.step_transition, in_axes=(0, 0, 0, None))

    def params_for(weights):
        b_mix, b_pool = league.pool_weights(weights)
        return base.replace(b_mix=b_mix, b_pool=b_pool, opponent_params=league.pool_params(env, base, state, b_pool))

    @jax.jit
    def run(weights, key):
        params = params_for(weights)
        _, env_state = vreset(jax.random.split(key, num_envs), params)

        def body(carry, i):
            s, total = carry
            k_a, k_e = jax.random.split(jax.random.fold_in(key, i))
            action = jax.random.uniform(k_a, (num_envs, 2), minval=-1.0, maxval=1.0)
            _, s, r, *_ = vstep(jax.random.split(k_e, num_envs), s, action, params)
            return (s, total + jnp.sum(r)), None

        return jax.lax.scan(body, (env_state, jnp.zeros(())), jnp.arange(n_steps))[0][1]

    cases = {}
    for setting in SETTINGS:
        weights = league.current_weights(state, league_params(setting, k), stage_b_mix(setting))
        run(weights, jax.random.key(0)).block_until_ready()  # compile once (the same program for all three)

        def timed(weights=weights):
            return run(weights, jax.random.key(1)).block_until_ready()

        cases[setting] = timed
    return cases, num_envs * n_steps


def chunk_case(setup: Setup):
    """setting -> a timed function running one training chunk (learning from the first iteration)."""
    t, k = setup.train, setup.max_snapshots
    programs = setup.programs()
    chunk = jax.jit(programs.chunk)
    stage = setup.stages[-1]
    hyper, upi = stage.hyper, jnp.int32(t.updates_per_iter)
    runner = jax.jit(programs.init)(setup.keys(), stage.env_params)
    runner, _ = chunk(runner, stage.env_params, stage.league, hyper, upi)  # compile; fill the buffer
    runner = runner.replace(league=full_pool(runner, runner.agent.actor_params, k))
    cases = {}
    for setting in SETTINGS:
        params = stage.env_params.replace(b_mix=stage_b_mix(setting))
        lp = league_params(setting, k)

        def timed(params=params, lp=lp):
            out, m = chunk(runner, params, lp, hyper, upi)
            jax.block_until_ready(m)
            return out

        timed()
        cases[setting] = timed
    return cases, t.num_envs * t.iters_per_chunk


def measure(cases: dict, steps: int, repeats: int) -> dict:
    times = {s: [] for s in cases}
    for _ in range(repeats):
        for setting, fn in cases.items():  # alternating: a passing load falls on every setting alike
            t0 = time.perf_counter()
            fn()
            times[setting].append(time.perf_counter() - t0)
    rate = {s: steps / statistics.median(t) for s, t in times.items()}
    return {"env_steps_per_s": rate, "ratio": {s: rate[s] / rate["scripted"] for s in rate},
            "seconds": times}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--out", default=None, help="also write the JSON here")
    args = ap.parse_args(argv)
    repeats = args.repeats or (3 if args.quick else 7)
    cfg = config.load(["stage=all"])
    setup = Setup.create(cfg)
    out = {"benchmark": "league_cost", "max_snapshots": cfg.league.max_snapshots, "repeats": repeats,
           "device": jax.devices()[0].device_kind, "env": {}}
    for num_envs in (16, 1024):
        n_steps = (100 if args.quick else 400) if num_envs == 16 else (20 if args.quick else 50)
        cases, steps = env_case(setup, num_envs, n_steps)
        out["env"][str(num_envs)] = {"num_envs": num_envs, "steps": steps, **measure(cases, steps, repeats)}
    cases, steps = chunk_case(setup)
    out["chunk"] = {"num_envs": cfg.train.num_envs, "steps": steps, **measure(cases, steps, repeats)}
    print(json.dumps({k: v for k, v in out.items()}, indent=1, default=float))
    if args.out:
        write_json_atomic(args.out, out)
    return out


if __name__ == "__main__":
    main()
