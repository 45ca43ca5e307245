"""Faults a virtual robot injects to test a runner: a lossy link, a frozen or
mis-offset encoder, sudden death.

:class:`Link` impairs one direction of the UDP link: each datagram put in comes out
(:meth:`Link.due`) dropped, delayed, duplicated or swapped with the next one, with
probabilities drawn from its own seeded generator (so a test sees the same pattern
for the same packet order).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..faults.records import Fault


def _prob(field, v):
    if not (isinstance(v, (int, float)) and 0 <= v <= 1):
        raise ParameterError(field, v, "must be a probability in [0, 1]")


@dataclass(frozen=True)
class LinkFaults:
    """Per-datagram impairments of one direction: ``drop``, ``duplicate``, ``reorder``
    probabilities; ``delay`` [s] added to every datagram plus ``jitter`` [s] uniform."""

    drop: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    delay: float = 0.0
    jitter: float = 0.0

    def __post_init__(self):
        for f in ("drop", "duplicate", "reorder"):
            _prob(f"faults.{f}", getattr(self, f))
        for f in ("delay", "jitter"):
            v = getattr(self, f)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= 1):
                raise ParameterError(f"faults.{f}", v, "must be a number in [0, 1] [s]")

    @property
    def active(self) -> bool:
        return any((self.drop, self.duplicate, self.reorder, self.delay, self.jitter))


@dataclass(frozen=True)
class RobotFaults:
    """Faults of the machine itself, in the vocabulary of the fault registry
    (:mod:`rapm.faults.kinds`; :meth:`faults` gives the records). ``freeze = (joint,
    time)``: from ``time`` [s] after enabling, encoder ``joint`` (1-based) repeats its
    reading (``encoder_frozen``); ``offset = (joint, angle)``: encoder ``joint`` reads
    ``angle`` [rad] too much, a commissioning error (``encoder_bias`` from the start);
    ``die_after`` [s] after enabling the robot process exits without a word
    (``robot_dies``). Each is checked as its kind checks a fault (a finite bias, a time
    >= 0, a joint >= 1), naming the field."""

    freeze: tuple | None = None
    offset: tuple | None = None
    die_after: float | None = None

    def __post_init__(self):
        self.faults()

    def faults(self) -> tuple[Fault, ...]:
        """The faults as registry records (:class:`~rapm.faults.records.Fault`)."""
        out = []
        for name, kind, make in (
            ("freeze", "encoder_frozen", lambda k, v: Fault(k, chain=v[0], start=v[1])),
            ("offset", "encoder_bias", lambda k, v: Fault(k, chain=v[0], magnitude=v[1], start=0)),
            ("die_after", "robot_dies", lambda k, v: Fault(k, start=v)),
        ):
            v = getattr(self, name)
            if v is None:
                continue
            try:
                if name != "die_after" and len(v) != 2:
                    raise ValueError
                out.append(make(kind, v))
            except ParameterError as exc:
                what = exc.field.removeprefix("fault.").replace("chain", "joint")
                raise ParameterError(
                    name, v, f"as an {kind} fault, its {what} {exc.allowed}"
                ) from None
            except (TypeError, ValueError):
                raise ParameterError(name, v, "must be a pair (joint, value)") from None
        return tuple(out)


class Link:
    """One impaired direction: ``put(datagram, now_ns)``, then ``due(now_ns)`` returns
    the datagrams to deliver by then, in delivery order; ``next_release_ns()`` when the
    next held one is due (or None)."""

    def __init__(self, faults: LinkFaults, seed: int = 0):
        self.faults = faults
        self.rng = np.random.default_rng(seed)
        self._queue: list[tuple[int, int, bytes]] = []  # (release_ns, order, data)
        self._held: bytes | None = None  # waiting to be swapped with the next one
        self._order = 0
        self.counts = {"in": 0, "dropped": 0, "duplicated": 0, "reordered": 0}

    def _push(self, data: bytes, now_ns: int) -> None:
        f = self.faults
        d = f.delay + (f.jitter * self.rng.random() if f.jitter else 0.0)
        self._order += 1
        self._queue.append((now_ns + int(d * 1e9), self._order, data))

    def put(self, data: bytes, now_ns: int) -> None:
        f = self.faults
        self.counts["in"] += 1
        if not f.active:
            self._push(data, now_ns)
            return
        r = self.rng.random(3)
        if r[0] < f.drop:
            self.counts["dropped"] += 1
            return
        copies = 2 if r[1] < f.duplicate else 1
        if copies == 2:
            self.counts["duplicated"] += 1
        if self._held is None and r[2] < f.reorder:
            self._held = data  # goes out after the next datagram
            self.counts["reordered"] += 1
            return
        for _ in range(copies):
            self._push(data, now_ns)
        if self._held is not None:
            held, self._held = self._held, None
            self._push(held, now_ns)

    def next_release_ns(self) -> int | None:
        return min(q[0] for q in self._queue) if self._queue else None

    def due(self, now_ns: int) -> list[bytes]:
        if not self._queue:
            return []
        ready = sorted(q for q in self._queue if q[0] <= now_ns)
        if ready:
            self._queue = [q for q in self._queue if q[0] > now_ns]
        return [q[2] for q in ready]
