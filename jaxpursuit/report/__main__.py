"""The results CLI: tables and summaries of committed or fresh runs, for the docs' result pages.

    python -m jaxpursuit.report table FILE [table4]         # a run's stages against Tables 2-4 (or Table 4)
    python -m jaxpursuit.report table SEEDS.json controllers  # the seeds' final actors against the controllers
    python -m jaxpursuit.report seeds OUT_DIR RUN_DIR... [level=0.95]   # several seeds as one result, with intervals
                                           # (a RUN_DIR may be BASE+CONTINUATION: a curriculum's init_from run)
    python -m jaxpursuit.report protocols PAPER_DIR LEAGUE_DIR  # the paper beside both protocols' seeds
    python -m jaxpursuit.report standoff RUN OUT.json        # why the last stage's episodes end in standoffs
    python -m jaxpursuit.report variants OUT.json NAME=RUN_DIR[,...] ...   # stage VI trained several ways
    python -m jaxpursuit.report headtohead OUT.json NAME=FILE,... OTHER=FILE,...  # two runs' head to head
    python -m jaxpursuit.report exploit OUT.json FILE...     # final actors against best responses, over seeds
    python -m jaxpursuit.report levers OUT.json STAGE NAME=RUN_DIR[,...] ...  # levers against crashes, over seeds

Run from the repository's root: the tables' result lines name files from there.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path

from jaxpursuit.report import levers, matchups, paper_table, seed_summary, variants

USAGE = __doc__.split("\n\n")[1].strip("\n")


def main(argv: Sequence[str] | None = None) -> object:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(f"usage:\n{USAGE}\n\n{__doc__}")
        raise SystemExit(0)
    command, rest = args[0], args[1:]
    if command == "table" and len(rest) in (1, 2) and rest[1:] in ([], ["table4"], ["controllers"]):
        try:
            text = {"table4": paper_table.table4_table, "controllers": paper_table.controllers_table}.get(
                (rest[1:] or [""])[0], paper_table.generate)(Path(rest[0]))
        except ValueError as e:  # a seeds.json without the league verdicts
            raise SystemExit(f"error: {e}") from None
        print(text)
        return text
    if command == "protocols" and len(rest) == 2:
        text = paper_table.protocols_table(Path(rest[0]), Path(rest[1]))
        print(text)
        return text
    if command == "seeds" and len(rest) >= 2:
        levels = [a for a in rest[1:] if a.startswith("level=")]
        try:
            level = float(levels[-1].partition("=")[2]) if levels else seed_summary.intervals.LEVEL
            result = seed_summary.combine_runs(Path(rest[0]), [Path(p) for p in rest[1:] if p not in levels], level)
        except ValueError as e:  # a level outside (0, 1), or fewer than 2 seeds: one line naming the key
            raise SystemExit(f"error: {e}") from None
    elif command == "standoff" and len(rest) == 2:
        from jaxpursuit.report import standoff  # JAX and the run's actor only here

        result = standoff.standoff_record(rest[0], Path(rest[1]))
    elif command == "variants" and len(rest) >= 2 and all("=" in a for a in rest[1:]):
        runs = dict(a.split("=", 1) for a in rest[1:])
        try:
            result = variants.collect(Path(rest[0]), {k: [Path(p) for p in v.split(",") if p]
                                                      for k, v in runs.items()})
        except ValueError as e:  # runs that differ in VI's settings, or a run without its verdict
            raise SystemExit(f"error: {e}") from None
        print(variants.markdown(result))
        return result
    elif command == "levers" and len(rest) >= 3 and all("=" in a for a in rest[2:]):
        runs = dict(a.split("=", 1) for a in rest[2:])
        try:
            result = levers.collect(Path(rest[0]), rest[1], {k: [Path(p) for p in v.split(",") if p]
                                                           for k, v in runs.items()})
        except ValueError as e:  # fewer than 2 seeds, or a run without the stage's validation record
            raise SystemExit(f"error: {e}") from None
        print(levers.markdown(result))
        return result
    elif (command == "headtohead" and len(rest) >= 2 and all("=" in a for a in rest[1:])) or (
            command == "exploit" and len(rest) >= 2):
        try:
            if command == "headtohead":
                pairs = dict(a.split("=", 1) for a in rest[1:])
                result = matchups.head_to_head(Path(rest[0]), {k: [Path(p) for p in v.split(",") if p]
                                                               for k, v in pairs.items()})
            else:
                result = matchups.exploit(Path(rest[0]), [Path(p) for p in rest[1:]])
        except ValueError as e:  # fewer than 2 seeds, or unpaired records: one line naming the key
            raise SystemExit(f"error: {e}") from None
        print(matchups.markdown(result))
        return result
    else:
        raise SystemExit(f"usage:\n{USAGE}\nbad arguments: {' '.join(args)!r}")
    print(json.dumps(result, indent=1)[:4000])
    return result


if __name__ == "__main__":
    main()
