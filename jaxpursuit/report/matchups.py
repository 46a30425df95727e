"""Two players over seeds, both ways: two runs' head to head, and final actors against their best responses.

    python -m jaxpursuit.report headtohead OUT.json NAME=A0.json,A1.json,... OTHER=B0.json,B1.json,...
    python -m jaxpursuit.report exploit OUT.json E0.json E1.json ...

`headtohead` reads the records of `python -m jaxpursuit.evaluate run=RUN_A opponent_run=RUN_B out=FILE`,
one file per seed pair: NAME's files are those where NAME's run played A, OTHER's those where it played B.
`exploit` reads one `evaluate exploit=true` record per seed. Each figure of a player (its P1 as A, P3 as B,
win rate, own collisions, standoffs) is combined over the seeds as `jaxpursuit.report.intervals` does it
(mean, 95% interval, worst seed), and OUT.json holds those beside the records' paths.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

from jaxpursuit.metrics import side
from jaxpursuit.report import intervals
from jaxpursuit.report.tables import share
from jaxpursuit.runs.atomic import write_json_atomic

FIGURES = ("episode_ratio", "win_rate", "collision_rate", "standoff_rate")  # metrics.side's
SIDES = ("as_A", "as_B")


def over_seeds(per_seed: Sequence[dict], level: float = intervals.LEVEL) -> dict:
    """Each of `FIGURES` over the seeds' figures: `intervals.summary`."""
    return {k: intervals.summary([float(f[k]) for f in per_seed], level) for k in FIGURES}


def read(paths: Sequence[Path]) -> list[dict]:
    return [json.loads(Path(p).read_text()) for p in paths]


def head_to_head(out: Path, files: Mapping[str, Sequence[Path]], level: float = intervals.LEVEL) -> dict:
    """Two runs, each as A against the other as B, one record per seed pair (`files`: the two names, each
    with the records where its run played A)."""
    if len(files) != 2:
        raise ValueError(f"headtohead: two players, each NAME=FILE,..., got {len(files)}")
    (first, first_a), (second, second_a) = files.items()
    if len(first_a) != len(second_a):
        raise ValueError(f"headtohead: {first} has {len(first_a)} records as A and {second} {len(second_a)}; "
                         "one per seed pair each way")
    as_a = {first: read(first_a), second: read(second_a)}
    players = {}
    for name, other in ((first, second), (second, first)):
        players[name] = {"as_A": over_seeds([side(r, "A") for r in as_a[name]], level),
                         "as_B": over_seeds([side(r, "B") for r in as_a[other]], level)}
    result = {"command": f"python -m jaxpursuit.report headtohead {out} "
                         + " ".join(f"{n}={','.join(map(str, p))}" for n, p in files.items()),
              "seeds": len(first_a), "level": level, "episodes": as_a[first][0]["episodes"],
              "files": {n: [str(p) for p in ps] for n, ps in files.items()}, "players": players}
    write_json_atomic(Path(out), result)
    return result


def exploit(out: Path, files: Sequence[Path], level: float = intervals.LEVEL) -> dict:
    """Final actors against their best responses, one `evaluate exploit=true` record per seed."""
    records = read(files)
    result = {"command": f"python -m jaxpursuit.report exploit {out} {' '.join(map(str, files))}",
              "seeds": len(records), "level": level, "exploit_steps": records[0]["exploit_steps"],
              "files": [str(p) for p in files], "wall_s": [r["wall_s"] for r in records],
              "players": {"final actor": {"as_A": over_seeds([r["frozen_as_A"] for r in records], level),
                                          "as_B": over_seeds([r["frozen_as_B"] for r in records], level)}}}
    write_json_atomic(Path(out), result)
    return result


def markdown(result: dict) -> str:
    """One row per player and side: each figure's mean [95% interval], and the worst seed's P1 (P3)."""
    rows = ["| player | as | P1 (P3 as B) | worst seed | win | own collisions | standoffs |",
            "|---|---|---:|---:|---:|---:|---:|"]
    for name, sides in result["players"].items():
        for s in SIDES:
            v = sides[s]
            rows.append(f"| {name} | {s[-1]} | {share(v['episode_ratio'])} | {v['episode_ratio']['min']:.0%} | "
                        + " | ".join(share(v[k]) for k in FIGURES[1:]) + " |")
    return "\n".join(rows) + "\n"
