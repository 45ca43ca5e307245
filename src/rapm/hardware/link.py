"""What the runner believes of the link: the robot's declaration checked, each reading's
plausibility (tick, robot time, joint count, arrival), the phase lock to the robot's
tick and the link's latency measured before ENABLE (docs/hardware.md, "Freshness and
plausibility" and "The phase lock").

Pure bookkeeping on :class:`~rapm.hardware.robot.Reading` records (no sockets), so that
every rule is tested without a robot.
"""

from __future__ import annotations

import math

import numpy as np

from . import protocol as P
from .realtime import now_ns
from .robot import RefusedToEnable, RobotError
from .safety import SafetyTrip


def _signed(d: int) -> int:
    """A 32-bit sequence difference as a signed integer."""
    d &= 0xFFFFFFFF
    return d - (1 << 32) if d >= 1 << 31 else d


def check_info(info, n: int, Ts: float, model_name: str) -> None:
    """Refuse (:class:`RefusedToEnable`, nothing enabled) a robot whose declaration does
    not match the model and the experiment or is not a usable number: joint count,
    period, a torque limit that is NaN, zero or negative, a command timeout that is
    not a finite positive time."""
    if info.n != n:
        raise RefusedToEnable(f"the robot has {info.n} joints, the model {model_name!r} has {n}")
    if not (isinstance(info.period, float | int) and math.isfinite(info.period)):
        raise RefusedToEnable(f"the robot declares the period {info.period!r}: not a number")
    if abs(info.period - Ts) > 1e-9:
        raise RefusedToEnable(
            f"the robot runs at T_s = {info.period * 1e3:g} ms, the experiment at {Ts * 1e3:g} ms"
        )
    lim = np.asarray(info.torque_limit, dtype=float).reshape(-1)
    if lim.shape != (n,):
        raise RefusedToEnable(f"the robot declares {lim.size} torque limits for {n} joints")
    for j, v in enumerate(lim.tolist()):
        if not v > 0:  # NaN, 0, negative (inf: none declared)
            raise RefusedToEnable(
                f"the robot declares torque limit {v!r} N m on joint {j + 1}: must be > 0 "
                "(or inf, none); not enabled"
            )
    c = info.command_timeout
    if not (isinstance(c, float | int) and math.isfinite(c) and c > 0):
        raise RefusedToEnable(
            f"the robot declares command timeout {c!r} s: must be a finite time > 0 "
            "(its watchdog); not enabled"
        )


class TickTracker:
    """The runner's picture of the robot's tick from the anchor (the reading that
    confirmed ENABLE, or the first one before it): tick ``s0`` is due at ``t0``
    (``perf_counter_ns``), tick ``s`` at ``due(s) = t0 + (s - s0) T_s``.

    :meth:`accept` checks a new reading against the previous one and raises on what a
    working robot and link never do (``refuse``: :class:`RefusedToEnable`, before
    ENABLE; else :class:`SafetyTrip`): a robot clock that stands still or runs backward,
    robot time that differs from the ticks counted by more than ``clock_tolerance``
    T_s, a reading arriving more than ``max_early`` T_s before its tick is due (the tick
    counter jumped ahead), a wrong joint count."""

    def __init__(self, Ts_ns: int, anchor, options, n: int | None = None, refuse=False):
        self.Ts_ns = Ts_ns
        self.s0 = anchor.seq
        self.t0 = anchor.received_ns
        self.last = anchor
        self.s0_overruns = getattr(anchor, "overruns", 0)
        self.n = len(anchor.qa) if n is None else n
        self.clock_ns = options.clock_tolerance * Ts_ns
        self.early_ns = options.max_early * Ts_ns
        self.refuse = refuse
        self._late: list[tuple[int, int]] = []  # (seq, arrival - due) of the newest two
        self.counts = {"ticks_missing": 0, "readings": 1}
        if len(anchor.qa) != self.n:
            self._fail(f"the robot sent {len(anchor.qa)} joint readings, it declared {self.n}")

    def deadline(self, k: int) -> int:
        return self.t0 + k * self.Ts_ns

    def due(self, seq: int) -> int:
        return self.t0 + _signed(seq - self.s0) * self.Ts_ns

    def _fail(self, msg, k=-1, t=math.nan):
        if self.refuse:
            raise RefusedToEnable(msg + " (before ENABLE: nothing was enabled)")
        raise SafetyTrip(msg, k, t)

    def accept(self, r, k: int = -1, t: float = math.nan) -> bool:
        """Whether ``r`` is a new reading (False: older than or the same as the last,
        ignored); raises on an implausible one."""
        last = self.last
        gap = _signed(r.seq - last.seq)
        if gap <= 0:
            return False
        if len(r.qa) != self.n:
            self._fail(f"the robot sent {len(r.qa)} joint readings at tick {r.seq}, it declared "
                       f"{self.n}", k, t)  # fmt: skip
        a = r.received_ns - self.due(r.seq)
        if a < -self.early_ns:
            self._fail(
                f"sequence jump: tick {r.seq} (after {last.seq}) arrived {-a / self.Ts_ns:.3g} "
                f"periods before it was due: the robot's tick counter jumped", k, t,
            )  # fmt: skip
        if r.t_ns and last.t_ns:
            dt = r.t_ns - last.t_ns
            expect = gap * self.Ts_ns
            if dt <= 0:
                self._fail(
                    f"robot clock {'frozen' if dt == 0 else 'running backward'}: tick {r.seq} is "
                    f"stamped {dt / 1e6:+.4g} ms after tick {last.seq}", k, t,
                )  # fmt: skip
            if abs(dt - expect) > self.clock_ns:
                self._fail(
                    f"robot time jump: ticks {last.seq} -> {r.seq} ({gap} ticks, "
                    f"{expect / 1e6:.4g} ms) are stamped {dt / 1e6:.4g} ms apart (tolerance "
                    f"{self.clock_ns / 1e6:.3g} ms)", k, t,
                )  # fmt: skip
        self.counts["ticks_missing"] += gap - 1
        self.counts["readings"] += 1
        self._late = [*self._late[-1:], (r.seq, a)]
        self.last = r
        return True

    def late_shift(self, window_ns: int) -> int:
        """How far the deadlines must move later (ns; 0: not at all): when the two newest
        readings, of consecutive ticks, both arrived more than ``window_ns`` after their
        tick was due, the robot's tick lags the runner's phase (a slip): the returned
        shift puts the deadlines at their arrivals. Clears the history it used."""
        if len(self._late) < 2:
            return 0
        (s1, a1), (s2, a2) = self._late
        if _signed(s2 - s1) != 1 or min(a1, a2) <= window_ns:
            return 0
        self._late = []
        return min(a1, a2)

    def shifted(self, ns: int) -> None:
        """The deadlines moved by ``ns``: forget arrivals measured against the old ones."""
        self.t0 += ns
        self._late = []


def precheck_readings(robot, options, Ts_ns: int, n: int) -> list:
    """``options.precheck_samples`` readings taken with the drives disabled, the lease
    kept with PING after each (a robot that reports it measures the PING's latency), each
    checked by a :class:`TickTracker` (``refuse``): a robot that is enabled or in fault
    already, or whose link is implausible, is refused before ENABLE."""
    want = options.precheck_samples
    got = []
    tracker = None
    wait = max(0.2, 4 * want * Ts_ns * 1e-9)
    deadline = now_ns() + int(wait * 1e9)
    while len(got) < want and now_ns() < deadline:
        r = robot.read(min(deadline, now_ns() + 10 * Ts_ns))
        if r is not None:
            if tracker is None:
                tracker = TickTracker(Ts_ns, r, options, n=n, refuse=True)
                got.append(r)
            elif tracker.accept(r):
                got.append(r)
            if r.mode == P.FAULT:
                raise RefusedToEnable(
                    f"robot in fault: {P.FAULT_NAMES.get(r.fault, r.fault)} (nothing was enabled)"
                )
            if r.mode != P.DISABLED:
                raise RefusedToEnable(
                    f"the robot reports mode {P.MODE_NAMES.get(r.mode, r.mode)} before ENABLE "
                    "(its drives must be disabled when a runner takes it)"
                )
        robot.ping()  # keep the ownership lease
    if len(got) < want:
        raise RefusedToEnable(
            f"the robot sent {len(got)} readings in {wait:g} s, expected {want} (one every "
            f"{Ts_ns / 1e6:g} ms)"
        )
    return got


def check_link(readings, options, Ts_ns: int) -> dict:
    """The link measured before ENABLE: the latency the robot reports for the runner's
    PINGs (a STATE's tick to the PING answering it: the round trip), and the spread of
    the readings' arrival intervals. Refuses (:class:`RefusedToEnable`) a link whose
    median round trip exceeds ``trip_link_latency`` T_s (documented)."""
    lat = np.array([r.cmd_latency for r in readings if math.isfinite(r.cmd_latency)]) * 1e3
    arr = np.diff([r.received_ns for r in readings]) / 1e6
    bound = options.trip_link_latency * Ts_ns / 1e6
    out = {
        "round_trip_ms": None,
        "trip_link_latency_ms": bound,
        "arrival_interval_ms": {
            "p50": float(np.median(arr)) if arr.size else None,
            "max": float(arr.max()) if arr.size else None,
        },
    }
    if lat.size >= 5:
        out["round_trip_ms"] = {
            "count": int(lat.size),
            "p50": float(np.median(lat)),
            "p90": float(np.percentile(lat, 90)),
            "max": float(lat.max()),
        }
        if np.median(lat) > bound:
            raise RefusedToEnable(
                f"the link is too slow: the robot measured the runner's answers arriving "
                f"{np.median(lat):.3g} ms (median of {lat.size}) after their reading's tick "
                f"(> trip_link_latency {options.trip_link_latency:g} T_s = {bound:.3g} ms); "
                "nothing was enabled"
            )
    else:
        out["note"] = (
            "the robot does not report the PING latency: the link's delay was not measured "
            "before ENABLE (it is checked from the commands' latency during the run)"
        )
    return out


__all__ = ["RobotError", "TickTracker", "check_info", "check_link", "precheck_readings"]
