"""Several runs of one config (one per seed) as one result: each figure's mean, sample sd (ddof=1), per-seed values.

    python -m jaxpursuit.report seeds OUT_DIR runs/stageall-seed0 runs/stageall-seed1 runs/stageall-seed2

Reads each run's summary.json (its stage records and `table4`) and, where `python -m jaxpursuit.evaluate
run=RUN_DIR league=true` has written it, league/league.json (the final actor against each classical
controller, as A and as B). Writes OUT_DIR/seeds.json: for every stage and for every controller, the
runs' records combined by `jaxpursuit.metrics.mean_sd` (each number {mean, sd, per_seed}), `table4` in the
layout of a several-seed record (means, "spread" the sds), and each run's wall time and
compilations; OUT_DIR/results.json, the stage records in the layout of a several-seed run's (each figure
the mean, "spread" its sample sd), which `python -m jaxpursuit.report table` prints as "mean ± sd"; and copies
each run's summary.json and league.json into OUT_DIR/<run name>/.
"""

import json
import shutil
from pathlib import Path

from jaxpursuit.metrics import mean_sd
from jaxpursuit.runs.atomic import write_json_atomic


def combine(records: list[dict]) -> dict:
    """The same layout as one record, each number replaced by {"mean", "sd", "per_seed"}."""
    first = records[0]
    if isinstance(first, dict):
        return {k: combine([r[k] for r in records]) for k in first if all(k in r for r in records)}
    if isinstance(first, bool) or not isinstance(first, (int, float)):
        return [r for r in records]
    mean, sd = mean_sd([float(r) for r in records])
    return {"mean": float(mean), "sd": float(sd), "per_seed": [float(r) for r in records]}


def record_of(records: list[dict]) -> dict:
    """One eval record of several seeds' records, as `jaxpursuit.metrics.summarise_seeds` lays it out."""
    def tree(rs, i):
        if isinstance(rs[0], dict):
            return {k: tree([r[k] for r in rs], i) for k in rs[0] if k not in ("episodes", "per_seed", "spread")}
        return float(mean_sd([float(r) for r in rs])[i])

    return {"episodes": records[0]["episodes"], "seeds": len(records), **tree(records, 0),
            "spread": tree(records, 1), "per_seed": records}


def combine_runs(out: Path, runs: list[Path]) -> dict:
    summaries = [json.loads((r / "summary.json").read_text()) for r in runs]
    leagues = [json.loads((r / "league" / "league.json").read_text()) if (r / "league" / "league.json").exists()
               else None for r in runs]
    names = [s["name"] for s in summaries[0]["stages"]]
    result = {
        "command": f"python -m jaxpursuit.report seeds {out} {' '.join(map(str, runs))}",
        "runs": [str(r) for r in runs], "seeds": len(runs),
        "stages": [{"name": n, "eval": combine([next(s for s in sm["stages"] if s["name"] == n)["eval"]
                                                for sm in summaries])} for n in names],
        "wall_time_s": combine([s["wall_time_s"] for s in summaries]),
        "compilations": [s["compilations"] for s in summaries],
    }
    if all("table4" in s for s in summaries):
        result["table4"] = {"versus": summaries[0]["table4"]["versus"],
                            "eval": record_of([s["table4"]["eval"] for s in summaries])}
    if all(lg is not None for lg in leagues):
        result["versus_controllers"] = {"episodes": leagues[0]["episodes"],
                                        "verdict": combine([lg["verdict"] for lg in leagues])}
    out.mkdir(parents=True, exist_ok=True)
    for run, lg in zip(runs, leagues, strict=True):
        (out / run.name).mkdir(exist_ok=True)
        shutil.copy(run / "summary.json", out / run.name / "summary.json")
        if lg is not None:
            shutil.copy(run / "league" / "league.json", out / run.name / "league.json")
    write_json_atomic(out / "seeds.json", result)
    stages = [{"name": n, "env_steps": next(s for s in summaries[0]["stages"] if s["name"] == n)["env_steps"],
               "eval": record_of([next(s for s in sm["stages"] if s["name"] == n)["eval"] for sm in summaries])}
              for n in names]
    write_json_atomic(out / "results.json", stages)
    return result

