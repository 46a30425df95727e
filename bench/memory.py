"""Resident memory of a long training run: does it grow after warm-up?

    python -m bench.memory                  # 30 min of stage II; prints JSON, rewrites bench/README.md's section
    python -m bench.memory --minutes 3 --no-readme

Runs `python -m jaxpursuit.train stage=II curriculum.progressive=false` (stage II's scene from
scratch, default config, a stage budget far beyond the time given, so that it keeps training and
checkpointing every `train.checkpoint_every` chunks) as a child process and samples its resident
set size (VmRSS of /proc/<pid>/status) every few seconds, with the chunk the run has reached.
Warm-up ends when the replay buffer is full and the first checkpoint is written (until then a
growing RSS is pages of the buffer and orbax's first save being touched for the first time, not a
leak). Growth = (median RSS of the last minute) / (median RSS of the minute after warm-up) - 1.
The child is killed (SIGKILL) at the end.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench import report

TARGET_PCT = 5.0  # "no growth beyond a few percent"


def rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except FileNotFoundError:
        return None
    return None


def chunks_done(metrics: Path) -> tuple[int, int]:
    """(chunks, env steps) of the last complete metrics line."""
    if not metrics.exists():
        return 0, 0
    lines = metrics.read_text().splitlines()
    for line in reversed(lines):
        try:
            rec = json.loads(line)
            return rec["chunk"], rec["env_steps"]
        except (json.JSONDecodeError, KeyError):
            continue
    return 0, 0


def measure(minutes: float, interval: float, overrides: list[str]) -> dict:
    from jaxpursuit import config

    with tempfile.TemporaryDirectory(prefix="jaxpursuit-memory-") as root:
        argv = ["stage=II", "curriculum.progressive=false", "curriculum.stage_env_steps=1000000000",
                f"run.dir={root}", "run.name=memory", *overrides]
        cfg = config.load(argv)
        run_dir = Path(root) / "memory"
        log = open(Path(root) / "train.log", "w")
        child = subprocess.Popen([sys.executable, "-m", "jaxpursuit.train", *argv], stdout=log, stderr=log)
        samples = []
        t0 = time.perf_counter()
        try:
            while time.perf_counter() - t0 < minutes * 60 and child.poll() is None:
                time.sleep(interval)
                chunk, steps = chunks_done(run_dir / "metrics.jsonl")
                ckpts = run_dir / "checkpoints"
                saved = ckpts.exists() and any(p.name.isdigit() for p in ckpts.iterdir())
                mb = rss_mb(child.pid)
                if mb is not None:
                    samples.append({"t_s": round(time.perf_counter() - t0, 1), "rss_mb": round(mb, 1), "chunk": chunk,
                                    "env_steps": steps, "checkpointed": saved})
        finally:
            failed = child.poll()
            child.send_signal(signal.SIGKILL)
            child.wait()
            log.close()
        if failed is not None:
            tail = (Path(root) / "train.log").read_text()[-3000:]
            raise SystemExit(f"the training run ended early (exit {failed}):\n{tail}")
    warm = next((i for i, s in enumerate(samples)
                 if s["checkpointed"] and s["env_steps"] >= cfg.train.buffer_size), None)
    if warm is None:
        raise SystemExit("warm-up (buffer full and a checkpoint written) did not end within the time given")
    t_warm = samples[warm]["t_s"]
    after = [s["rss_mb"] for s in samples[warm:] if s["t_s"] <= t_warm + 60]
    last = [s["rss_mb"] for s in samples if s["t_s"] >= samples[-1]["t_s"] - 60]
    start, end = statistics.median(after), statistics.median(last)
    growth = 100 * (end / start - 1)
    tail = samples[warm:]  # least-squares trend after warm-up: a leak shows as a steady slope
    slope = statistics.linear_regression([s["t_s"] for s in tail], [s["rss_mb"] for s in tail]).slope * 3600
    return {
        "date": datetime.date.today().isoformat(), "machine": report.machine(), "minutes": minutes,
        "overrides": overrides, "warm_up_s": t_warm, "chunks": samples[-1]["chunk"],
        "env_steps": samples[-1]["env_steps"], "rss_after_warm_up_mb": start, "rss_end_mb": end,
        "rss_max_after_warm_up_mb": max(s["rss_mb"] for s in tail), "growth_pct": growth,
        "trend_mb_per_h": slope,
        "target_pct": TARGET_PCT, "target_met": abs(growth) <= TARGET_PCT, "samples": samples,
    }


def markdown(r: dict) -> str:
    m = r["machine"]
    return (f"Measured {r['date']} with `python -m bench.memory` on {m['cpu_count']} CPU cores ({m['backend']}, "
            f"jax {m['jax']}): {r['minutes']:g} min of `stage=II curriculum.progressive=false` (stage II from scratch) "
            "at the default config "
            f"({r['chunks']} chunks, {r['env_steps']:,} env steps, a checkpoint every 10 chunks), RSS sampled every "
            f"few seconds. Warm-up (buffer full, first checkpoint written) ended at {r['warm_up_s']:.0f} s.\n\n"
            "| RSS after warm-up (median of 1 min) | at the end (median of the last min) | max after warm-up "
            "| growth | trend after warm-up (least squares) |\n|---:|---:|---:|---:|---:|\n"
            f"| {r['rss_after_warm_up_mb']:.0f} MB | {r['rss_end_mb']:.0f} MB | "
            f"{r['rss_max_after_warm_up_mb']:.0f} MB | **{r['growth_pct']:+.1f}%** | "
            f"{r['trend_mb_per_h']:+.0f} MB/h |\n\n"
            f"Target: growth within ±{r['target_pct']:g}%: {'met' if r['target_met'] else 'not met'}. "
            "Plot: [plots/memory.png](plots/memory.png).")


def plot(r: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot([s["t_s"] / 60 for s in r["samples"]], [s["rss_mb"] for s in r["samples"]], lw=1.2)
    ax.axvline(r["warm_up_s"] / 60, color="grey", ls="--", lw=1, label="warm-up ends")
    ax.set_xlabel("minutes")
    ax.set_ylabel("resident memory (MB)")
    ax.set_ylim(bottom=0)
    ax.set_title(f"stage II training, growth after warm-up {r['growth_pct']:+.1f}%")
    ax.legend(loc="lower right")
    fig.tight_layout()
    path.parent.mkdir(exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--interval", type=float, default=5.0, help="seconds between samples")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="config overrides of the run")
    report.add_update_flag(ap)
    args = ap.parse_args(argv)
    result = measure(args.minutes, args.interval, args.set)
    out = report.home(args.update_readme, "results") / f"{result['date']}-{os.uname().nodename}-memory.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    plot(result, report.home(args.update_readme, "plots") / "memory.png")
    if args.update_readme:
        report.write_section("memory", markdown(result))
    print(json.dumps({k: v for k, v in result.items() if k != "samples"}, indent=2))
    return result


if __name__ == "__main__":
    main()
