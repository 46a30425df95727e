"""Stage VI trained several ways from one end of stage V: which B, which reward; one record per variant,
over one seed or several, chosen on validation episodes and reported on test episodes.

    python -m jaxpursuit.train stage=I..V run.name=base seed=<k>                     # once per seed
    python -m jaxpursuit.train stage=VI curriculum.init_from=runs/base run.name=<name> <overrides>
    python -m jaxpursuit.evaluate run=runs/<name> league=true                        # for each variant
    python -m jaxpursuit.report variants OUT.json name=RUN_DIR[,RUN_DIR...] ...       # this file

For each variant: its stage VI's settings (read from its saved config.yaml; `vi_env` is the stage's own env
values whole; its runs must agree), its end-of-VI evaluation on the test episodes (the final actor against A
after V) and its final actor against each classical controller as A and as B (league/league.json, or
league.json beside a committed copy's summary), one run's records or, over several seeds, their means with
intervals (`seed_summary`). `selected` names the variant with the highest mean P1 against A after V on the
validation episodes (each run's VI `validation` record), the one choice this comparison makes; none where a
run has no validation record.
"""

import json
from pathlib import Path

import yaml

from jaxpursuit.report import seed_summary, tables
from jaxpursuit.runs.atomic import write_json_atomic

SELECT_BY = "A.episode_ratio"  # of VI's validation record: P1 against A after V


def vi_settings(run: Path) -> dict:
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    vi = cfg["curriculum"]["stages"]["VI"]
    env = vi.get("env") or {}
    penalty = vi.get("collision_penalty")
    return {"league": bool(vi.get("league", False)), "k_rel": float(env.get("k_rel", 0.0)),
            "stall_cost": float(env.get("stall_cost", 0.0)), "capture_reward": float(env.get("capture_reward", 0.0)),
            "v_min": float(env.get("v_min", cfg["env"]["v_min"])),
            "collision_penalty": float(cfg["env"]["collision_penalty"] if penalty is None else penalty),
            "vi_env": env}


def pct(x: float) -> str:
    return f"{100 * x:.0f}%"


def mean_of(x: float | dict) -> float:
    """A figure of one run, or the mean of several seeds' ({mean, ...})."""
    return x["mean"] if isinstance(x, dict) else x


def markdown(result: dict) -> str:
    """The Results page's table of the variants: the validation P1 that selects (its mean over the seeds),
    then test figures against A after V and against proportional navigation; over several seeds each test
    cell is the mean [its interval], P1 with its worst seed too, and the selected variant is in bold."""
    lines = ["| variant | VI's B | k_rel | stall_cost | capture_reward | collision_penalty | v_min "
             "| validation P1 vs A(V) | P1 vs A(V) | win vs A(V) | A collisions | standoffs | P1 as A vs PN "
             "| win as A vs PN | A collisions vs PN | P3 as B vs PN |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    chosen = (result.get("selected") or {}).get("variant")
    for v in result["variants"]:
        e, pn = v["vi_eval"], v["versus_controllers"]["prop. navigation"]
        picked = v.get("vi_validation")
        validation = "–" if picked is None else tables.share(picked["A"]["episode_ratio"])
        worst = ""
        if "interval" in e:  # several seeds' stage record: means, with "interval"
            worst = f", worst {min(r['A']['episode_ratio'] for r in e['per_seed']):.0%}"
            e = {car: {k: {"mean": x, "ci": e["interval"][car][k]} for k, x in e[car].items()} for car in ("A",)} | {
                "standoff_rate": {"mean": e["standoff_rate"], "ci": e["interval"]["standoff_rate"]}}
        p1 = tables.share(e["A"]["episode_ratio"]) + worst
        name = f"**{v['variant']}**" if v["variant"] == chosen else v["variant"]
        lines.append(f"| {name} | {'league' if v['league'] else 'A after V'} | {v['k_rel']:g} | "
                     f"{v['stall_cost']:g} | {v.get('capture_reward', 0.0):g} | {v.get('collision_penalty', 50.0):g} | "
                     f"{v.get('v_min', 0.0):g} | {validation} | {p1} | "
                     + " | ".join(tables.share(x) for x in (
                         e["A"]["win_rate"], e["A"]["collision_rate"], e["standoff_rate"],
                         pn["P1_as_A"], pn["win_as_A"], pn["collision_as_A"], pn["P1_as_B"])) + " |")
    return "\n".join(lines)


def variant(name: str, runs: list[Path]) -> dict:
    settings = [vi_settings(r) for r in runs]
    if any(s != settings[0] for s in settings):
        raise ValueError(f"{name}: its runs differ in stage VI's settings: {[str(r) for r in runs]}")
    per_run = [seed_summary.per_seed_summaries(json.loads((r / "summary.json").read_text())) for r in runs]
    summaries = [one for ones in per_run for one in ones]
    verdicts = []
    for r, ones in zip(runs, per_run, strict=True):
        file = seed_summary.league_file(r)
        if file is None:
            raise ValueError(f"{name}: {r} has no league verdict: run "
                             "python -m jaxpursuit.evaluate run=<it> league=true")
        found = seed_summary.league_verdicts(file, len(ones))
        if found is None:
            raise ValueError(f"{name}: {r}'s league verdict holds fewer than its {len(ones)} seeds: run python -m "
                             "jaxpursuit.evaluate run=<it> league=true again")
        verdicts += found
    tests = [s["stages"][-1]["eval"] for s in summaries]
    validation = [s["stages"][-1].get("validation") for s in summaries]
    one = len(summaries) == 1
    out = {"variant": name, **settings[0], "runs": [str(r) for r in runs], "seeds": len(summaries),
           "vi_eval": tests[0] if one else seed_summary.record_of(tests),
           "versus_controllers": verdicts[0] if one else seed_summary.combine(verdicts)}
    if all(v is not None for v in validation):
        out["vi_validation"] = validation[0] if one else seed_summary.record_of(validation)
    return out


def collect(out: Path, runs: dict[str, list[Path]]) -> dict:
    variants = [variant(name, dirs) for name, dirs in runs.items()]
    result = {"command": "python -m jaxpursuit.report variants " + str(out) + " " +
              " ".join(f"{k}={','.join(map(str, v))}" for k, v in runs.items()), "variants": variants,
              "selected": None}
    if all("vi_validation" in v for v in variants):
        car, key = SELECT_BY.split(".")
        scores = {v["variant"]: mean_of(v["vi_validation"][car][key]) for v in variants}
        result["selected"] = {"variant": max(scores, key=scores.get), "by": f"validation {SELECT_BY}",
                              "scores": scores}
    write_json_atomic(out, result)
    return result
