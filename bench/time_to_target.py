"""Wall-clock minutes from a fresh run to the curriculum's targets, per learner variant, over seeds.

    python -m bench.time_to_target                          # every variant, seeds 0 1 2, stages I..IV
    python -m bench.time_to_target --variants until-all --seeds 0
    python -m bench.time_to_target --stages all             # the whole curriculum (its total time too)
    python -m bench.time_to_target --quick                  # tiny budgets: the machinery only, README untouched

Each (variant, seed) is one fresh `python -m jaxpursuit.train stage=<stages>` process (its imports and
compilations count), run one after another on this machine. Stage II carries the targets' criteria
`until: [A.episode_ratio >= 0.95, A.time_ratio >= 0.9]` and stage IV `[A.episode_ratio >= 0.95,
A.collision_rate <= 0.05]`, so each ends at the first check (its own end-of-stage evaluation, 100 fixed
episodes) that meets them, and the time to a target is when that stage ended: the trainer's
`stage_ends[].wall_s` plus the process's time outside the training session (start-up and exit, measured
as the process's wall time less the summary's `wall_time_s`). A stage that spends its whole budget without
meeting them has no time to target ("not met"). The variants differ only in config overrides (VARIANTS).
Writes bench/results/<date>-<host>-time-to-target.json and, without --quick, the time_to_target section of
bench/README.md.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench import report
from jaxpursuit.metrics import mean_sd
from jaxpursuit.runs.atomic import write_json_atomic

# the issue's targets, checked by the stage's own evaluation
TARGETS = {"II": ["A.episode_ratio >= 0.95", "A.time_ratio >= 0.9"],
           "IV": ["A.episode_ratio >= 0.95", "A.collision_rate <= 0.05"]}
# our criteria for the stages between (I: Table 2's pursuit; III: that, and no more crashes than IV allows twice)
BETWEEN = {"I": ["A.episode_ratio >= 0.95", "A.time_ratio >= 0.9"],
           "III": ["A.episode_ratio >= 0.95", "A.time_ratio >= 0.9", "A.collision_rate <= 0.1"]}


def until(criteria: dict[str, list[str]]) -> list[str]:
    return [f"curriculum.stages.{name}.until=[{', '.join(c)}]" for name, c in criteria.items()]


VARIANTS = {  # name: (what it is, config overrides)
    "until-II-IV": ("SAC; the targets' criteria on II and IV, I and III their whole budgets", until(TARGETS)),
    "until-all": ("SAC; criteria on every stage (I and III: BETWEEN)", until({**BETWEEN, **TARGETS})),
    "until-all-b128": ("as until-all, SAC batch 128", [*until({**BETWEEN, **TARGETS}), "sac.batch_size=128"]),
    "until-all-e32": ("as until-all, 32 envs (half the updates per env step)",
                      [*until({**BETWEEN, **TARGETS}), "train.num_envs=32"]),
    "e32": ("as until-II-IV, 32 envs (half the updates per env step)", [*until(TARGETS), "train.num_envs=32"]),
    "e64": ("as until-II-IV, 64 envs (a quarter of the updates per env step)",
            [*until(TARGETS), "train.num_envs=64"]),
    "crossq": ("CrossQ (agent=crossq); criteria as until-II-IV", [*until(TARGETS), "agent=crossq"]),
    "e32-vi2m": ("as e32, VI's budget doubled to 2M env steps (VI's updates as many as with 16 envs)",
                 [*until(TARGETS), "train.num_envs=32", "curriculum.stages.VI.env_steps=2000000"]),
}
QUICK = ["curriculum.stage_env_steps=16000", "eval.episodes=10", "train.learning_starts=1000"]


def one_run(variant: str, seed: int, stages: str, extra: list[str], root: Path) -> dict:
    """One fresh training process; its time to each target stage and what it spent by then."""
    name = f"{variant}-seed{seed}"
    args = [sys.executable, "-m", "jaxpursuit.train", f"stage={stages}", f"seed={seed}", f"run.dir={root}",
            f"run.name={name}", *VARIANTS[variant][1], *extra]
    log = root / f"{name}.log"
    t0 = time.perf_counter()
    with log.open("w") as out:
        done = subprocess.run(args, stdout=out, stderr=subprocess.STDOUT, check=False)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(args[1:])} failed ({done.returncode}); its output:\n{log.read_text()[-3000:]}")
    return read_run(json.loads((root / name / "summary.json").read_text()), wall, variant, seed)


def read_run(summary: dict, wall: float, variant: str, seed: int) -> dict:
    """A finished run's summary.json and its process's wall seconds -> its stages, when each ended, and
    each target stage's time, env steps and updates (None where it spent its budget unmet)."""
    outside = wall - summary["wall_time_s"]  # imports, set-up and exit, outside the trainer's own clock
    ends = {e["name"]: e for e in summary["stage_ends"]}
    stages_out = []
    for st in summary["stages"]:
        end, a = ends[st["name"]], st["eval"]["A"]
        row = {"name": st["name"], "minutes": (end["wall_s"] + outside) / 60, "env_steps": end["env_steps"],
               "updates": end["updates"], "episode_ratio": a["episode_ratio"], "time_ratio": a["time_ratio"],
               "collision_rate": a["collision_rate"]}
        if "until" in st:
            row.update(met=st["until"]["met"], stage_env_steps=st["until"]["stage_env_steps"],
                       budget_env_steps=st["until"]["budget_env_steps"])
        stages_out.append(row)
    targets = {}
    for name in TARGETS:
        row = next((r for r in stages_out if r["name"] == name), None)
        if row is not None:
            hit = row.get("met", False)
            targets[name] = {"met": hit, **{k: (row[k] if hit else None) for k in ("minutes", "env_steps", "updates")}}
    return {"variant": variant, "seed": seed, "process_s": wall, "outside_s": outside,
            "compilations": summary["compilations"], "stages": stages_out, "targets": targets,
            **({"table4": summary["table4"]["eval"]["A"]} if "table4" in summary else {})}


def aggregate(runs: list[dict]) -> dict:
    """Per variant and target: how many seeds met it and the median, min and max of their figures."""
    out = {}
    for variant in dict.fromkeys(r["variant"] for r in runs):
        mine = [r for r in runs if r["variant"] == variant]
        entry = {"seeds": [r["seed"] for r in mine], "process_min": report.spread([r["process_s"] / 60 for r in mine])}
        for name in TARGETS:
            hits = [r["targets"][name] for r in mine if name in r["targets"] and r["targets"][name]["met"]]
            entry[name] = {"met": len(hits), "of": sum(name in r["targets"] for r in mine),
                           **{k: report.spread([h[k] for h in hits]) if hits else None
                              for k in ("minutes", "env_steps", "updates")}}
        tables = [r["table4"] for r in mine if "table4" in r]
        if tables and len(tables) == len(mine):  # runs through VI: Table 4's P1 (the final actor against A after V)
            p1 = [t["episode_ratio"] for t in tables]
            mean, sd = mean_sd(p1)
            entry["table4_P1"] = {"mean": float(mean), "sd": float(sd), "per_seed": p1}
        out[variant] = entry
    return out


def _cell(s: dict | None, fmt: str) -> str:
    if s is None:
        return "—"
    return f"{format(s['median'], fmt)} ({format(s['min'], fmt)}–{format(s['max'], fmt)})"


def markdown(out: dict, path: Path) -> str:
    m = out["machine"]
    head = (f"Measured {out['date']} with `python -m bench.time_to_target --stages {out['stages']}` on "
            f"{m['cpu_count']} CPU cores ({m['backend']}, jax {m['jax']}); "
            f"one fresh process each, one after another; stored in `bench/results/{path.name}`. Minutes from the "
            "process's start to the end of the stage whose evaluation first met the target; median (min–max) "
            "over the seeds that met it.\n\n")
    with_table4 = all("table4_P1" in e for e in out["summary"].values())
    rows = ["| variant | what | seeds | II met | minutes to II | IV met | minutes to IV | env steps to IV "
            "| updates to IV | process minutes |" + (" Table 4 P1 (mean ± sd) |" if with_table4 else ""),
            "|---|---|---|---:|---:|---:|---:|---:|---:|---:|" + ("---:|" if with_table4 else "")]
    for variant, e in out["summary"].items():
        ii, iv = e["II"], e["IV"]
        seeds = ", ".join(map(str, e["seeds"]))
        rows.append(f"| {variant} | {VARIANTS[variant][0]} | {seeds} | {ii['met']}/{ii['of']} | "
                    f"{_cell(ii['minutes'], '.1f')} | "
                    f"{iv['met']}/{iv['of']} | {_cell(iv['minutes'], '.1f')} | {_cell(iv['env_steps'], '.3g')} | "
                    f"{_cell(iv['updates'], '.3g')} | {_cell(e['process_min'], '.1f')} |"
                    + (f" {100 * e['table4_P1']['mean']:.1f}% ± {100 * e['table4_P1']['sd']:.1f}% |"
                       if with_table4 else ""))
    return head + "\n".join(rows)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--seeds", nargs="*", type=int, default=[0, 1, 2])
    ap.add_argument("--stages", default="I..IV", help="the stage= of each run (it must include II or IV)")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="more overrides for every run")
    ap.add_argument("--quick", action="store_true", help="16k env steps per stage, 10 eval episodes, seed 0, "
                                                         "README untouched")
    report.add_update_flag(ap)
    ap.add_argument("--out", type=Path, default=None, help="the result file (default: bench/results/<date>-<host>-"
                                                          "time-to-target.json)")
    ap.add_argument("--readme-from", type=Path, default=None, metavar="FILE",
                    help="only rewrite bench/README.md's section from a result file of an earlier run")
    ap.add_argument("--keep", type=Path, default=None, help="keep the run directories here (default: a temp dir)")
    args = ap.parse_args(argv)
    if args.readme_from is not None:
        done = json.loads(args.readme_from.read_text())
        report.write_section("time_to_target", markdown(done, args.readme_from))
        return done
    seeds = [0] if args.quick else args.seeds
    extra = [*(QUICK if args.quick else []), *args.set]
    start = time.perf_counter()
    out = {"date": time.strftime("%Y-%m-%d"), "host": platform.node(), "quick": args.quick,
           "machine": report.machine(), "stages": args.stages, "seeds": seeds, "targets": TARGETS,
           "between": BETWEEN, "variants": {v: VARIANTS[v][1] for v in args.variants}, "extra": extra}
    quick = "-quick" if args.quick else ""
    results = report.home(args.update_readme and not args.quick, "results")
    path = args.out or results / f"{out['date']}-{out['host'] or 'host'}-time-to-target{quick}.json"
    runs: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="time-to-target-") as tmp:
        root = args.keep or Path(tmp)
        root.mkdir(parents=True, exist_ok=True)
        for seed in seeds:  # seed-major: a variant's seeds spread over the session, as the machine's load drifts
            for variant in args.variants:
                runs.append(one_run(variant, seed, args.stages, extra, root))
                r = runs[-1]
                print(f"{variant} seed {seed}: {r['process_s'] / 60:.1f} min; "
                      + "; ".join(f"{k} " + (f"met at {t['minutes']:.1f} min" if t["met"] else "not met")
                                  for k, t in r["targets"].items()), file=sys.stderr, flush=True)
                # after every run, so that a bench stopped part-way keeps the runs it finished
                write_json_atomic(path, {**out, "runs": runs, "summary": aggregate(runs), "complete": False,
                                         "wall_s": time.perf_counter() - start})
    out.update(runs=runs, summary=aggregate(runs), complete=True, wall_s=time.perf_counter() - start)
    write_json_atomic(path, out)
    if args.update_readme and not args.quick:
        report.write_section("time_to_target", markdown(out, path))
    print(json.dumps(out["summary"], indent=1))
    return out


if __name__ == "__main__":
    main()
