"""Stopping a run at a chunk boundary: SIGINT and SIGTERM ask, the host loop saves and stops, and over
several processes all of them agree."""

from __future__ import annotations

import signal
import sys
import threading

import jax
import numpy as np


class StopSignals:
    """Once installed (in the main thread), SIGINT and SIGTERM ask the run to stop at the next chunk
    boundary instead of killing it; the first one puts the previous handlers back, so a second one acts
    at once (Ctrl-C twice: KeyboardInterrupt, leaving the last complete checkpoint)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.received: str | None = None
        self.previous: dict = {}

    def install(self) -> None:
        if threading.current_thread() is threading.main_thread():  # elsewhere Python refuses handlers
            self.previous = {s: signal.signal(s, self.handle) for s in self.SIGNALS}

    def restore(self) -> None:
        for s, handler in self.previous.items():
            signal.signal(s, handler)
        self.previous = {}

    def handle(self, signum: int, frame: object) -> None:
        self.received = signal.Signals(signum).name
        self.restore()
        print(f"\n{self.received}: saving a checkpoint after this chunk, then stopping (again: stop at once)",
              file=sys.stderr)

    def requested(self) -> bool:
        """Whether to stop now; over several processes, whether any of them was signalled (all agree,
        so that none waits in a collective for the others)."""
        asked = self.received is not None
        if jax.process_count() > 1:
            from jax.experimental import multihost_utils

            asked = bool(np.any(multihost_utils.process_allgather(np.int32(asked))))
        return asked
