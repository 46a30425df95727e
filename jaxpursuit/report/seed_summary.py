"""Several runs of one config (one per seed, or a `seeds=K` run's seeds) as one result: each figure's mean,
its 95% interval (the stratified bootstrap, `jaxpursuit.report.intervals`), the worst seed, the sample sd.

    python -m jaxpursuit.report seeds OUT_DIR runs/stageall-seed0 runs/stageall-seed1 runs/stageall-seed2 [level=0.95]

Reads each run's summary.json (its stage records and `table4`) and, where `python -m jaxpursuit.evaluate
run=RUN_DIR league=true` has written it, league/league.json (the final actor against each classical
controller, as A and as B; a `seeds=K` run's holds each seed's), and with `shield=true`
league/shield/league.json (the same with the final actor's safety filter on), and evaluate/shield/eval.json
(`evaluate run=RUN_DIR shield=true`: Table 4's pairing raw and with A's filter on, "table4_shielded").
Writes OUT_DIR/seeds.json:
for every stage and for every controller ("versus_controllers", filtered "versus_controllers_shielded"),
the runs' records combined (each number {mean, sd, ci, level, min, max, per_seed}), `table4` in the
layout of a several-seed record (means, "interval" the intervals, "spread" the sds, "per_seed" the
records), and each run's wall time and compilations; OUT_DIR/results.json, the stage records in that
layout, which `python -m jaxpursuit.report table` prints as "mean [low, high]" with the worst seed and the
verdict by the rule of `intervals`; and copies each run's summary.json, league.json, league-shield.json
and eval-shield.json into OUT_DIR/<run name>/.
A run of several seeds counts as that many (its records' `per_seed`); fewer than 2 seeds in all are refused.

A run may be given as BASE+CONTINUATION: a curriculum whose last stages were trained by a second run from the
first's end of the stage before (`python -m jaxpursuit.train stage=VI curriculum.init_from=BASE ...`), which
gives bit for bit what one run of the whole curriculum with the continuation's settings gives
(tests/test_curriculum.py). Its summary is `continued`'s, copied as OUT_DIR/<continuation's name>/summary.json
with the continuation's league.json.
"""

import json
import shutil
from pathlib import Path

from jaxpursuit.metrics import mean_sd
from jaxpursuit.report import intervals
from jaxpursuit.runs.atomic import write_json_atomic


def combine(records: list, level: float = intervals.LEVEL) -> dict:
    """The same layout as one record, each number replaced by `intervals.summary` of it over the records."""
    first = records[0]
    if isinstance(first, dict):
        return {k: combine([r[k] for r in records], level) for k in first if all(k in r for r in records)}
    if isinstance(first, bool) or not isinstance(first, (int, float)):
        return [r for r in records]
    return intervals.summary([float(r) for r in records], level)


def record_of(records: list[dict], level: float = intervals.LEVEL) -> dict:
    """One eval record of several seeds' records, as `jaxpursuit.metrics.summarise_seeds` lays it out (the
    means, "spread" the sample sds), with "interval" the figures' intervals at `level`."""
    def tree(rs, part):
        if isinstance(rs[0], dict):
            return {k: tree([r[k] for r in rs], part) for k in rs[0]
                    if k not in ("episodes", "per_seed", "spread", "interval")}
        values = [float(r) for r in rs]
        return list(intervals.interval(values, level)) if part == "interval" else float(mean_sd(values)[part])

    return {"episodes": records[0]["episodes"], "seeds": len(records), **tree(records, 0),
            "spread": tree(records, 1), "interval": tree(records, "interval"), "level": level,
            "per_seed": records}


def per_seed_summaries(summary: dict) -> list[dict]:
    """A run's summary.json as one summary per seed: itself for one seed; for a `seeds=K` run, its stage
    records and Table 4 split into the K seeds' records."""
    k = summary.get("seeds", 1)
    if k == 1:
        return [summary]

    def split(entry: dict, i: int) -> dict:  # seed i's records of a stage (or Table 4) entry
        return {**entry, **{key: entry[key]["per_seed"][i] for key in ("eval", "validation") if key in entry}}

    out = []
    for i in range(k):
        one = {**summary, "seeds": 1, "stages": [split(s, i) for s in summary["stages"]]}
        if "table4" in summary:
            one["table4"] = split(summary["table4"], i)
        out.append(one)
    return out


def league_file(run: Path, shield: bool = False) -> Path | None:
    """A run's league verdict: league/league.json, or league.json beside a committed copy of its summary;
    with `shield`, the one with the safety filter on: league/shield/league.json, or league-shield.json."""
    own = run / "league" / "shield" / "league.json" if shield else run / "league" / "league.json"
    return next((p for p in (own, run / ("league-shield.json" if shield else "league.json")) if p.exists()), None)


def shield_eval_file(run: Path) -> Path | None:
    """A run's final evaluation raw and with A's safety filter on (`evaluate run=RUN_DIR shield=true`):
    evaluate/shield/eval.json, or eval-shield.json beside a committed copy of its summary."""
    return next((p for p in (run / "evaluate" / "shield" / "eval.json", run / "eval-shield.json") if p.exists()),
                None)


def seed_records(record: dict) -> list[dict]:
    """An eval record's per-seed records: its "per_seed", or itself for one seed."""
    return record.get("per_seed", [record])


def league_verdicts(file: Path | None, seeds: int, shielded: bool = False) -> list[dict] | None:
    """A league file's verdicts, one per seed of its run (raw, or with `shielded` its filtered ones); None
    where the file is missing or holds fewer (a `seeds=K` run's file from before every seed was played)."""
    if file is None:
        return None
    record = json.loads(file.read_text())
    record = record.get("shielded") if shielded else record
    found = None if record is None else record.get("per_seed", [record["verdict"]])
    return found if found is not None and len(found) == seeds else None


def continued(base: dict, continuation: dict) -> dict:
    """One curriculum's summary from the run `base` and the run `continuation` that went on from base's end of
    the stage before its first: base's stages before that one, then the continuation's; the wall time base's
    at that stage's end plus the continuation's; Table 4 the continuation's last stage's own record, where
    base's Table 4 is its last stage's (the stage's evaluation plays the same B: A at the stage's start).
    The continuation trains base's last stages again (base I-VI, continuation VI) or the stages after
    base's last (base I-IV, continuation V-VI)."""
    names = [s["name"] for s in continuation["stages"]]
    before = [s["name"] for s in base["stages"]]
    kept = before.index(names[0]) if names and names[0] in before else len(before)
    if (not names or kept == 0 or before[kept:] != names[:len(before) - kept]  # its counters go on from base's
            or continuation["stages"][0]["env_steps"] <= base["stage_ends"][kept - 1]["env_steps"]):
        raise ValueError(f"continued: the continuation's stages {names} are not the last of the base's {before}, "
                         "nor the ones after them")
    if "table4" in base and any(base["table4"].get(k) != base["stages"][-1].get(k) for k in ("eval", "validation")):
        raise ValueError("continued: the base's Table 4 is not its last stage's evaluation, so the "
                         "continuation's last stage cannot stand for it")
    end = base["stage_ends"][kept - 1]
    throughput = ("env_steps_per_s", "updates_per_s", "chunks")  # the continuation's own, not the curriculum's
    summary = {**{k: v for k, v in continuation.items() if k not in throughput},
               "stages": [*base["stages"][:kept], *continuation["stages"]],
               "stage_ends": [*base["stage_ends"][:kept], *continuation["stage_ends"]],
               "wall_time_s": end["wall_s"] + continuation["wall_time_s"],
               "compile_s": base["compile_s"] + continuation["compile_s"],  # two processes compile
               "compilations": {k: base["compilations"].get(k, 0) + continuation["compilations"].get(k, 0)
                                for k in {**base["compilations"], **continuation["compilations"]}},
               "sessions": base.get("sessions", 1) + continuation.get("sessions", 1),
               "complete": bool(base.get("complete", True) and continuation.get("complete", True)),
               "interrupted": continuation.get("interrupted") or base.get("interrupted")}
    if "table4" in base:
        last = continuation["stages"][-1]
        summary["table4"] = {**{k: v for k, v in base["table4"].items() if k != "validation"},
                             "env_steps": last["env_steps"], "eval": last["eval"],
                             **({"validation": last["validation"]} if "validation" in last else {})}
    return summary


def read_run(arg: Path) -> tuple[str, dict, Path]:
    """A run's name, summary and directory (for its league verdict); BASE+CONTINUATION as `continued`'s."""
    base, plus, rest = str(arg).partition("+")
    if not plus or (arg / "summary.json").exists():  # a run whose own name holds a "+" (capture+floor)
        return arg.name, json.loads((arg / "summary.json").read_text()), arg
    cont = Path(rest)
    summary = continued(*(json.loads((Path(p) / "summary.json").read_text()) for p in (base, cont)))
    return cont.name, {**summary, "composed_from": [base, rest]}, cont


def combine_runs(out: Path, runs: list[Path], level: float = intervals.LEVEL) -> dict:
    intervals.check_level(level)
    read = [read_run(r) for r in runs]
    run_summaries = [s for _, s, _ in read]
    summaries = [one for s in run_summaries for one in per_seed_summaries(s)]
    if len(summaries) < 2:
        raise ValueError(f"seeds: an interval needs at least 2 seeds, got {len(summaries)} (in {len(runs)} run(s))")
    names = [s["name"] for s in summaries[0]["stages"]]

    def stage(sm: dict, name: str) -> dict:
        return next(s for s in sm["stages"] if s["name"] == name)

    result = {
        "command": f"python -m jaxpursuit.report seeds {out} {' '.join(map(str, runs))}"
                   + ("" if level == intervals.LEVEL else f" level={level}"),
        "runs": [str(r) for r in runs], "seeds": len(summaries), "level": level,
        "stages": [{"name": n, "eval": combine([stage(sm, n)["eval"] for sm in summaries], level)} for n in names],
        "wall_time_s": [s["wall_time_s"] for s in run_summaries],
        "compilations": [s["compilations"] for s in run_summaries],
    }
    if all("table4" in s for s in summaries):
        result["table4"] = {"versus": summaries[0]["table4"]["versus"],
                            "eval": record_of([s["table4"]["eval"] for s in summaries], level)}
    seeds = [len(per_seed_summaries(s)) for s in run_summaries]
    for key, shield in (("versus_controllers", False), ("versus_controllers_shielded", True)):
        files = [league_file(d, shield) or league_file(d, True) for _, _, d in read]  # the filter's has both
        found = [league_verdicts(f, k, shield) for f, k in zip(files, seeds, strict=True)]
        if all(v is not None for v in found):
            result[key] = {"episodes": json.loads(files[0].read_text())["episodes"],
                           "verdict": combine([v for vs in found for v in vs], level)}
    evals = [shield_eval_file(d) for _, _, d in read]
    if all(f is not None for f in evals):  # Table 4's pairing with A's filter on, and the same episodes raw
        records = [json.loads(f.read_text()) for f in evals]
        filtered = [r for rec in records for r in seed_records(rec["shielded"])]
        raw = [r for rec in records for r in seed_records(rec)]
        checked = all(r.get("start_check", False) for r in records)
        starts = ", starts with a way out" if checked else ""
        result["table4_shielded"] = {"versus": result.get("table4", {}).get("versus"), "start_check": checked,
                                     "label": f"table4{starts}, A's filter on", "eval": record_of(filtered, level),
                                     "raw": {**record_of(raw, level), "label": f"table4{starts}, raw"}}
    for name, summary, run in read:  # refused before anything is written
        dest = out / name / "summary.json"
        if "composed_from" in summary and dest.resolve() == (run / "summary.json").resolve():
            raise ValueError(f"seeds: {dest} is the continuation's own summary; write the combination into "
                             "another OUT_DIR")
    out.mkdir(parents=True, exist_ok=True)
    for name, summary, run in read:
        (out / name).mkdir(exist_ok=True)
        copies = [(league_file(run), "league.json"), (league_file(run, True), "league-shield.json"),
                  (shield_eval_file(run), "eval-shield.json")]
        if "composed_from" in summary:
            write_json_atomic(out / name / "summary.json", summary)
        else:
            copies.append((run / "summary.json", "summary.json"))
        for src, file in copies:
            if src is not None and src.resolve() != (out / name / file).resolve():
                shutil.copy(src, out / name / file)
    write_json_atomic(out / "seeds.json", result)
    stages = [{"name": n, "env_steps": stage(summaries[0], n)["env_steps"],
               "eval": record_of([stage(sm, n)["eval"] for sm in summaries], level)} for n in names]
    write_json_atomic(out / "results.json", stages)
    return result

