"""Where the safety filter's time goes, and what its exact broad phase buys.

    python -m bench.shield_breakdown [--envs 16] [--repeats 20] [--out FILE]

In stage VI's scenes (the default config's VI values), from the states of a rollout of random actions:
- `env_step_ms`: a 200-step scan of the batched env step with the filter off and on for A (one program,
  the filter switched by value), per env step;
- `filter_ms`: `shield.filter_controls` alone on A's cars of the batch with random proposals, on every
  obstacle at once (`slots=None`) and in groups of `shield.NEAR_SLOTS` nearest first (the exact broad
  phase, what the env runs), and `is_safe` alone in groups (the proposal's check, which runs for every
  car at every step);
- `groups_needed`: the mean number of groups a car's paths are checked on, and the share of cars that
  need more than the first;
- `compile_s`: each of those programs' XLA compile time.
Each time is the median of `--repeats` runs, the variants timed in alternation so that a load on a shared
machine falls on all alike; `replaced` is the share of proposals the filter replaced.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import jax
import jax.numpy as jnp

from jaxpursuit import config
from jaxpursuit.env import shield
from jaxpursuit.experiment import factories
from jaxpursuit.runs.atomic import write_json_atomic

STEPS = 200


def compiled(fn, *args):
    """(executable, compile seconds) of jit(fn) at these arguments."""
    lowered = jax.jit(fn).lower(*args)
    t0 = time.perf_counter()
    exe = lowered.compile()
    return exe, time.perf_counter() - t0


def measure(num_envs: int, repeats: int) -> dict:
    cfg = config.load(["stage=all"])
    env = factories.make_env(cfg.env)
    vi = dict(cfg.curriculum.stages["VI"].env)
    stage = cfg.curriculum.stages["VI"]
    params = factories.make_env_params(cfg.env, env, **vi, n_obstacles_min=stage.n_obstacles[0],
                                       n_obstacles_max=stage.n_obstacles[1], obstacle_size_min=stage.obstacle_size[0],
                                       obstacle_size_max=stage.obstacle_size[1], start_size=stage.start_size)
    vstep = jax.vmap(env.step, in_axes=(0, 0, 0, None))

    def rollout(state, key, p):
        def body(s, k):
            u = jax.random.uniform(k, (num_envs, 2), minval=-1.0, maxval=1.0)
            _, s, _, _, info = vstep(jax.random.split(k, num_envs), s, u, p)
            return s, jnp.mean(info["shield_A"])
        return jax.lax.scan(body, state, jax.random.split(key, STEPS))

    _, state = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(jax.random.split(jax.random.key(0), num_envs), params)
    on = params.replace(shield=jnp.float32(1.0))
    run, compile_step = compiled(rollout, state, jax.random.key(1), params)
    state, _ = run(state, jax.random.key(1), params)  # states of a random rollout: cars among the obstacles
    cars, obstacles = state.car_a, state.obstacles
    accel, steer = shield.to_physical(jax.random.uniform(jax.random.key(2), (num_envs, 2), minval=-1.0, maxval=1.0),
                                      params)
    h = env.shield_horizon

    def filtered(slots):
        def fn(c, a, s, o, p):
            return jax.vmap(lambda c, a, s, o: shield.filter_controls(c, a, s, o, p, h, env.shield_mode, slots))(
                c, a, s, o)
        return fn

    def proposal(c, a, s, o, p):
        return jax.vmap(lambda c, a, s, o: shield.is_safe(c, a, s, shield.grouped(c, o, p, h, shield.NEAR_SLOTS), p,
                                                          h))(c, a, s, o)

    args = (cars, accel, steer, obstacles, params)
    grouped = f"in groups of {shield.NEAR_SLOTS}"
    programs = {"every obstacle at once": compiled(filtered(None), *args), grouped:
                compiled(filtered(shield.NEAR_SLOTS), *args), "is_safe alone": compiled(proposal, *args)}
    same = [jnp.array_equal(x, y) for x, y in zip(programs["every obstacle at once"][0](*args),
                                                   programs[grouped][0](*args), strict=True)]
    needed = jax.jit(jax.vmap(lambda c, o: shield.grouped(c, o, params, h, shield.NEAR_SLOTS).needed))(cars, obstacles)
    times = {k: [] for k in (*programs, "step off", "step on")}
    replaced = None
    for _ in range(repeats):
        for name, (exe, _) in programs.items():
            t0 = time.perf_counter()
            jax.block_until_ready(exe(*args))
            times[name].append(time.perf_counter() - t0)
        for name, p in (("step off", params), ("step on", on)):
            t0 = time.perf_counter()
            _, share = jax.block_until_ready(run(state, jax.random.key(3), p))
            times[name].append((time.perf_counter() - t0) / STEPS)
            if name == "step on":
                replaced = float(jnp.mean(share))
    ms = {k: 1e3 * statistics.median(v) for k, v in times.items()}
    return {
        "benchmark": "shield_breakdown", "device": jax.default_backend(), "num_envs": num_envs, "repeats": repeats,
        "shield_horizon": h, "max_obstacles": env.max_obstacles,
        "env_step_ms": {"off": ms["step off"], "on for A": ms["step on"]}, "replaced": replaced,
        "filter_ms": {k: ms[k] for k in programs},
        "compile_s": {"env step (rollout)": compile_step, **{k: c for k, (_, c) in programs.items()}},
        "broad_phase_same_answer": bool(all(same)),
        "groups_needed": {"mean": float(jnp.mean(jnp.sum(needed, axis=1))),
                          "share_more_than_one": float(jnp.mean(jnp.any(needed[:, 1:], axis=1)))},
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--out", help="also write the JSON to this file")
    a = ap.parse_args(argv)
    result = measure(a.envs, a.repeats)
    print(json.dumps(result, indent=1))
    if a.out:
        write_json_atomic(a.out, result)


if __name__ == "__main__":
    main()
