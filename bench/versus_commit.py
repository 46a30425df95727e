"""The same training command at two commits, on this machine, alternated: is a change's `stage=...` as fast?

    python -m bench.versus_commit --base 24ee0b1                     # base against HEAD, stage I, 80k env steps
    python -m bench.versus_commit --base 24ee0b1 --head 2f00b13 --repeats 3 --args stage=II train.total_env_steps=40000

Each commit is checked out in a temporary git worktree (committed files only) and run there as a fresh
`python -m jaxpursuit.train <args>` process with this interpreter, its package imported from the worktree
(checked). The runs alternate base, head, head, base, ... so that a machine that slows down or speeds up over
the bench weighs on both alike. Per run it reads the process's wall time, the trainer's compile seconds and
the median chunk time (`time_s` of metrics.jsonl: the training work alone, without compiling or
evaluating). It prints, and writes to runs/bench/results/<date>-<host>-versus-commit.json (with
--update-readme: the committed bench/results/; or --out), each run and the ratios head / base of the
medians over the repeats: `chunk` (the same work's speed) and `process` (everything the user waits for,
the stage-end evaluations included). A ratio below 1 means head is faster.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench import report
from jaxpursuit.runs.atomic import write_json_atomic

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_ARGS = ("stage=I", "train.total_env_steps=80000")


def order(repeats: int) -> list[str]:
    """base, head, head, base, ...: each pair of repeats puts either commit first once."""
    return [name for r in range(repeats) for name in (("base", "head") if r % 2 == 0 else ("head", "base"))]


def cpu_model() -> str:
    """The CPU's model name (Linux), else the platform's processor: timings compare on one model only."""
    info = Path("/proc/cpuinfo")
    names = [ln.split(":", 1)[1].strip() for ln in info.read_text().splitlines()
             if ln.startswith("model name")] if info.exists() else []
    return names[0] if names else platform.processor()


def read_run(run_dir: Path, process_s: float) -> dict:
    summary = json.loads((run_dir / "summary.json").read_text())
    chunks = [json.loads(line)["time_s"] for line in (run_dir / "metrics.jsonl").read_text().splitlines() if line]
    return {"process_s": process_s, "wall_time_s": summary["wall_time_s"], "compile_s": summary["compile_s"],
            "chunk_s_median": statistics.median(chunks), "chunks": len(chunks),
            "env_steps": summary["env_steps"], "updates": summary["updates"],
            "compilations": summary["compilations"]}


def ratios(runs: dict[str, list[dict]]) -> dict:
    """head / base of the medians over the repeats, for the chunk time and the process's wall time."""
    def med(name: str, key: str) -> float:
        return statistics.median(r[key] for r in runs[name])

    return {"chunk": med("head", "chunk_s_median") / med("base", "chunk_s_median"),
            "process": med("head", "process_s") / med("base", "process_s")}


def in_tree(where: Path) -> dict:
    """This process's environment, the package imported from the worktree `where`."""
    return {**os.environ, "PYTHONPATH": str(where)}


def worktree(commit: str, where: Path) -> Path:
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "--quiet", str(where), commit], check=True)
    found = subprocess.run([sys.executable, "-c", "import jaxpursuit; print(jaxpursuit.__file__)"], cwd=where,
                           env=in_tree(where), capture_output=True, text=True, check=True).stdout.strip()
    if not Path(found).resolve().is_relative_to(where.resolve()):
        raise SystemExit(f"versus_commit: {commit}'s worktree imports jaxpursuit from {found}, not from {where}")
    return where


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(prog="python -m bench.versus_commit", description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", required=True, help="the commit to compare against")
    ap.add_argument("--head", default="HEAD", help="the commit measured (default: HEAD)")
    ap.add_argument("--repeats", type=int, default=2, help="runs per commit (default 2)")
    ap.add_argument("--args", nargs="*", default=list(DEFAULT_ARGS), help="the train command's key=value arguments")
    ap.add_argument("--out", type=Path, default=None, help="the JSON to write")
    report.add_update_flag(ap)
    a = ap.parse_args(argv)
    if a.repeats < 1:
        ap.error("--repeats: at least 1")
    commits = {name: subprocess.run(["git", "-C", str(ROOT), "rev-parse", c], capture_output=True, text=True,
                                    check=True).stdout.strip() for name, c in (("base", a.base), ("head", a.head))}
    runs: dict[str, list[dict]] = {"base": [], "head": []}
    with tempfile.TemporaryDirectory(prefix="versus-commit-") as tmp:
        trees = {name: worktree(c, Path(tmp) / name) for name, c in commits.items()}
        try:
            for i, name in enumerate(order(a.repeats)):
                run_name = f"{name}-{i}"
                cmd = [sys.executable, "-m", "jaxpursuit.train", *a.args, f"run.dir={tmp}/runs", f"run.name={run_name}"]
                t0 = time.perf_counter()
                done = subprocess.run(cmd, cwd=trees[name], env=in_tree(trees[name]), capture_output=True, text=True)
                process_s = time.perf_counter() - t0
                if done.returncode != 0:
                    raise SystemExit(f"versus_commit: {name} ({commits[name][:9]}) failed:\n{done.stderr[-2000:]}")
                runs[name].append(read_run(Path(tmp) / "runs" / run_name, process_s))
                print(f"{name} {commits[name][:9]}: {json.dumps(runs[name][-1])}", file=sys.stderr)
        finally:
            for where in trees.values():
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(where)], check=False)
    out = {"benchmark": "versus_commit", "date": time.strftime("%Y-%m-%d"),
           "machine": {**report.machine(), "host": platform.node(), "cpu": cpu_model()},
           "command": f"python -m bench.versus_commit --base {a.base} --head {a.head} --repeats {a.repeats} "
                      f"--args {' '.join(a.args)}",
           "commits": commits, "train_args": a.args, "order": order(a.repeats), "runs": runs, "ratio": ratios(runs)}
    path = a.out or report.home(a.update_readme, "results") / f"{out['date']}-{platform.node()}-versus-commit.json"
    write_json_atomic(path, out)
    print(json.dumps(out["ratio"]))
    return out


if __name__ == "__main__":
    main()
