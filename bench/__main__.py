"""Every benchmark in one run: `python -m bench [--quick]`.

Runs env_throughput (JAX against the NumPy reference over the num_envs / obstacles / rays grid),
sac_throughput (isolated updates against the FLOP ceiling, the fused training chunk), seeds (K seeds in
one program against K sequential runs), scaling (the curves and their plot), peers (our SAC against
rejax's, sbx's and Stable-Baselines3's where the `bench` extra is installed) and, without --quick,
b_avoidance, one after another in this process. Writes what each returned to
runs/bench/results/<date>-<host>.json (atomically); `--update-readme` (without --quick) writes it to the
committed bench/results/ instead, with each benchmark's section of bench/README.md and the summary table
of this entry at its top. --quick takes a few minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

from bench import b_avoidance, env_throughput, peers, report, sac_throughput, scaling, seeds
from jaxpursuit.runs.atomic import write_json_atomic


def _row(figure: str, value: float | None, target: str, met: bool | None, fmt: str = ".2f") -> str:
    shown = "—" if value is None else format(value, fmt)
    verdict = "" if met is None else ("met" if met else "**not met**")
    return f"| {figure} | {shown} | {target} | {verdict} |"


def summary_markdown(out: dict, path: Path) -> str:
    """The entry's headline figures against the issues' targets, one row each."""
    b, m = out["benchmarks"], out["machine"]
    rows = ["| figure | value | target | |", "|---|---:|---:|---|"]
    env = [r for r in b["env_throughput"]["results"] if r["num_envs"] == 4096]
    if env:
        worst = min(env, key=lambda r: r["speedup"])
        rows.append(_row(f"env step, JAX / NumPy at 4096 envs (lowest of {len(env)} obstacle/ray settings: "
                         f"{worst['n_obstacles']} obstacles, {worst['n_rays']} rays)", worst["speedup"], "≥ 5",
                         worst["speedup"] >= 5, ".1f"))
    sac = b["sac_throughput"]
    for batch, ratio in sac["flop_ratio"].items():
        rows.append(_row(f"isolated SAC update, FLOP rate / matmul, batch {batch}", ratio, "≥ 0.75", ratio >= 0.75))
    rows.append(_row("fused training chunk / isolated update (updates/s)", sac["fused_over_isolated"], "≥ 0.9",
                     sac["fused_over_isolated"] >= 0.9))
    compile_s = sac["fused"]["compile_s"]
    rows.append(_row("fused chunk compile (s)", compile_s, "< 15", compile_s < 15, ".1f"))
    s = b["seeds"]
    rows.append(_row(f"{s['seeds']} seeds in one program / {s['seeds']} sequential runs (throughput)",
                     s["ratio"]["median"], f"≥ {s['target']}", s["target_met"]))
    for lib, r in b["peers"]["libraries"].items():
        if lib == "ours":
            rows.append(_row("our SAC, updates/s (1 env, replay ratio 1, batch 256, 256 x 256)",
                             r["updates_per_s"]["median"], "", None, ".1f"))
        elif "skipped" in r:
            rows.append(_row(f"ours / {lib}, updates/s", None, "not installed: `pip install -e '.[bench]'`", None))
        else:
            t = peers.TARGETS.get(lib)
            rows.append(_row(f"ours / {lib}, updates/s", r["ours_over"]["median"], "" if t is None else f"≥ {t}",
                             b["peers"]["targets_met"].get(lib)))
    sat = b["scaling"]["saturates_at"]
    rows.append(_row("env step saturates the CPU at (num_envs)", sat["env_vs_envs"], "", None, "g"))
    fused_sat = sat["fused_env_steps_vs_envs"]
    rows.append(_row("fused chunk saturates the CPU at (num_envs)" if fused_sat is not None else
                     "fused chunk: env steps/s still growing at the largest num_envs measured",
                     fused_sat if fused_sat is not None else b["scaling"]["curves"]["fused_env_steps_vs_envs"][-1]["x"],
                     "", None, "g"))
    head = (f"`python -m bench` on {out['date']}, host {out['host']}: {m['cpu_count']} CPU cores, {m['backend']}, "
            f"jax {m['jax']}; {out['wall_s'] / 60:.0f} min; every figure below comes from this one run, "
            f"stored in `bench/results/{path.name}`. Sections further down give each benchmark's tables.")
    return "\n".join([head, "", *rows])


def main(argv: list[str] | None = None) -> Path:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small grids, few repeats, bench/README.md untouched")
    report.add_update_flag(ap)
    args = ap.parse_args(argv)
    update = args.update_readme and not args.quick
    flags = [*(["--quick"] if args.quick else []), *([report.UPDATE] if update else [])]
    start = time.perf_counter()
    out = {"date": time.strftime("%Y-%m-%d"), "host": platform.node(), "quick": args.quick,
           "machine": report.machine(), "benchmarks": {}}
    for name, module in (("env_throughput", env_throughput), ("sac_throughput", sac_throughput), ("seeds", seeds),
                         ("scaling", scaling), ("peers", peers)):
        out["benchmarks"][name] = module.main(flags)
    if not args.quick:
        out["benchmarks"]["b_avoidance"] = b_avoidance.main()
    out["wall_s"] = time.perf_counter() - start
    name = f"{out['date']}-{out['host'] or 'host'}{'-quick' if args.quick else ''}.json"
    path = report.home(update, "results") / name
    write_json_atomic(path, out)
    if update:
        report.write_section("summary", summary_markdown(out, path))
    print(f"bench: {len(out['benchmarks'])} benchmarks in {out['wall_s']:.0f} s -> {path}")
    return path


if __name__ == "__main__":
    main()
