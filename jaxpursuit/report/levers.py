"""Levers against A's crashes, screened over seeds on one stage's validation episodes and reported on its
test episodes.

    python -m jaxpursuit.train stage=I..IV seeds=3 <the lever's overrides> run.name=<name>   # once per lever
    python -m jaxpursuit.report levers OUT.json STAGE NAME=RUN_DIR[,RUN_DIR...] ...

The first lever named is the baseline. For each lever, its runs' seeds (a `seeds=K` run counts as K) give
STAGE's records from each run's summary.json, validation and test alike; each of `FIGURES` is given as
its mean, 95% interval (the stratified bootstrap) and per-seed values (`intervals.summary`). `selected`
is the lever with the fewest mean validation collisions of A among those whose mean validation P1 is at
most `P1_SLACK` below the baseline's: the one choice the screen makes, on validation episodes alone. The
test figures only report.
"""

from __future__ import annotations

import json
from pathlib import Path

from jaxpursuit.metrics import figure
from jaxpursuit.report import intervals, seed_summary, tables
from jaxpursuit.runs.atomic import write_json_atomic

FIGURES = ("A.collision_rate", "A.episode_ratio", "A.win_rate", "B.collision_rate")
SELECT_BY, KEEP = "A.collision_rate", "A.episode_ratio"
P1_SLACK = 0.02  # how far below the baseline's mean validation P1 a lever's may fall and still be chosen


def stage_records(runs: list[Path], stage: str) -> list[dict]:
    """STAGE's entry (its `eval` and `validation` records) for each seed of `runs`."""
    out = []
    for run in runs:
        summary = json.loads((run / "summary.json").read_text())
        for one in seed_summary.per_seed_summaries(summary):
            entry = next((s for s in one["stages"] if s["name"] == stage), None)
            if entry is None or "validation" not in entry:
                raise ValueError(f"levers: {run} has no stage {stage} with a validation record")
            out.append(entry)
    return out


def lever(runs: list[Path], stage: str) -> dict:
    entries = stage_records(runs, stage)
    if len(entries) < 2:
        raise ValueError(f"levers: an interval needs at least 2 seeds, got {len(entries)} in {[str(r) for r in runs]}")
    return {"runs": [str(r) for r in runs], "seeds": len(entries),
            **{split: {f: intervals.summary([figure(e[split], f) for e in entries]) for f in FIGURES}
               for split in ("validation", "eval")}}


def collect(out: Path, stage: str, levers: dict[str, list[Path]]) -> dict:
    """The screen's record (see the module's docstring), written to `out`."""
    result = {"command": "python -m jaxpursuit.report levers " + " ".join(
                  [str(out), stage] + [f"{k}={','.join(map(str, v))}" for k, v in levers.items()]),
              "stage": stage, "baseline": next(iter(levers)),
              "rule": f"fewest mean validation {SELECT_BY} among levers whose mean validation {KEEP} is at most "
                      f"{P1_SLACK:g} below the baseline's",
              "levers": {name: lever(runs, stage) for name, runs in levers.items()}}
    floor = result["levers"][result["baseline"]]["validation"][KEEP]["mean"] - P1_SLACK
    kept = {n: v for n, v in result["levers"].items() if v["validation"][KEEP]["mean"] >= floor}
    result["selected"] = min(kept, key=lambda n: kept[n]["validation"][SELECT_BY]["mean"])
    write_json_atomic(out, result)
    return result


def markdown(result: dict) -> str:
    """The screen as a table: per lever the validation figures that select, then the test ones, each the
    mean [interval] with the worst seed of A's collisions; the selected lever in bold."""
    lines = ["| lever | seeds | validation: A collisions (worst seed) | validation P1 "
             "| test: A collisions (worst seed) | test P1 | test win | test B collisions |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name, v in result["levers"].items():
        val, test = v["validation"], v["eval"]

        def crashes(s):
            return f"{tables.share(s)} ({s['max']:.0%})"

        shown = f"**{name}**" if name == result["selected"] else name
        lines.append(f"| {shown} | {v['seeds']} | {crashes(val[SELECT_BY])} | {tables.share(val[KEEP])} | "
                     f"{crashes(test[SELECT_BY])} | {tables.share(test[KEEP])} | {tables.share(test['A.win_rate'])} | "
                     f"{tables.share(test['B.collision_rate'])} |")
    return "\n".join(lines)
