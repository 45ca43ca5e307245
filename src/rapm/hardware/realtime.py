"""Keeping time in Python: absolute deadlines, sleep-then-spin, and the process
settings that make a 1-2 ms loop dependable (garbage collector off, CPU affinity,
SCHED_FIFO where permitted).

Deadlines are absolute instants of ``time.perf_counter_ns()`` (CLOCK_MONOTONIC on
Linux), ``t0 + k T_s``, so lateness never accumulates (no drift). :func:`wait_until`
sleeps to ``spin_ns`` before the deadline (the kernel's wake-up is late by 50-100 us
on a loaded machine) and spins for the rest.
"""

from __future__ import annotations

import gc
import os
import time
from dataclasses import dataclass, field

#: Default spin window before a deadline [ns]: sleep until then, spin for the rest.
DEFAULT_SPIN_NS = 300_000

now_ns = time.perf_counter_ns


def wait_until(deadline_ns: int, spin_ns: int = DEFAULT_SPIN_NS) -> int:
    """Block until ``perf_counter_ns() >= deadline_ns``; returns the wake-up instant."""
    t = now_ns()
    rest = deadline_ns - t - spin_ns
    if rest > 0:
        time.sleep(rest * 1e-9)
    t = now_ns()
    while t < deadline_ns:
        t = now_ns()
    return t


@dataclass
class RealtimeSetup:
    """What :func:`realtime` obtained (reported with every timing result)."""

    gc_disabled: bool = False
    affinity: list | None = None
    scheduler: str = "SCHED_OTHER"
    notes: list = field(default_factory=list)

    def as_dict(self) -> dict:
        return {
            "gc_disabled": self.gc_disabled,
            "affinity": self.affinity,
            "scheduler": self.scheduler,
            "notes": list(self.notes),
        }


class realtime:
    """Context manager: ``gc.collect(); gc.freeze(); gc.disable()``, optionally pin to
    ``cpu`` and try ``SCHED_FIFO`` at ``priority``; everything is restored on exit.
    Refusals (no permission, no such CPU) are recorded in :attr:`setup`, never raised."""

    def __init__(self, cpu: int | None = None, fifo: bool = True, priority: int = 50):
        self.cpu = cpu
        self.fifo = fifo
        self.priority = priority
        self.setup = RealtimeSetup()

    def __enter__(self) -> RealtimeSetup:
        s = self.setup
        self._gc = gc.isenabled()
        gc.collect()
        gc.freeze()
        gc.disable()
        s.gc_disabled = True
        self._aff = None
        if hasattr(os, "sched_getaffinity"):
            self._aff = os.sched_getaffinity(0)
            if self.cpu is not None:
                try:
                    os.sched_setaffinity(0, {int(self.cpu)})
                except OSError as exc:
                    s.notes.append(f"sched_setaffinity({self.cpu}) refused: {exc.strerror}")
            s.affinity = sorted(os.sched_getaffinity(0))
        self._sched = None
        if self.fifo and hasattr(os, "SCHED_FIFO"):
            try:
                self._sched = (os.sched_getscheduler(0), os.sched_getparam(0))
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.priority))
                s.scheduler = f"SCHED_FIFO {self.priority}"
            except OSError as exc:
                self._sched = None
                s.notes.append(f"SCHED_FIFO refused ({exc.strerror}): running SCHED_OTHER")
        return s

    def __exit__(self, *exc) -> None:
        if self._sched is not None:
            try:
                os.sched_setscheduler(0, self._sched[0], self._sched[1])
            except OSError:
                pass
        if self._aff is not None and self.cpu is not None:
            try:
                os.sched_setaffinity(0, self._aff)
            except OSError:
                pass
        gc.unfreeze()
        if self._gc:
            gc.enable()
