"""Print a run's per-stage evaluation against the paper's Tables 2-4 as a markdown table.

    python -m jaxpursuit.report table docs/results/stageall-seed0.json
    python -m jaxpursuit.report table docs/results/<run>/results.json   # a several-seed run: "mean ± sd"
    python -m jaxpursuit.report table docs/results/<run>/summary.json   # wall time, steps, XLA's compilations
    python -m jaxpursuit.report table docs/results/<run>/summary.json table4   # the paper's Table 4 comparison

Over several seeds (`python -m jaxpursuit.report seeds`) each cell is the mean with its 95% interval,
"mean [low, high]", each target names its worst seed, and a verdict follows the rule of
`jaxpursuit.report.intervals` (the mean on the target's side, the worst seed within its margin).

The input is a run's `results.json` (a list of stage records) or a policy directory's `policy.json`
(`{"stages": [...]}`); the paper's figures and the targets come from docs/results/targets.json, and B's
kind per stage from the run's config.yaml beside the file (else configs/curriculum.yaml). The
table starts with its `<!-- results: ... -->` line, so that tests/test_docs.py checks every number
and every verdict in it against those two files. Paste it where it belongs; nothing is rewritten.
Paths in that line are relative to the working directory: run it from the repository's root.
"""

from __future__ import annotations

import json
from pathlib import Path

from jaxpursuit.config import CONFIG_DIR
from jaxpursuit.report import intervals, tables


def root() -> Path:
    """Where the result lines' paths start: the working directory when the table is made (the commands
    run from the repository's root), not when this module was imported."""
    return Path.cwd()


def targets_file() -> Path:
    """The paper's figures and the targets (docs/results/targets.json)."""
    return root() / "docs" / "results" / "targets.json"


def pct(x: float) -> str:
    """A fraction as the tables show it: one decimal, none when it is .0 (96.4%, 100%, 4%)."""
    text = f"{x:.1%}"
    return text.replace(".0%", "%")


def cell(rec: dict, car: str | None, key: str) -> str:
    """A figure of the record (car None: of the episode, e.g. standoff_rate); "–" for a record made before it."""
    where = rec if car is None else rec[car]
    if key not in where:
        return "–"
    text = pct(where[key])
    ci = rec.get("interval", {})
    ci = ci if car is None else ci.get(car, {})
    if key in ci:  # several seeds: the mean and its interval
        return f"{text} [{pct(ci[key][0])}, {pct(ci[key][1])}]"
    spread = rec.get("spread", {})
    spread = spread if car is None else spread.get(car, {})
    return f"{text} ± {pct(spread[key])}" if key in spread else text


def field(record: dict, path: str) -> float:
    for part in path.split("."):
        record = record[part]
    return record


def seed_values(stage: dict, path: str) -> list[float] | None:
    """The per-seed values of the figure at `path` ("eval.A.episode_ratio") of a several-seed stage
    record (its record's "per_seed"), else None."""
    head, _, rest = path.partition(".")
    per_seed = stage.get(head, {}).get("per_seed") if isinstance(stage.get(head), dict) else None
    return None if per_seed is None else [field(r, rest) for r in per_seed]


def met(target: dict, stage: dict, by_name: dict) -> bool:
    """One target of a stage record: over several seeds by the rule of `intervals`, else by its value."""
    value, seeds = field(stage, target["field"]), seed_values(stage, target["field"])
    if ("min" in target or "max" in target) and seeds is not None:
        return intervals.met(seeds, target)
    if "min" in target:
        return value >= target["min"]
    if "max" in target:
        return value <= target["max"]
    return value > field(by_name[target["above_stage"]], target["field"])


def target_text(target: dict, stage: dict | None = None) -> str:
    """A target as the tables show it; of a several-seed stage record, with its worst seed."""
    name = {"A.episode_ratio": "P1", "A.time_ratio": "p1", "A.collision_rate": "A collisions",
            "standoff_rate": "standoffs", "A.win_rate": "A win"}
    what = name[target["field"].removeprefix("eval.")]
    seeds = None if stage is None else seed_values(stage, target["field"])
    worst = "" if seeds is None or "above_stage" in target else f" (worst seed {pct(intervals.worst(seeds, target))})"
    if "min" in target:
        return f"{what} ≥ {pct(target['min'])}{worst}"
    if "max" in target:
        return f"{what} ≤ {pct(target['max'])}{worst}"
    return f"{what} above {target['above_stage']}"


def b_kind(stage: dict, previous: str | None) -> str:
    if stage.get("league"):
        return f"league (A after {previous}, A's snapshots, random, controllers)"
    kinds = [k for k, w in zip(("straight", "circle", "random", "policy"), stage["b_mix"], strict=True) if w > 0]
    return f"A after {previous}" if kinds == ["policy"] else " / ".join(kinds)


def table(results: Path) -> str:
    data = json.loads(results.read_text())
    stages = data["stages"] if isinstance(data, dict) else data
    by_name = {s["name"]: s for s in stages}
    paper = {s["name"]: s for s in json.loads(targets_file().read_text())["stages"]}
    import yaml  # PyYAML, which OmegaConf and mkdocs depend on

    saved = results.parent / "config.yaml"  # the run's own curriculum where its config is committed beside it
    curriculum = (yaml.safe_load(saved.read_text())["curriculum"]["stages"] if saved.exists() else
                  yaml.safe_load((CONFIG_DIR / "curriculum.yaml").read_text())["stages"])
    rows = [f"<!-- results: {results.resolve().relative_to(root())} {targets_file().relative_to(root())} -->",
            STAGE_HEADER, "|---|---|---:|---:|---:|---:|---:|---:|---|---|---|"]
    previous = None
    for s in stages:
        rec, p = s["eval"], paper.get(s["name"], {})
        b = b_kind(curriculum[s["name"]], previous) if s["name"] in curriculum else ""
        shown = ", ".join(f"{label} {pct(p['paper']['A'][key])}" for label, key in
                          (("p1", "time_ratio"), ("P1", "episode_ratio"))
                          if key in p.get("paper", {}).get("A", {}))
        paper_text = f"{shown} (Table {p['table']})" if p else ""
        targets = p.get("targets", [])
        verdict = ("met" if all(met(t, s, by_name) for t in targets) else "**not met**") if targets else ""
        rows.append(f"| {s['name']} | {b} | {cell(rec, 'A', 'time_ratio')} | {cell(rec, 'A', 'episode_ratio')} | "
                    f"{cell(rec, 'A', 'win_rate')} | {cell(rec, 'A', 'collision_rate')} | "
                    f"{cell(rec, 'B', 'collision_rate')} | {cell(rec, None, 'standoff_rate')} | {paper_text} | "
                    f"{', '.join(target_text(t, s) for t in targets)} | {verdict} |")
        previous = s["name"]
    return "\n".join(rows)


STAGE_HEADER = ("| after | B | A p1 | A P1 | A win | A collisions | B collisions | standoffs | paper (car A) | "
                "target | |")
SUMMARY_HEADER = ("| wall time (s) | env steps | updates | runner_init | train_chunk | evaluate_policy | "
                  "other (small host-side ops) |")


def summary_table(summary: Path) -> str:
    """A run's `summary.json` as one row: wall time, env steps and updates per seed, and how many times
    XLA compiled each program (its compile events, over every session of the run)."""
    s = json.loads(summary.read_text())
    c = s["compilations"]
    return "\n".join([f"<!-- results: {summary.resolve().relative_to(root())} -->", SUMMARY_HEADER,
                      "|---:|---:|---:|---:|---:|---:|---:|",
                      f"| {s['wall_time_s']:.0f} | {s['env_steps']} | {s['updates']} | {c['runner_init']} | "
                      f"{c['train_chunk']} | {c['evaluate_policy']} | {c.get('other', 0)} |"])


TABLE4_HEADER = ("| comparison | A p1 | A P1 | A win | A collisions | B collisions | standoffs | paper (car A) | "
                 "target | |")


def table4_table(summary: Path) -> str:
    """The paper's Table 4 comparison of a run (its summary.json's `table4`, or a several-seed seeds.json's:
    "mean ± sd"): the final actor as A against the end of stage V's as B; where the seeds' evaluations with
    A's safety filter on were there ("table4_shielded"), a row with the filter on (and, where they played
    from starts with a way out, a row of those starts raw)."""
    data = json.loads(summary.read_text())
    paper = next(s for s in json.loads(targets_file().read_text())["stages"] if s["name"] == "table4")
    targets = paper["targets"]
    rows = [("table4", data["table4"]["eval"])]
    if "table4_shielded" in data:
        t4 = data["table4_shielded"]
        if t4.get("start_check"):  # other starts than the run's own evaluation: their raw row too
            rows.append((t4["raw"]["label"], t4["raw"]))
        rows.append((t4["label"], t4["eval"]))
    lines = [f"<!-- results: {summary.resolve().relative_to(root())} {targets_file().relative_to(root())} -->",
             TABLE4_HEADER, "|---|---:|---:|---:|---:|---:|---:|---|---|---|"]
    for i, (label, rec) in enumerate(rows):
        stage = {"eval": rec}
        verdict = "met" if all(met(t, stage, {}) for t in targets) else "**not met**"
        lines.append(f"| {label} | {cell(rec, 'A', 'time_ratio')} | {cell(rec, 'A', 'episode_ratio')} | "
                     f"{cell(rec, 'A', 'win_rate')} | {cell(rec, 'A', 'collision_rate')} | "
                     f"{cell(rec, 'B', 'collision_rate')} | {cell(rec, None, 'standoff_rate')} | "
                     f"{'' if i else 'P1 ' + pct(paper['paper']['A']['episode_ratio']) + ' (Table 4)'} | "
                     f"{', '.join(target_text(t, stage) for t in targets)} | {verdict} |")
    return "\n".join(lines)


def controllers_table(seeds: Path) -> str:
    """A several-seed seeds.json's final actors against each classical controller, as A and as B ("mean
    [low, high]"), with the safety filter's columns where every run's filtered verdict was there."""
    data = json.loads(seeds.read_text())
    if "versus_controllers" not in data:
        raise ValueError(f"{seeds}: no versus_controllers (every run needs its league verdict: python -m "
                         "jaxpursuit.evaluate run=<it> league=true)")
    filtered = data.get("versus_controllers_shielded", {}).get("verdict")
    return "\n".join([f"<!-- results: {seeds.resolve().relative_to(root())} -->",
                      *tables.verdict_rows(data["versus_controllers"]["verdict"], filtered)])


def generate(path: Path, header: str | None = None) -> str:
    """The table of `path` with `header`: Table 4's row, a summary.json's row, else the stage table."""
    if header == TABLE4_HEADER:
        return table4_table(path)
    return summary_table(path) if path.name == "summary.json" else table(path)



# The figures set side by side for the paper and each protocol: (label, stage record or "table4", figure).
PROTOCOL_ROWS = (("Table 2: p1 after II", "II", "A.time_ratio"), ("Table 2: P1 after II", "II", "A.episode_ratio"),
                 ("Table 3: p1 after IV", "IV", "A.time_ratio"), ("Table 3: P1 after IV", "IV", "A.episode_ratio"),
                 ("A collisions after IV", "IV", "A.collision_rate"),
                 ("Table 4: P1 after V, B A after IV", "V", "A.episode_ratio"),
                 ("Table 4: P1 of the final actor, B A after V", "table4", "A.episode_ratio"),
                 ("A collisions after VI", "VI", "A.collision_rate"), ("standoffs after VI", "VI", "standoff_rate"))
PROTOCOLS_HEADER = "| figure | the paper | `protocol=paper` | | `protocol=league` | |"
HIGHER_IS_WORSE = ("collision_rate", "standoff_rate")


def seed_cell(values: list[float], target: dict | None, figure: str) -> str:
    """Several seeds' figure: the mean, its interval and the worst seed (by the target's side, else by the
    figure's: more collisions or standoffs is worse)."""
    s = intervals.summary(values)
    side = target if target is not None else ({"max": 0} if figure.endswith(HIGHER_IS_WORSE) else {"min": 0})
    return f"{pct(s['mean'])} [{pct(s['ci'][0])}, {pct(s['ci'][1])}], worst {pct(intervals.worst(values, side))}"


def protocols_table(paper_run: Path, league_run: Path) -> str:
    """The paper's figures beside those of `protocol=paper` and `protocol=league` over their seeds (each a
    `python -m jaxpursuit.report seeds` directory: its seeds.json), each with its verdict by the rule of
    `intervals` where the figure has a target (docs/results/targets.json)."""
    paper = {s["name"]: s for s in json.loads(targets_file().read_text())["stages"]}
    runs = [json.loads((Path(p) / "seeds.json").read_text()) for p in (paper_run, league_run)]
    files = [(Path(p) / "seeds.json").resolve().relative_to(root()) for p in (paper_run, league_run)]
    lines = [f"<!-- results: {files[0]} {files[1]} {targets_file().relative_to(root())} -->",
             PROTOCOLS_HEADER, "|---|---:|---:|---|---:|---|"]
    for label, where, figure in PROTOCOL_ROWS:
        car, _, key = figure.rpartition(".")
        given = paper.get(where, {}).get("paper", {}).get(car, {}).get(key)
        target = next((t for t in paper.get(where, {}).get("targets", [])
                       if t["field"] == f"eval.{figure}" and ("min" in t or "max" in t)), None)
        cells = [label, "–" if given is None else pct(given)]
        for data in runs:
            record = data["table4"]["eval"] if where == "table4" else next(
                s["eval"] for s in data["stages"] if s["name"] == where)
            values = ([field(r, figure) for r in record["per_seed"]] if where == "table4"
                      else field(record, figure)["per_seed"])
            cells += [seed_cell(values, target, figure),
                      "" if target is None else ("met" if intervals.met(values, target) else "**not met**")]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
