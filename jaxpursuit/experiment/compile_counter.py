"""XLA's compilations of each named program, counted from `jax.monitoring`'s own compile events."""

from __future__ import annotations

import collections
import functools
import threading
from collections.abc import Callable
from typing import Any

import jax

PROGRAMS = ("runner_init", "train_chunk", "evaluate_policy")  # the names XLA's compile events carry
_BACKEND_COMPILE = "/jax/core/compile/backend_compile_duration"
_COMPILE_EVENTS = (_BACKEND_COMPILE, "/jax/core/compile/jaxpr_trace_duration",
                   "/jax/core/compile/jaxpr_to_mlir_module_duration")


class CompileCounter:
    """XLA's compilations of each named program while active, from `jax.monitoring`'s own events (a
    compile served by the persistent compilation cache still builds an executable, and counts).

        with CompileCounter() as counter:
            ...
        counter.counts["train_chunk"], counter.seconds["train_chunk"]
    """

    def __init__(self, names: tuple[str, ...] = PROGRAMS, others: bool = False) -> None:
        self.names, self.others = names, others  # others: count every other program too, by its own name
        self.thread: int | None = None  # the events of the thread that entered it (jax's listeners are global)
        self.counts: collections.Counter[str] = collections.Counter()
        self.seconds: collections.Counter[str] = collections.Counter()

    def _listen(self, event: str, duration: float, **kwargs: Any) -> None:
        if event not in _COMPILE_EVENTS or threading.get_ident() != self.thread:
            return
        name = str(kwargs.get("fun_name", ""))
        name = name[4:-1] if name.startswith("jit(") and name.endswith(")") else name
        if name in self.names or self.others:
            self.seconds[name] += duration  # tracing, lowering and compiling
            if event == _BACKEND_COMPILE:
                self.counts[name] += 1

    def total_seconds(self) -> float:
        return float(sum(self.seconds.values()))

    def __enter__(self) -> CompileCounter:
        self.thread = threading.get_ident()
        jax.monitoring.register_event_duration_secs_listener(self._listen)
        return self

    def __exit__(self, *exc: object) -> None:
        jax.monitoring.unregister_event_duration_listener(self._listen)


def named(fn: Callable, name: str) -> Callable:
    """`fn` under `name`: the name jit gives the program, and so its compile events."""

    @functools.wraps(fn)
    def program(*args: Any) -> Any:
        return fn(*args)

    program.__name__ = program.__qualname__ = name
    return program
