"""A chunk's metrics line (metrics.jsonl) from its per-seed metrics, and the watchdog's reading of it:
what in it is not finite, which stops the run (`Diverged`) before that state reaches a checkpoint."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

TIMING_KEYS = ("time_s", "env_steps_per_s", "updates_per_s")  # the parts of a metrics line that vary run to run
COUNT_KEYS = ("env_steps", "updates", "episodes", "collisions_A", "collisions_B", "interventions_A",
              "interventions_B", "nonfinite_params", "nonfinite_obs")


class Diverged(RuntimeError):
    """Training produced a non-finite loss, parameter or observation; the message names the chunk and what."""


def nonfinite(rec: dict) -> list[str]:
    """What in a metrics line is not finite: losses and other means by name; parameters (the whole agent
    state: networks, targets, optimisers, alpha) and transitions (everything the chunk put into the replay
    buffer) by their count of non-finite entries, summed over seeds."""
    bad = [k for k, v in rec.items() if isinstance(v, float) and not math.isfinite(v) and k not in TIMING_KEYS]
    for key, what in (("nonfinite_params", "agent state (networks, targets, optimisers)"),
                      ("nonfinite_obs", "transitions")):
        total = sum(rec["per_seed"][key]) if "per_seed" in rec else rec[key]
        if total:
            bad.append(f"{what} ({int(total)} non-finite entries)")
    return bad


def chunk_record(m: dict, chunk: int, stage: str) -> dict:
    """A metrics.jsonl line from the chunk's per-seed metrics: the values of one seed, or for several
    their mean and, under "per_seed", each seed's. The league's figures are lists, one entry per member."""
    rec = {"chunk": chunk, "stage": stage}
    seeds = len(m["env_steps"])

    def value(x: np.ndarray, count: bool) -> Any:
        if x.ndim:
            return x.astype(int if count else float).tolist()
        return int(x) if count else float(x)

    m = {k: np.asarray(v) for k, v in m.items()}
    counts = {k: k in COUNT_KEYS or v.dtype.kind in "biu" for k, v in m.items()}
    for k, v in m.items():
        one = k == "env_steps" or seeds == 1  # env_steps is the same for all seeds
        rec[k] = value(v[0], counts[k]) if one else value(v.mean(axis=0), False)
    if seeds > 1:
        rec["per_seed"] = {k: [value(x, counts[k]) for x in v] for k, v in m.items() if k != "env_steps"}
    return rec
