"""What the test suite spends its time on: CPU seconds, XLA compilation and subprocesses, test by test.

    pytest -p bench.suite_cost --suite-cost=cost.jsonl      # the suite as usual, one JSON line per test
    python -m bench.suite_cost cost.jsonl [--top 25]        # totals, per file and the costliest tests, as JSON

On a loaded 2-core machine a test's wall time says more about its neighbours than about itself, so each
line holds the test's own CPU time (its process's, and its finished subprocesses' apart) and, from
`jax.monitoring`'s events in its process, the seconds XLA spent tracing, lowering and compiling and its
persistent-cache hits and misses. With xdist every worker appends its own lines to the one file.
"""

from __future__ import annotations

import argparse
import collections
import json
import resource
import time
from pathlib import Path

import pytest

# jax.monitoring's duration events (by their last path part) and counted events that a line reports
DURATIONS = ("jaxpr_trace_duration", "jaxpr_to_mlir_module_duration", "backend_compile_duration")
COUNTS = ("cache_hits", "cache_misses")
KEY = pytest.StashKey[tuple]()


class Recorder:
    """Adds up jax.monitoring's events in this process; `line` gives one test's share of them."""

    def __init__(self) -> None:
        self.seconds: collections.Counter = collections.Counter()
        self.counts: collections.Counter = collections.Counter()

    def on_duration(self, event: str, duration: float, **_: object) -> None:
        name = event.rsplit("/", 1)[-1]
        if name in DURATIONS:
            self.seconds[name] += duration

    def on_event(self, event: str, **_: object) -> None:
        name = event.rsplit("/", 1)[-1]
        if name in COUNTS:
            self.counts[name] += 1

    def snapshot(self) -> dict:
        own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return {"time": time.perf_counter(), "cpu_self": own.ru_utime + own.ru_stime,
                "cpu_children": children.ru_utime + children.ru_stime,
                **{k: self.seconds[k] for k in DURATIONS}, **{k: self.counts[k] for k in COUNTS}}


def pytest_addoption(parser) -> None:
    parser.addoption("--suite-cost", metavar="FILE", help="append one JSON line per test: its CPU seconds "
                     "and XLA compile time (bench.suite_cost)")


def pytest_configure(config) -> None:
    path = config.getoption("--suite-cost")
    if path:
        import jax

        recorder = Recorder()
        jax.monitoring.register_event_duration_secs_listener(recorder.on_duration)
        jax.monitoring.register_event_listener(recorder.on_event)
        config.stash[KEY] = (recorder, Path(path).resolve())


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """Around each test's setup, call and teardown."""
    if KEY not in item.config.stash:
        yield
        return
    recorder, path = item.config.stash[KEY]
    before = recorder.snapshot()
    yield
    after = recorder.snapshot()
    line = {"test": item.nodeid, "wall_s": after["time"] - before["time"],
            **{k: after[k] - before[k] for k in after if k != "time"}}
    with open(path, "a") as f:  # one short write per line: the workers' lines do not interleave
        f.write(json.dumps(line) + "\n")



def summarise(lines: list[dict], top: int = 25) -> dict:
    """Totals over the tests, the same per test file (costliest first) and the `top` costliest tests, where
    a test's cost is its CPU seconds with its subprocesses'."""
    fields = ("wall_s", "cpu_self", "cpu_children", *DURATIONS, *COUNTS)

    def cost(r: dict) -> float:
        return r["cpu_self"] + r["cpu_children"]

    def total(rows: list[dict]) -> dict:
        out = {k: sum(r.get(k, 0) for r in rows) for k in fields}
        return {"tests": len(rows), "cpu_s": out["cpu_self"] + out["cpu_children"], **out}

    files = collections.defaultdict(list)
    for r in lines:
        files[r["test"].split("::")[0]].append(r)
    per_file = sorted(({"file": f, **total(rows)} for f, rows in files.items()), key=lambda x: -x["cpu_s"])
    tests = sorted(lines, key=lambda r: -cost(r))[:top]
    return {"total": total(lines), "files": per_file,
            "tests": [{"test": r["test"], "cpu_s": cost(r), **{k: r.get(k, 0) for k in fields}} for r in tests]}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(prog="python -m bench.suite_cost", description=__doc__.split("\n\n")[0])
    parser.add_argument("file", type=Path, help="the lines that `pytest -p bench.suite_cost --suite-cost=FILE` wrote")
    parser.add_argument("--top", type=int, default=25, help="how many of the costliest tests to list")
    args = parser.parse_args(argv)
    if not args.file.exists():
        raise SystemExit(f"bench.suite_cost: {args.file} does not exist; run pytest -p bench.suite_cost "
                         f"--suite-cost={args.file} first")
    result = summarise([json.loads(s) for s in args.file.read_text().splitlines() if s.strip()], args.top)
    print(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
