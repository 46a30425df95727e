"""What the safety filter costs in training: the fused training chunk with it off, on for A, and on for both.

    python -m bench.shield_cost [--quick] [--repeats N] [--out FILE]

One compiled program (the default config's chunk: env steps, replay and SAC updates, in stage VI's game,
B the self-play policy), three values of `EnvParams.shield` / `shield_b` (`jaxpursuit.env.shield`), timed
side by side in alternating runs so that a load on a shared machine falls on all alike. Each figure is the
median over `--repeats` timed chunks; `ratio` is each setting's env steps/s over the filter off's (the
target: at least 1/1.1, at most 10% slower); `intervention_rate` the share of A's and of B's steps whose
control the filter replaced; `compilations` is XLA's count of the chunk's compilations over all three
(one). The timed chunks start from fresh networks and a buffer that one chunk filled: a barely trained
policy's actions, which the filter replaces more often than a trained policy's.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import jax
import jax.numpy as jnp

from jaxpursuit import config
from jaxpursuit.experiment.compile_counter import CompileCounter, named
from jaxpursuit.experiment.setup import Setup
from jaxpursuit.runs.atomic import write_json_atomic

SETTINGS = {"off": (0.0, 0.0), "A": (1.0, 0.0), "A and B": (1.0, 1.0)}
TARGET = 1.0 / 1.1


def measure(repeats: int) -> dict:
    """The three settings' env steps/s over `repeats` alternating timed chunks each."""
    cfg = config.load(["stage=all"])
    setup = Setup.create(cfg)
    t = setup.train
    programs = setup.programs()
    chunk = jax.jit(named(programs.chunk, "shield_cost_chunk"))
    stage = setup.stages[-1]
    hyper, upi = stage.hyper, jnp.int32(t.updates_per_iter)
    times = {s: [] for s in SETTINGS}
    replaced = {s: [] for s in SETTINGS}
    with CompileCounter(("shield_cost_chunk",)) as counter:
        runner = jax.jit(programs.init)(setup.keys(), stage.env_params)
        runner, _ = chunk(runner, stage.env_params, stage.league, hyper, upi)  # compile; fill the buffer
        params = {s: stage.env_params.replace(shield=jnp.float32(a), shield_b=jnp.float32(b))
                  for s, (a, b) in SETTINGS.items()}
        for setting in SETTINGS:  # warm each setting once
            jax.block_until_ready(chunk(runner, params[setting], stage.league, hyper, upi)[1])
        for _ in range(repeats):
            for setting in SETTINGS:
                t0 = time.perf_counter()
                _, m = chunk(runner, params[setting], stage.league, hyper, upi)
                jax.block_until_ready(m)
                times[setting].append(time.perf_counter() - t0)
                replaced[setting].append([float(jnp.sum(m["interventions_A"])), float(jnp.sum(m["interventions_B"]))])
    steps = t.num_envs * t.iters_per_chunk
    rate = {s: steps / statistics.median(v) for s, v in times.items()}
    ratio = {s: rate[s] / rate["off"] for s in rate}
    out = {"benchmark": "shield_cost", "device": jax.devices()[0].device_kind, "repeats": repeats,
           "num_envs": t.num_envs, "steps_per_chunk": steps,
           "updates_per_chunk": t.iters_per_chunk * t.updates_per_iter,
           "shield_horizon": setup.train_env.shield_horizon, "env_steps_per_s": rate, "ratio": ratio,
           # the share of A's and of B's env steps whose control the filter replaced, over the timed chunks
           "intervention_rate": {s: [sum(r[i] for r in v) / (steps * len(v)) for i in (0, 1)]
                                 for s, v in replaced.items()},
           "target": TARGET, "target_met": ratio["A"] >= TARGET, "compilations": counter.counts["shield_cost_chunk"],
           "seconds": times}
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7, help="timed chunks per setting")
    ap.add_argument("--quick", action="store_true", help="3 timed chunks per setting")
    ap.add_argument("--out", help="also write the JSON here")
    args = ap.parse_args(argv)
    out = measure(3 if args.quick else args.repeats)
    print(json.dumps(out, indent=1, default=float))
    if args.out:
        write_json_atomic(args.out, out)
    return out


if __name__ == "__main__":
    main()
