"""Scaling curves: how env-steps/s and updates/s grow with the problem's sizes, and where the CPU saturates.

    python -m bench.scaling            # prints JSON, writes bench/plots/scaling.png, rewrites its README section
    python -m bench.scaling --quick    # small grids, one repeat, plot to bench/plots/scaling-quick.png

Five sweeps, each around the defaults (16 obstacles, 9 rays, 256 x 256 networks, batch 256):
- env: the full env step (`bench.env_throughput`'s scan over `vmap(env.step)`) against num_envs, the
  obstacle count (1024 envs) and the lidar rays (1024 envs);
- SAC: the isolated update (`bench.sac_throughput`'s scan of `SAC.update` on a fixed batch) against
  the batch size and the hidden width;
- fused: the training chunk (env step, insert, sample, update) against num_envs at one update per
  iteration: env steps/s and updates/s.
Each point is the median of `--repeats` timed runs after a warm-up, with min and max; compile time is
measured apart. "Saturates at" is the first size past which no larger one gains 1.25x in throughput:
from there on the cores are busy and more work only waits in line.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from bench import env_throughput, report, sac_throughput
from jaxpursuit import config

FULL = {"envs": (1, 4, 16, 64, 256, 1024, 4096, 16384), "obstacles": (0, 2, 4, 8, 16, 32),
        "rays": (1, 3, 9, 17, 33), "batch": (32, 64, 128, 256, 512, 1024, 2048), "width": (32, 64, 128, 256, 512, 1024),
        "fused_envs": (1, 4, 16, 64, 256, 1024)}
QUICK = {"envs": (16, 1024), "obstacles": (0, 16), "rays": (1, 9), "batch": (64, 256), "width": (64, 256),
         "fused_envs": (16, 64)}
SWEEP_ENVS = 1024  # num_envs of the obstacle and ray sweeps


def point(x: float, samples: list[float], compile_s: float, **extra: float) -> dict:
    return {"x": x, **report.spread(samples), "compile_s": compile_s, **extra}


def saturates_at(points: list[dict], gain: float = 1.25) -> float | None:
    """The first x past which no larger size reaches `gain` times its throughput (None: still growing
    at the largest size measured, or a single point)."""
    for i, p in enumerate(points[:-1]):
        if max(q["median"] for q in points[i + 1:]) < gain * p["median"]:
            return p["x"]
    return None


def env_sweeps(grid: dict, repeats: int, work: float) -> dict:
    def sweep(cases):
        out = []
        for x, (n, k, r) in cases:
            rates, compile_s = env_throughput.jax_rates(n, k, r, repeats, work)
            out.append(point(x, rates, compile_s))
        return out

    return {"env_vs_envs": sweep([(n, (n, 16, 9)) for n in grid["envs"]]),
            "env_vs_obstacles": sweep([(k, (SWEEP_ENVS, k, 9)) for k in grid["obstacles"]]),
            "env_vs_rays": sweep([(r, (SWEEP_ENVS, 16, r)) for r in grid["rays"]])}


def update_sweeps(grid: dict, repeats: int) -> dict:
    def sweep(cases):
        out = []
        for x, overrides, batch in cases:
            t0 = time.perf_counter()
            run, flops, n, _ = sac_throughput.update_case(config.load(overrides), batch)
            compile_s = time.perf_counter() - t0
            sac_throughput.seconds(run)  # warm
            rates = [n / sac_throughput.seconds(run) for _ in range(repeats)]
            out.append(point(x, rates, compile_s, gflop_per_update=flops / 1e9))
        return out

    return {"update_vs_batch": sweep([(b, [], b) for b in grid["batch"]]),
            "update_vs_width": sweep([(w, [f"sac.hidden=[{w},{w}]"], 256) for w in grid["width"]])}


def fused_sweep(grid: dict, repeats: int, iters: int) -> dict:
    env_steps, updates = [], []
    for n in grid["fused_envs"]:
        run, info = sac_throughput.fused_case(config.load([f"train.num_envs={n}", f"train.iters_per_chunk={iters}"]))
        times = [sac_throughput.seconds(run) for _ in range(repeats)]
        env_steps.append(point(n, [info["env_steps"] / t for t in times], info["compile_s"]))
        updates.append(point(n, [info["updates"] / t for t in times], info["compile_s"]))
    return {"fused_env_steps_vs_envs": env_steps, "fused_updates_vs_envs": updates}


PANELS = [  # (key, title, x label, y label, log x)
    ("env_vs_envs", "env step vs num_envs (16 obstacles, 9 rays)", "num_envs", "env steps/s", True),
    ("env_vs_obstacles", f"env step vs obstacles ({SWEEP_ENVS} envs, 9 rays)", "obstacles", "env steps/s", False),
    ("env_vs_rays", f"env step vs lidar rays ({SWEEP_ENVS} envs, 16 obstacles)", "rays", "env steps/s", False),
    ("update_vs_batch", "SAC update vs batch size (256 x 256)", "batch size", "updates/s", True),
    ("update_vs_width", "SAC update vs hidden width (batch 256)", "width of both layers", "updates/s", True),
    ("fused_env_steps_vs_envs", "fused training chunk vs num_envs", "num_envs", "per second", True),
]


def plot(curves: dict, path: Path, title: str) -> None:
    from matplotlib.figure import Figure

    from jaxpursuit.report.figures import save

    fig = Figure(figsize=(15, 8.5), layout="constrained")
    axes = fig.subplots(2, 3).ravel()
    for ax, (key, panel_title, xlabel, ylabel, logx) in zip(axes, PANELS, strict=True):
        series = [(key, "env steps/s")] + ([("fused_updates_vs_envs", "updates/s")] if key.startswith("fused") else [])
        for name, label in series:
            pts = curves[name]
            xs = [p["x"] for p in pts]
            med = [p["median"] for p in pts]
            err = [[m - p["min"] for m, p in zip(med, pts, strict=True)],
                   [p["max"] - m for m, p in zip(med, pts, strict=True)]]
            ax.errorbar(xs, med, yerr=err, marker="o", capsize=3, label=label if len(series) > 1 else None)
            sat = saturates_at(pts) if name in ("env_vs_envs", "fused_env_steps_vs_envs") else None
            if sat is not None:
                ax.axvline(sat, color="grey", ls="--", lw=1)
                ax.annotate(f"saturates ~{sat:g}", (sat, min(med)), textcoords="offset points", xytext=(4, 4),
                            fontsize=8, color="grey")
        if logx:
            ax.set_xscale("log")
        xs = [p["x"] for p in curves[key]]
        ax.set_xticks(xs, [f"{x:g}" for x in xs], fontsize=8)  # the measured sizes, written out
        ax.set_xticks([], minor=True)
        ax.set_yscale("log")
        ax.set_title(panel_title, fontsize=10)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)
        if len(series) > 1:
            ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.set_dpi(90)
    save(fig, path)


def markdown(result: dict, plot_path: str) -> str:
    m = result["machine"]
    lines = [f"Measured {result['date']} with `python -m bench.scaling` on {m['cpu_count']} CPU cores ({m['backend']}, "
             f"jax {m['jax']}); medians of {result['repeats']} runs after a warm-up, min–max in brackets.",
             "", f"![scaling]({plot_path})", ""]
    for key, title, xlabel, ylabel, _ in PANELS:
        keys = [key] + (["fused_updates_vs_envs"] if key.startswith("fused") else [])
        names = {"fused_updates_vs_envs": "updates/s", "fused_env_steps_vs_envs": "env steps/s"}
        head = f"| {xlabel} | " + " | ".join(names.get(k, ylabel) for k in keys)
        lines += [f"**{title}**", "", head + " | compile s |", "|---:|" + "---:|" * (len(keys) + 1)]
        for i, p in enumerate(result["curves"][key]):
            vals = " | ".join(f"{q['median']:.4g} ({q['min']:.3g}–{q['max']:.3g})"
                              for q in (result["curves"][k][i] for k in keys))
            lines.append(f"| {p['x']:g} | {vals} | {p['compile_s']:.1f} |")
        lines.append("")
    def where(key: str) -> str:
        at = result["saturates_at"][key]
        return f"at {at:g} envs" if at is not None else \
            f"not within the sizes measured (still growing at {result['curves'][key][-1]['x']:g})"

    lines.append("Saturation (the first size past which no larger one gains 1.25x in throughput): the env step "
                 f"{where('env_vs_envs')}; the fused chunk's env steps/s {where('fused_env_steps_vs_envs')}, "
                 "while its updates/s fall as each iteration steps more envs.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small grids, one repeat, README untouched")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--work", type=float, default=1e6, help="env-steps per timed env run")
    ap.add_argument("--iters", type=int, default=100, help="iterations per fused chunk")
    report.add_update_flag(ap)
    args = ap.parse_args(argv)
    grid, repeats = (QUICK, 1) if args.quick else (FULL, args.repeats)
    iters = 20 if args.quick else args.iters
    start = time.perf_counter()
    curves = {**env_sweeps(grid, repeats, args.work), **update_sweeps(grid, repeats),
              **fused_sweep(grid, repeats, iters)}
    path = report.home(args.update_readme and not args.quick, "plots") / ("scaling-quick.png" if args.quick
                                                                          else "scaling.png")
    result = {"benchmark": "scaling", "date": time.strftime("%Y-%m-%d"), "machine": report.machine(),
              "repeats": repeats, "curves": curves, "plot": str(path),
              "saturates_at": {k: saturates_at(curves[k]) for k in ("env_vs_envs", "fused_env_steps_vs_envs")}}
    plot(curves, path, f"jaxpursuit scaling on {result['machine']['cpu_count']} CPU cores "
                       f"({result['machine']['backend']}, jax {result['machine']['jax']}), {result['date']}")
    result["wall_s"] = time.perf_counter() - start
    print(json.dumps(result, indent=1))
    if args.update_readme and not args.quick:
        report.write_section("scaling", markdown(result, "plots/scaling.png"))
    return result


if __name__ == "__main__":
    main()
