"""The evaluation CLI: the paper's performance indexes (30)-(33) of a run's actor (`jaxpursuit.metrics`).

    python -m jaxpursuit.evaluate run=runs/<name> episodes=100 [checkpoint=<step>] [seed=<n>]
    python -m jaxpursuit.evaluate run=runs/<name> b_mix=[0,0,1,0] scene=IV   # another opponent / obstacles
    python -m jaxpursuit.evaluate run=RUN_A opponent_run=RUN_B episodes=100 out=FILE   # head to head
    python -m jaxpursuit.evaluate run=runs/<name> plots=true   # + figures of the first episodes
    python -m jaxpursuit.evaluate matrix=true run=runs/<name> extra=runs/<baseline>   # cross-play
    python -m jaxpursuit.evaluate run=runs/<name> league=true   # the final actor against every controller
    python -m jaxpursuit.evaluate run=runs/<name> split=validation   # to select on: validation episodes
    python -m jaxpursuit.evaluate run=runs/<name> exploit=true [exploit_steps=1000000]   # a best response
    python -m jaxpursuit.evaluate run=runs/<name> shield=true   # raw and with the safety filter, side by side
    python -m jaxpursuit.evaluate run=runs/<name> crashes=true   # a table and a picture of every crash
    python -m jaxpursuit.evaluate run=runs/<name> start_check=true out=<file>   # from starts with a way out

The record goes to `out` when given, else to runs/<name>/evaluate/eval.json (the evaluation's own folder:
training's files, its eval.json included, are never written over). `run=` also takes a policy directory,
and `run=shipped` the policy shipped in the package (A after stage=all with the previous default, seed 0);
their record and plots go to runs/policy-<policy name>/, a name that no training run gets by default (and
refused where one lives). `plots=true` writes the trajectory and time-series figures of the first `plot_episodes` (3)
evaluation episodes, an animation of the first and the learning curve into runs/<name>/evaluate/plots/
(with `out`: next to it, in <out stem>_plots/). `league=true` plays the final actor
against each classical controller as A and as B and prints one table of P1, win, draw and loss rates,
collisions and standoffs (runs/<name>/league/league.{json,md}, or into the directory `out`).
`exploit=true` trains a fresh learner from scratch against the final actor, frozen, for `exploit_steps` env
steps in the final stage's game, and plays the two both ways (runs/<name>/exploit/exploit.json, its metrics
and learning curve; `jaxpursuit.jobs.exploit`).
Every evaluation plays the run's test episodes (`eval.seed`, `eval.episodes`: what is reported) unless
`split=validation` asks for its validation episodes (`eval.validation_seed`, `eval.validation_episodes`:
what a choice between runs, variants or checkpoints reads); `seed=` and `episodes=` set the split's own.
`shield=true` plays the same episodes twice, the raw policy and the policy through the safety filter
(`jaxpursuit.env.shield`: an action with no certified way out, a backup maneuver that keeps clear of every
obstacle and wall for good, is replaced by the nearest of a grid's actions that has one),
and reports both with the filter's intervention rate: for one evaluation A's filter (the record's
"shielded"; written to evaluate/shield/eval.json unless `out`), with league=true the final actor's as A
and as B (league/shield/), with matrix=true every player's (matrix/shield/). The filter's horizon and
mode are the run's env.shield_horizon and env.shield_mode. `start_check=true out=<path>` plays the same
episodes from starts that each have a certified way out (env.start_check: a car whose drawn start has
none turns, or slows, to one that has), and writes its record to `out` alone. `crashes=true` records
every episode of the final actor (seed 0) and writes one row per crash of A or B (what they were doing, the speed, the
obstacle, the lidar's nearest return a second before, whether a safe action existed then and at the last
step: `jaxpursuit.report.crashes`) and a picture of each crash's last 3 s into
runs/<name>/evaluate/crashes/ (with shield=true, through A's filter: crashes/shield/).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from jaxpursuit import config
from jaxpursuit.config import ConfigError, arguments
from jaxpursuit.jobs import crossplay, eval_record
from jaxpursuit.report import tables
from jaxpursuit.runs.checkpoint import CheckpointError

USAGE = ("usage: python -m jaxpursuit.evaluate run=runs/<name> [episodes=100] [checkpoint=<step>] [seed=<n>] "
         "[b_mix=[<straight>,<circle>,<random>,<policy>]] [scene=<stage>] [opponent_run=runs/<other> out=<file.json>] "
         "[plots=true [plot_episodes=3]] | matrix=true [run=...] [extra=<run>,...] [episodes=100] [out=<dir>] | "
         "league=true run=... [episodes=100] [out=<dir>] | exploit=true run=... [exploit_steps=1000000] [out=<dir>]; "
         "crashes=true run=... [episodes=100] [b_mix=...] [scene=<stage>] [out=<dir>]; "
         "any of them [split=test|validation], all but exploit [shield=true] [start_check=true out=<path>]")


def parse(argv: Sequence[str] | None) -> dict[str, str]:
    out = arguments.parse(argv, ("run", "episodes", "checkpoint", "seed", "b_mix", "scene", "opponent_run", "out",
                                 "plots", "plot_episodes", "matrix", "extra", "league", "split", "exploit",
                                 "exploit_steps", "shield", "crashes", "start_check"), USAGE,
                          ints=("episodes", "checkpoint", "seed", "exploit_steps"), doc=__doc__)
    for flag in ("matrix", "league", "exploit", "shield", "crashes", "start_check"):
        if out.get(flag, "false") not in ("true", "false"):
            raise SystemExit(f"{flag}: true or false, got {out[flag]!r}")
    if out.get("split", config.TEST) not in config.SPLITS:
        raise SystemExit(f"split: one of {list(config.SPLITS)} (test: what is reported; validation: what "
                         f"selects), got {out['split']!r}")
    if out.get("start_check") == "true" and "out" not in out:
        raise SystemExit("start_check: needs out=<path> (its record would replace the drawn starts' one)")
    if out.get("exploit") == "true":
        clash = sorted(set(out) - {"exploit", "exploit_steps", "run", "episodes", "seed", "out", "split"})
        if clash:
            raise SystemExit(f"{clash[0]}: not with exploit=true (it takes run, exploit_steps, episodes, seed, out, "
                             "split)")
        if "run" not in out:
            raise SystemExit("run: required with exploit=true (a run directory, a policy directory or shipped)")
        if int(out.get("exploit_steps", 1)) < 1:
            raise SystemExit(f"exploit_steps: must be >= 1 (the best response's budget in env steps), got "
                             f"{out['exploit_steps']}")
        return out
    if "exploit_steps" in out:
        raise SystemExit("exploit_steps: only with exploit=true")
    if out.get("crashes") == "true":
        allowed = {"crashes", "run", "episodes", "seed", "b_mix", "scene", "out", "split", "shield", "start_check"}
        clash = sorted(set(out) - allowed)
        if clash:
            raise SystemExit(f"{clash[0]}: not with crashes=true (it takes {', '.join(sorted(allowed - {'crashes'}))})")
        if "run" not in out:
            raise SystemExit("run: required with crashes=true (a run directory, a policy directory or shipped)")
        return out
    if out.get("league") == "true":
        clash = sorted(set(out) - {"league", "run", "episodes", "seed", "out", "split", "shield", "start_check"})
        if clash:
            raise SystemExit(f"{clash[0]}: not with league=true (it takes run, episodes, seed, out, split, shield, "
                             "start_check)")
        if "run" not in out:
            raise SystemExit("run: required with league=true (a run directory, a policy directory or shipped)")
        return out
    if out.get("matrix") == "true":
        clash = sorted(set(out) - {"matrix", "run", "extra", "episodes", "seed", "out", "split", "shield",
                                   "start_check"})
        if clash:
            raise SystemExit(f"{clash[0]}: not with matrix=true (it takes run, extra, episodes, seed, out, split, "
                             "shield, start_check)")
        return out
    if "extra" in out:
        raise SystemExit("extra: only with matrix=true")
    if "run" not in out:
        raise SystemExit("run: required (the run directory, e.g. run=runs/stageI-seed0)")
    if "opponent_run" in out and "out" not in out:
        raise SystemExit("opponent_run needs out: the head-to-head record is written to out")
    if "opponent_run" in out and "b_mix" in out:
        raise SystemExit("b_mix: not with opponent_run (there B is always opponent_run's actor)")
    if out.get("plots", "false") not in ("true", "false"):
        raise SystemExit(f"plots: true or false, got {out['plots']!r}")
    if not out.get("plot_episodes", "1").isdigit() or int(out.get("plot_episodes", "1")) < 1:
        raise SystemExit(f"plot_episodes: a whole number >= 1, got {out['plot_episodes']!r}")
    return out


def main(argv: Sequence[str] | None = None) -> dict:
    args = parse(argv)
    split = args.get("split", config.TEST)
    prefix = "" if split == config.TEST else "validation_"  # seed= and episodes= set the split's own
    overrides = [f"eval.{prefix if k != 'scene' else ''}{k}={args[k]}" for k in ("episodes", "seed", "scene")
                 if k in args]
    if "b_mix" in args:  # train's spelling, eval.b_mix=[...]; the bare list of earlier releases, with a notice
        b_mix = args["b_mix"]
        if not b_mix.startswith("["):
            print(f"note: b_mix={b_mix} is now b_mix=[{b_mix}] (as train's eval.b_mix); the bare form goes in the "
                  "next release", file=sys.stderr)
            b_mix = f"[{b_mix}]"
        overrides.append(f"eval.b_mix={b_mix}")
    if args.get("start_check") == "true":  # every car's start with a certified way out (env.start_check)
        overrides.append("env.start_check=true")
    out = Path(args["out"]) if "out" in args else None
    shield = args.get("shield") == "true"
    try:
        if args.get("exploit") == "true":
            from jaxpursuit.jobs import exploit  # the training job's modules only here

            record = exploit.exploit_run(args["run"], overrides, out, int(args.get("exploit_steps",
                                                                                exploit.EXPLOIT_STEPS)), split)
            print(tables.exploit_markdown(record))
            return record
        if args.get("crashes") == "true":
            from jaxpursuit.jobs import crash_report  # matplotlib only here

            record = crash_report.crash_run(args["run"], overrides, out, split, shield)
            print((Path(record["out"]) / "crashes.md").read_text())
            print(f"written to {record['out']}/crashes.{{json,md}} and {len(record.get('pictures', []))} pictures")
            return record
        if args.get("league") == "true":
            record = crossplay.league_verdict(args["run"], overrides, out, split, shield)
            print(tables.verdict_markdown(record))
            print(f"written to {record['out']}/league.{{json,md}} ({record['compilations']} compilation(s), "
                  "XLA's count)")
            return record
        if args.get("matrix") == "true":
            extra = [Path(p) for p in args["extra"].split(",") if p] if args.get("extra") else []
            record = crossplay.run_matrix(args.get("run", "shipped"), extra, overrides, out, split, shield)
            print(tables.matrix_markdown(record))
            print(f"cross-play: {len(record['players'])} players, {len(record['players']) ** 2} pairings, "
                  f"{record['compilations']} compilation(s) (XLA's count); written to "
                  f"{record['out']}/matrix.{{json,md,png}}")
            return record
        record = eval_record.evaluate_run(
            args["run"], overrides, int(args["checkpoint"]) if "checkpoint" in args else None,
            args.get("opponent_run"), out, int(args.get("plot_episodes", 3)) if args.get("plots") == "true" else 0,
            split, shield)
    except ConfigError as e:
        raise SystemExit(f"config error: {e}") from None
    except CheckpointError as e:
        raise SystemExit(f"checkpoint error: {e}") from None
    print(tables.format_record(record))
    if "plots" in record:
        print(f"plots: {len(record['plots'])} files in {Path(record['plots'][0]).parent}")
    return record


if __name__ == "__main__":
    main()
