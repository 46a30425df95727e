"""The training CLI: `key=value` overrides -> config -> `jaxpursuit.jobs.host_loop.run`.

    python -m jaxpursuit.train stage=all                       # the curriculum I -> VI (Table 1)
    python -m jaxpursuit.train stage=I train.num_envs=64 seed=3 run.name=demo env.k1=2.0
    python -m jaxpursuit.train run.name=demo resume=true
    python -m jaxpursuit.train --help                          # every key, its default and meaning
    python -m jaxpursuit.train stage=all print_config=true     # the resolved config; trains nothing
    python -m jaxpursuit.train run.name=demo overwrite=true    # replace runs/demo's files with a fresh run

Writes runs/<name>/: config.yaml, metrics.jsonl (a line per chunk), checkpoints/, stage_checkpoints/,
results.json/md (the stage records, like the paper's Tables 2-4), plots/learning_curve.png, summary.json.
Bad input stops with one line naming the key, before anything compiles.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path

from jaxpursuit import config
from jaxpursuit.config import ConfigError, keys
from jaxpursuit.experiment import parallel
from jaxpursuit.jobs import eval_record, host_loop
from jaxpursuit.report import tables
from jaxpursuit.runs.checkpoint import CheckpointError

USAGE = "usage: python -m jaxpursuit.train [key=value ...] [print_config=true] [overwrite=true] [--help]"
PRINT_CONFIG, OVERWRITE = "print_config", "overwrite"


def switch(argv: list[str], name: str) -> tuple[bool, list[str]]:
    """(whether `name=true` is given, the other arguments): a switch of this CLI, not a config key."""
    given = [a for a in argv if a.split("=", 1)[0] == name]
    if any(a.split("=", 1)[1:] not in (["true"], ["false"]) for a in given):
        raise SystemExit(f"config error: {name}: true or false, got {given[-1]!r}")
    return bool(given) and given[-1].endswith("=true"), [a for a in argv if a not in given]


def main(argv: Sequence[str] | None = None) -> dict:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--help" in argv or "-h" in argv:
        print(keys.help_text(USAGE))
        raise SystemExit(0)
    shown, argv = switch(argv, PRINT_CONFIG)
    overwrite, argv = switch(argv, OVERWRITE)
    try:
        if shown:  # validated as for training, then printed: nothing runs
            print(config.to_yaml(config.training_config(argv)), end="")
            return {}
        cfg = config.training_config(argv, join=parallel.initialize)
        if overwrite and cfg.resume:
            raise ConfigError("overwrite: overwrite=true discards the run that resume=true would continue; pass one")
        if overwrite:
            eval_record.clear_for_overwrite(Path(cfg.run.dir) / cfg.run.name, cfg.dist.num_processes)
        summary = host_loop.run(cfg)
    except ConfigError as e:  # also those found once the run directory is read (run.name taken, init_from)
        raise SystemExit(f"config error: {e}") from None
    except host_loop.Diverged as e:
        raise SystemExit(f"diverged: {e}") from None
    except CheckpointError as e:
        raise SystemExit(f"checkpoint error: {e}") from None
    if summary["interrupted"]:  # the user asked to stop: a checkpoint holds the chunk reached; exit 0
        print(f"{summary['interrupted']}: stopped after chunk {summary['chunks']}, checkpoint saved in "
              f"{Path(cfg.run.dir) / cfg.run.name / 'checkpoints'}. Resume with: python -m jaxpursuit.train "
              f"run.dir={cfg.run.dir} run.name={cfg.run.name} resume=true", file=sys.stderr)
        return summary
    if summary["stages"]:  # the stage records laid out like the paper's Tables 2-4
        print(tables.results_markdown(summary["stages"]), end="")
    print(json.dumps({k: v for k, v in summary.items() if k != "stages"}))
    return summary


if __name__ == "__main__":
    main()
