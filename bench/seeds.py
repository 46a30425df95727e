"""K seeds in one jitted program (vmap over a seed axis, `seeds=K`) against K sequential one-seed runs.

    python -m bench.seeds              # K = 8; prints JSON, rewrites bench/README.md's seeds section
    python -m bench.seeds --quick      # K = 4, shorter chunks, README untouched

Both sides run the default config's fused `train_chunk` (16 envs, one update per iteration, batch 256),
learning from the first iteration as after warm-up. A round times one chunk of the K-seed program and
K chunks of the one-seed program one after another (what K separate runs would do on this machine),
the same env steps and updates on both sides; the ratio sequential time / vmapped time is taken
within a round. Target on a 2-core CPU: >= 1.1 at K = 8 (8 on a GPU, where the seeds fill the card).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from bench import report
from bench.sac_throughput import fused_case, seconds
from jaxpursuit import config

TARGET = 1.1


def markdown(result: dict) -> str:
    m, k = result["machine"], result["seeds"]
    ratio = result["ratio"]
    return (f"Measured {result['date']} with `python -m bench.seeds` on {m['cpu_count']} CPU cores ({m['backend']}, "
            f"jax {m['jax']}); default config (16 envs, 1 update per iteration, batch 256), "
            f"{result['iters_per_chunk']} iterations per chunk, medians of {result['rounds']} rounds (min–max).\n\n"
            "| program | env steps/s | updates/s | compile s |\n|---|---:|---:|---:|\n"
            f"| {k} seeds in one program (vmap) | {result['vmapped']['env_steps_per_s']:.4g} | "
            f"{result['vmapped']['updates_per_s']:.1f} | {result['vmapped']['compile_s']:.1f} |\n"
            f"| {k} sequential one-seed runs | {result['sequential']['env_steps_per_s']:.4g} | "
            f"{result['sequential']['updates_per_s']:.1f} | {result['sequential']['compile_s']:.1f} |\n\n"
            f"vmapped / sequential throughput: **{ratio['median']:.2f}** ({ratio['min']:.2f}–{ratio['max']:.2f}); "
            f"target ≥ {TARGET}: {'met' if result['target_met'] else 'not met'}.")


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="K = 4, 50-iteration chunks, 2 rounds, README untouched")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--iters", type=int, default=100, help="iterations per chunk")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                    help="config overrides for both sides, e.g. sac.hidden=[64,64] sac.batch_size=64")
    report.add_update_flag(ap)
    args = ap.parse_args(argv)
    k, iters, rounds = (4, 50, 2) if args.quick else (args.seeds, args.iters, args.rounds)
    one_run, one = fused_case(config.load([f"train.iters_per_chunk={iters}", *args.set]))
    k_run, many = fused_case(config.load([f"train.iters_per_chunk={iters}", f"seeds={k}", *args.set]))
    seq, vm = [], []
    for _ in range(rounds):
        vm.append(seconds(k_run))
        seq.append(sum(seconds(one_run) for _ in range(k)))
    ratios = [s / v for s, v in zip(seq, vm, strict=True)]
    env_steps, updates = k * one["env_steps"], k * one["updates"]

    def side(times: list[float], info: dict) -> dict:
        t = statistics.median(times)
        return {"seconds": t, "env_steps_per_s": env_steps / t, "updates_per_s": updates / t,
                "compile_s": info["compile_s"]}

    result = {"benchmark": "seeds", "date": time.strftime("%Y-%m-%d"), "machine": report.machine(), "seeds": k,
              "iters_per_chunk": iters, "rounds": rounds, "num_envs": one["num_envs"], "overrides": args.set,
              "vmapped": side(vm, many), "sequential": side(seq, one),
              "ratio": report.spread(ratios),
              "target": TARGET}
    result["target_met"] = result["ratio"]["median"] >= TARGET
    print(json.dumps(result, indent=1))
    if args.update_readme and not (args.quick or args.set):  # the README's table is of the default config
        report.write_section("seeds", markdown(result))
    return result


if __name__ == "__main__":
    main()
