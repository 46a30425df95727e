"""Our SAC side by side with peers' SACs on the same task and settings, in one process.

    pip install -e ".[bench]"              # rejax, gymnax, sbx-rl (sbx brings Stable-Baselines3 and torch)
    python -m bench.peers                  # prints JSON, rewrites bench/README.md's peers section
    python -m bench.peers --quick          # fewer steps and rounds, README untouched

The task is stage I of the curriculum (configs/curriculum.yaml) on our env, for every library:
- ours: the fused `train_chunk` (env step, replay insert, sample, SAC update in one `lax.scan`);
- rejax's SAC (pure JAX, its own fused `train`) on our env as a gymnax `Environment`
  (`jaxpursuit.wrappers.gymnax`, registered as "Pursuit-v0"), with no adapter;
- sbx's SAC (JAX updates, SB3's Python loop) and, when installed, Stable-Baselines3's SAC (PyTorch),
  on our env through `PursuitGymEnv`, the Gymnasium wrapper.
Same settings for all: one env, one gradient step per env step (replay ratio 1), batch 256, actor and
critics 256 x 256, learning from the warm-up on. Each library is built and compiled once, warmed past
its learning start, and then timed for `--steps` env steps (= updates) per round; the rounds
interleave the libraries so that a slow spell of the shared machine hits all alike, and each ratio
is taken within a round. Reported: medians over rounds, with min and max, and compile/warm-up apart.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable
from importlib import metadata
from typing import Any

import jax
import jax.numpy as jnp

from bench import report, sac_throughput
from jaxpursuit import config
from jaxpursuit.experiment.setup import Setup

SETTINGS = ["stage=I", "train.num_envs=1", "train.updates_per_iter=1", "sac.batch_size=256",
            "sac.hidden=[256,256]", "train.learning_starts=0"]
TARGETS = {"rejax": 1.25, "sbx": 1.2}  # ours / peer, gradient updates per second


def run_config(steps: int) -> config.Config:
    return config.load([*SETTINGS, f"train.iters_per_chunk={steps}"])


def ours(cfg: config.Config) -> tuple[Callable[[], int], float]:
    """(run one timed round -> updates, compile seconds): our fused chunk of `iters_per_chunk` steps,
    warmed past a batch (`sac_throughput.fused_case`)."""
    run, info = sac_throughput.fused_case(cfg)
    return (lambda: int(run()["updates"][0])), info["compile_s"]


def rejax_case(cfg: config.Config, steps: int, fill: int = 256) -> tuple[Callable[[], int], float]:
    """rejax's SAC on our env: `fill` random steps, then `steps` steps with one update each."""
    from rejax import SAC

    from jaxpursuit.wrappers import gymnax as pursuit_gymnax

    env, params = pursuit_gymnax.make(stage="I")
    algo = SAC.create(env=env, env_params=params, num_envs=1, num_epochs=1,
                      batch_size=256, fill_buffer=fill, buffer_size=cfg.train.buffer_size,
                      hidden_layer_sizes=(256, 256), learning_rate=cfg.sac.lr, gamma=cfg.sac.gamma,
                      total_timesteps=fill + steps, eval_freq=fill + steps, skip_initial_evaluation=True)
    algo = algo.replace(eval_callback=lambda algo, ts, rng: jnp.zeros(()))  # no evaluation episodes
    t0 = time.perf_counter()
    train = jax.jit(algo.train).lower(jax.random.key(0)).compile()
    compile_s = time.perf_counter() - t0
    seed = [0]

    def run() -> int:
        seed[0] += 1
        ts, _ = train(jax.random.key(seed[0]))
        jax.block_until_ready(ts)
        return steps  # global_step > fill on each of the last `steps` iterations

    run()
    return run, compile_s


def sb3_case(lib: str, cfg: config.Config, steps: int, learning_starts: int = 256) -> tuple[Callable[[], int], float]:
    """sbx's or Stable-Baselines3's SAC on `PursuitGymEnv`: SB3's loop, one update per env step."""
    if lib == "sbx":
        from sbx import SAC
    else:
        import torch
        from stable_baselines3 import SAC

        torch.set_num_threads(os.cpu_count() or 1)  # as many threads as JAX uses
    from jaxpursuit.wrappers import PursuitGymEnv

    s = Setup.create(cfg)
    model = SAC("MlpPolicy", PursuitGymEnv(s.env, s.stages[0].env_params), learning_starts=learning_starts,
                batch_size=256, train_freq=1, gradient_steps=1, buffer_size=cfg.train.buffer_size,
                learning_rate=cfg.sac.lr, gamma=cfg.sac.gamma, seed=0, verbose=0, device="cpu",
                policy_kwargs={"net_arch": [256, 256]})
    t0 = time.perf_counter()
    model.learn(total_timesteps=learning_starts + 50)  # fills past learning_starts, compiles the update
    warm_s = time.perf_counter() - t0

    def run() -> int:
        model.learn(total_timesteps=steps, reset_num_timesteps=False)
        return steps

    return run, warm_s


def available(lib: str) -> bool:
    import importlib.util

    names = {"rejax": ["rejax", "gymnax"], "sbx": ["sbx", "gymnasium"],
             "sb3": ["stable_baselines3", "torch", "gymnasium"]}
    return all(importlib.util.find_spec(n) is not None for n in names[lib])


def markdown(result: dict) -> str:
    m = result["machine"]
    head = (f"Measured {result['date']} with `python -m bench.peers` on {m['cpu_count']} CPU cores ({m['backend']}, "
            f"jax {m['jax']}; {', '.join(f'{k} {v}' for k, v in result['versions'].items())}); stage I on our env, "
            f"1 env, 1 update per env step, batch 256, 256 x 256 networks; {result['steps']} env steps per round, "
            f"medians of {result['rounds']} interleaved rounds (min–max).")
    rows = ["| library | updates/s | ours / library | target | compile or warm-up s |", "|---|---:|---:|---:|---:|"]
    for lib, r in result["libraries"].items():
        if "skipped" in r:
            rows.append(f"| {lib} | not installed | | | |")
            continue
        u, ratio = r["updates_per_s"], r.get("ours_over")
        ratio_s = "" if ratio is None else f"{ratio['median']:.2f} ({ratio['min']:.2f}–{ratio['max']:.2f})"
        target = TARGETS.get(lib)
        target_s = "" if target is None else f"≥ {target} ({'met' if result['targets_met'][lib] else 'not met'})"
        rows.append(f"| {lib} | {u['median']:.1f} ({u['min']:.1f}–{u['max']:.1f}) | {ratio_s} | {target_s} | "
                    f"{r['compile_s']:.1f} |")
    return "\n".join([head, "", *rows])


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="300 steps, 1 round, README untouched")
    ap.add_argument("--steps", type=int, default=1000, help="env steps (= updates) per timed round")
    ap.add_argument("--rounds", type=int, default=3)
    report.add_update_flag(ap)
    args = ap.parse_args(argv)
    steps, rounds = (300, 1) if args.quick else (args.steps, args.rounds)
    cfg = run_config(steps)
    cases: dict[str, tuple[Callable[[], int], float]] = {"ours": ours(cfg)}
    builders = {"rejax": lambda: rejax_case(cfg, steps), "sbx": lambda: sb3_case("sbx", cfg, steps),
                "sb3": lambda: sb3_case("sb3", cfg, steps)}
    libraries: dict[str, dict] = {}
    for lib, build in builders.items():
        if available(lib):
            cases[lib] = build()
        else:
            libraries[lib] = {"skipped": "not installed (pip install -e '.[bench]')"}
    samples: dict[str, list[float]] = {lib: [] for lib in cases}
    for _ in range(rounds):
        for lib, (run, _) in cases.items():
            t0 = time.perf_counter()
            n = run()
            samples[lib].append(n / (time.perf_counter() - t0))
    for lib in cases:
        r: dict[str, Any] = {"updates_per_s": report.spread(samples[lib]), "compile_s": cases[lib][1]}
        if lib != "ours":
            r["ours_over"] = report.spread([a / b for a, b in zip(samples["ours"], samples[lib], strict=True)])
        libraries[lib] = r
    versions = {}
    for name in ("rejax", "gymnax", "sbx-rl", "stable_baselines3", "torch"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:  # a peer not installed has no version to report
            pass
    result = {"benchmark": "peers", "date": time.strftime("%Y-%m-%d"), "machine": report.machine(),
              "versions": versions, "steps": steps, "rounds": rounds, "settings": SETTINGS,
              "libraries": {k: libraries[k] for k in ("ours", "rejax", "sbx", "sb3") if k in libraries},
              "targets": TARGETS}
    result["targets_met"] = {lib: libraries[lib]["ours_over"]["median"] >= t
                             for lib, t in TARGETS.items() if "ours_over" in libraries.get(lib, {})}
    print(json.dumps(result, indent=1))
    if args.update_readme and not args.quick:
        report.write_section("peers", markdown(result))
    return result


if __name__ == "__main__":
    main()
