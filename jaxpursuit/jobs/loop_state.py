"""Where the training host loop stands: saved in every checkpoint's meta, restored on resume."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field


@dataclass
class LoopState:
    """Where the host loop stands, saved in every checkpoint's meta and restored on resume. In a
    checkpoint, timings and compilations are totals over every session so far; during a session
    `Session.totals()` adds the running session's to them."""

    chunk: int = 0  # chunks trained, over all stages
    stage_index: int = 0
    stage_chunks: int = 0  # chunks trained in the current stage
    stages: list[dict] = field(default_factory=list)  # the finished stages' records
    sessions: int = 0  # processes that trained this run (1 + resumes)
    train_s: float = 0.0
    compile_s: float = 0.0
    wall_s: float = 0.0
    compilations: dict[str, int] = field(default_factory=dict)  # XLA's, per program
    # when each finished stage ended: wall seconds since the run began (over all sessions), env steps and
    # updates; kept apart from the stage records, which a resumed run must reproduce exactly
    stage_ends: list[dict] = field(default_factory=list)
    start_env_steps: int = 0  # the counters a curriculum.init_from run starts at (not its throughput)
    start_updates: int = 0

    @classmethod
    def from_meta(cls, meta: dict) -> LoopState:
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in meta.items() if k in known})
