"""Every benchmark in one run: `python -m bench [--quick]`.

Runs env_throughput (JAX against the NumPy reference over the num_envs / obstacles / rays grid),
sac_throughput (isolated updates against the FLOP ceiling, the fused training chunk) and, without
--quick, b_avoidance, one after another in this process, and writes what each returned to
bench/results/<date>-<host>.json (atomically). Without --quick each also rewrites its section of
bench/README.md; --quick (about two minutes on 2 cores) leaves the README alone.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

from bench import b_avoidance, env_throughput, report, sac_throughput
from jaxpursuit.train import write_json_atomic

RESULTS = Path(__file__).with_name("results")


def main(argv: list[str] | None = None) -> Path:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small grids, one repeat, bench/README.md untouched")
    args = ap.parse_args(argv)
    flags = ["--quick"] if args.quick else []
    start = time.perf_counter()
    out = {"date": time.strftime("%Y-%m-%d"), "host": platform.node(), "quick": args.quick,
           "machine": report.machine(), "benchmarks": {}}
    out["benchmarks"]["env_throughput"] = env_throughput.main(flags)
    out["benchmarks"]["sac_throughput"] = sac_throughput.main(flags)
    if not args.quick:
        out["benchmarks"]["b_avoidance"] = b_avoidance.main()
    out["wall_s"] = time.perf_counter() - start
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / f"{out['date']}-{out['host'] or 'host'}{'-quick' if args.quick else ''}.json"
    write_json_atomic(path, out)
    print(f"bench: {len(out['benchmarks'])} benchmarks in {out['wall_s']:.0f} s -> {path}")
    return path


if __name__ == "__main__":
    main()
