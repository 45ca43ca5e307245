"""The real-time runner: any controller against any robot at ``T_s``, on absolute
deadlines, through the safety layer.

Sample ``k`` has the deadline ``D_k = t0 + k T_s`` (``perf_counter_ns``) and belongs to
the robot's tick ``s0 + k``: ``t0`` is the arrival (kernel receive time stamp) of the
reading that confirmed ENABLE, tick ``s0``. At ``D_k`` the runner

1. takes the newest reading and waits (up to ``state_wait * T_s`` past ``D_k``) for the
   reading of this sample's tick if only older ones came; each new reading is checked for
   plausibility (:class:`~rapm.hardware.link.TickTracker`: sequence jumps, robot clock,
   joint count). If the tick's reading did not come, the law gets the last two readings
   extrapolated at constant rate to that tick (a repeated reading would look like a
   sudden stop to a law's velocity estimate), and the sample counts as stale; the
   safety layer's watchdog trips after ``stale_samples`` stale samples in a row;
2. runs :class:`~rapm.hardware.safety.SafetyLayer` (which runs the law) and sends the
   torques;
3. logs the sample (after sending, off the critical path).

**Phase lock.** Two consecutive ticks' readings arriving after the window move ``t0``
later to their arrival; readings waiting more than ``realign_early * T_s`` before the
deadline for 3 samples move it earlier: each move is a *slip*, counted and judged by
the timing verdict. ``track_phase`` (opt-in) also follows a drifting clock smoothly.

**Miss policy.** A sample whose command leaves later than ``miss_budget * T_s`` after
its deadline is a *missed deadline*: the robot holds the previous torque until the late
one arrives (zero-order hold); ``max_missed`` misses in a row trip the safety layer.
A runner that wakes late (it stalled) still runs every sample, in order, at once: the
law is never skipped, and each sample gets the reading of its own tick (interpolated
between the last two readings if newer ones already came), so a law's internal state
(observers, backward differences) stays consistent.

On a trip, a robot fault, a signal or the end: torques zero, drives disabled, the
robot released, the log closed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError
from ..mechanism import Mechanism
from ..simulation.result import RunResult
from ..trajectories import Trajectory
from . import protocol as P
from .link import TickTracker, check_info, check_link, precheck_readings
from .platform_safety import safety_layer_class
from .realtime import DEFAULT_SPIN_NS, now_ns, realtime, wait_until
from .robot import RefusedToEnable, RobotError
from .safety import SafetyLimits, SafetyTrip

#: Commands in a row the robot measured later than ``max_link_latency`` that trip the
#: run (a slower first sample or a stall is not a late link; 10 is 20 ms at 2 ms).
LATE_LINK_SAMPLES = 10

#: How long the runner waits for the robot to confirm ENABLE [s] (no torque is sent
#: before): generous, since a robot may still be starting up when the runner connects.
ENABLE_TIMEOUT_S = 1.0


def _wrap(d):
    return (d + np.pi) % (2 * np.pi) - np.pi


def _signed(d: int) -> int:
    """A 32-bit sequence difference as a signed integer."""
    d &= 0xFFFFFFFF
    return d - (1 << 32) if d >= 1 << 31 else d


#: Runner statuses.
COMPLETED, TRIPPED, INTERRUPTED = "completed", "tripped", "interrupted"


@dataclass
class HardwareRun:
    """A finished hardware run: the series as a :class:`RunResult` (``qe`` is the
    robot's truth if it is simulated, else the least-squares FK estimate), the
    per-sample timing arrays [ns], the status and why the run stopped."""

    result: RunResult
    status: str
    reason: str
    timing: dict
    precheck: dict
    robot: dict
    realtime: dict
    truth: bool
    link: dict = field(default_factory=dict)
    options: RunnerOptions | None = None

    def timing_report(self) -> dict:
        """The JSON-ready timing summary (:func:`~rapm.hardware.timing.timing_report`)
        with the link's counts, as ``rapm run`` writes it into ``timing.json``."""
        from .timing import timing_report

        o = self.options or RunnerOptions()
        Ts = self.result.sample_time
        rep = timing_report(self.timing, Ts, o.miss_budget, o.max_link_latency)
        rep["robot_ticks_missing"] = int(self.link.get("ticks_missing", 0))
        rep["robot_overruns"] = int(self.link.get("robot_overruns", 0))
        rep["readings_ignored_old"] = int(self.link.get("stale_or_duplicate", 0)) + int(
            self.link.get("ignored_old", 0)
        )
        rep["datagrams_foreign"] = int(self.link.get("foreign", 0))
        rep["datagrams_unauthenticated"] = int(self.link.get("unauthenticated", 0))
        return rep

    def verdict(self) -> dict:
        """``{"within_bounds", "exceeded"}`` of the timing against ``options.bounds``."""
        from .timing import timing_verdict

        return timing_verdict(self.timing_report(), (self.options or RunnerOptions()).bounds)


@dataclass(frozen=True)
class TimingBounds:
    """The documented bounds of a run's timing verdict (docs/hardware.md, "Verdicts"):
    a run that completes beyond one of them is *completed, timing out of bounds*
    (``rapm run`` exit 4). Fractions of the run's samples, and a count of slips."""

    missed_fraction: float = 0.001  # missed deadlines
    stale_fraction: float = 0.01  # samples without the reading of their tick
    late_link_fraction: float = 0.01  # commands the robot saw later than max_link_latency
    slips: int = 0  # re-alignments of the runner's phase to the robot's tick

    def __post_init__(self):
        for f in ("missed_fraction", "stale_fraction", "late_link_fraction"):
            v = getattr(self, f)
            if not (isinstance(v, (int, float)) and 0 <= v <= 1):
                raise ParameterError(f"bounds.{f}", v, "must be a fraction in [0, 1]")
        if isinstance(self.slips, bool) or not isinstance(self.slips, int) or self.slips < 0:
            raise ParameterError("bounds.slips", self.slips, "must be an integer >= 0")


@dataclass(frozen=True)
class RunnerOptions:
    """``state_wait``, ``miss_budget``: fractions of ``T_s``; ``precheck_samples``
    readings are checked before enabling; ``cpu``: pin the runner to this CPU;
    ``fifo``: try SCHED_FIFO; ``spin`` [s] before each deadline; ``track_phase``: follow
    a robot clock that drifts against the runner's (off by default: on one host there is
    no drift, and the estimator is newer than the measurements in BENCHMARKS.md).

    The link's plausibility (docs/hardware.md, "Freshness and plausibility"):
    ``max_link_latency`` [T_s]: the largest latency the robot may report from a STATE's
    tick to the arrival of the command answering it in a run within its timing bounds
    (beyond it the command acts at least a sample late: counted, a timing verdict);
    ``trip_link_latency`` [T_s]: a median PING round trip above it before ENABLE is
    refused, and ``LATE_LINK_SAMPLES`` commands in a row above it trip the run;
    ``clock_tolerance`` [T_s]: how far the robot's time stamps may differ from its tick
    count times T_s; ``max_early`` [T_s]: a reading arriving earlier than its tick is due
    by more than this is a sequence jump; ``realign_early`` [T_s]: readings waiting this
    long before the runner's deadline for 3 samples re-align the phase earlier.
    ``bounds``: the run's :class:`TimingBounds`."""

    state_wait: float = 0.4
    miss_budget: float = 0.5
    precheck_samples: int = 20
    cpu: int | None = None
    fifo: bool = True
    spin: float = DEFAULT_SPIN_NS * 1e-9
    track_phase: bool = False
    max_link_latency: float = 1.0
    trip_link_latency: float = 2.5
    clock_tolerance: float = 0.25
    max_early: float = 2.0
    realign_early: float = 0.25
    bounds: TimingBounds = field(default_factory=lambda: TimingBounds())

    def __post_init__(self):
        for f in ("state_wait", "miss_budget", "clock_tolerance", "realign_early"):
            v = getattr(self, f)
            if not (isinstance(v, (int, float)) and 0 < v <= 1):
                raise ParameterError(f"runner.{f}", v, "must be in (0, 1] (a fraction of T_s)")
        for f in ("max_link_latency", "trip_link_latency", "max_early"):
            v = getattr(self, f)
            if not (isinstance(v, (int, float)) and 0 < v <= 100):
                raise ParameterError(f"runner.{f}", v, "must be in (0, 100] (periods T_s)")
        v = self.precheck_samples
        if isinstance(v, bool) or not isinstance(v, int) or not 5 <= v <= 10000:
            raise ParameterError("runner.precheck_samples", v, "must be an integer in 5..10000")


def run_on_robot(
    robot,
    controller,
    model: Mechanism,
    trajectory: Trajectory,
    sample_time: float,
    duration: float | None = None,
    limits: SafetyLimits | None = None,
    log=None,
    stop=lambda: None,
    options: RunnerOptions | None = None,
    progress=None,
) -> HardwareRun:
    """Drive ``robot`` with ``controller`` (any law of the controller protocol) along
    ``trajectory`` for ``duration`` [s] (default: the trajectory's).

    ``stop()`` returning a string (e.g. ``"SIGINT"``) ends the run safely, status
    ``interrupted``. ``log``: a :class:`~rapm.hardware.log.SampleLog` or None. Raises
    :class:`RobotError` (and its :class:`RefusedToEnable`) if the robot refuses, does
    not match the model, or fails the pre-enable checks -- torques were then never
    enabled.
    """
    options = options or RunnerOptions()
    Ts = float(sample_time)
    if not (math.isfinite(Ts) and 0 < Ts <= 0.1):
        raise ParameterError("sample_time", sample_time, "must be a number in (0, 0.1] [s]")
    T = trajectory.duration if duration is None else float(duration)
    if not (math.isfinite(T) and T > 0):
        raise ParameterError("duration", duration, "must be a finite number > 0 [s]")
    N = round(T / Ts)
    Ts_ns = round(Ts * 1e9)
    n = model.n
    limits = limits or SafetyLimits()

    # everything compiled and allocated before the robot is touched: build the safety
    # layer and call the law once on the nominal start (reset again before the run)
    m = getattr(model, "task_dim", 2)  # the task dimension: 2 (a point), 3 (a platform)
    safety = safety_layer_class(model)(controller, model, trajectory, Ts, limits, N + 1)
    safety.warm_up()

    info = robot.connect()
    try:
        check_info(info, n, Ts, model.name)
        safety.limit_torque(np.asarray(info.torque_limit, float))  # the drives' own, if lower

        # ---- before enabling: the readings must match the mechanism file, the link fast
        got = precheck_readings(robot, options, Ts_ns, n)
        pre = safety.precheck([r.qa for r in got])
        pre["link"] = check_link(got, options, Ts_ns)
        truth = got[-1].qe is not None
        if truth and len(got[-1].qe) != m:
            raise RefusedToEnable(
                f"the robot sends a true state of {len(got[-1].qe)} task coordinates, the "
                f"mechanism file {model.name!r} has {m}"
            )
        why = stop()
        if why:
            raise RobotError(f"interrupted by {why} before enabling (nothing was enabled)")
    except BaseException:
        robot.close()
        raise

    # ---- buffers (allocated once)
    qa = np.full((N + 1, n), np.nan)
    tau = np.full((N + 1, n), np.nan)
    qe = np.full((N + 1, m), np.nan)
    dqe = np.full((N + 1, m), np.nan)
    qe_hat = np.full((N + 1, m), np.nan)
    inc = np.full((N + 1, n), np.nan)
    tm = {
        k: np.full(N + 1, np.nan)
        for k in ("wake", "arrival", "latency", "robot_latency", "fresh", "missed", "seq",
                  "behind", "age", "slip")
    }  # fmt: skip
    t_grid = np.arange(N + 1) * Ts
    zeros = np.zeros(n)
    status, reason = COMPLETED, ""
    last_k = -1
    spin_ns = int(options.spin * 1e9)
    wait_ns = int(options.state_wait * Ts_ns)
    budget_ns = int(options.miss_budget * Ts_ns)
    track_ns = Ts_ns // 20 if options.track_phase else 0
    link_ns = options.max_link_latency * Ts_ns
    trip_link_ns = options.trip_link_latency * Ts_ns
    early_ns = int(options.realign_early * Ts_ns)
    counts = {"slips": 0, "ignored_old": 0, "late_link": 0}

    last = ticks = None
    if log is not None and hasattr(log, "start"):
        log.start()  # the log exists from here: the robot passed every check before ENABLE
    rt = realtime(cpu=options.cpu, fifo=options.fifo)
    with rt as setup:
        try:
            # the reading that confirmed ENABLE is the anchor (sample 0): the law's first
            # command goes out now (the drive's watchdog counts from its ENABLE), not a
            # sample later
            try:
                anchor = robot.enable(timeout=ENABLE_TIMEOUT_S)
            except RobotError as exc:
                robot.write(zeros, 0)
                robot.disable(timeout=0.05)
                raise RefusedToEnable(f"{exc} (no torque was sent)") from None
            if anchor is None or anchor.mode != P.ENABLED:
                raise RefusedToEnable("the robot did not confirm ENABLE (no torque was sent)")
            ticks = TickTracker(Ts_ns, anchor, options)
            safety.reset(anchor.qa)
            safety.prepare()  # the law's first step costs what the others do
            last, prev = anchor, None
            misses = late_link = 0
            judged = None  # the reading whose robot-measured latency was judged last
            used_early = 0  # samples in a row whose reading waited > realign_early
            for k in range(N + 1):
                t = t_grid[k]
                why = stop()
                if why:
                    status, reason = INTERRUPTED, f"interrupted by {why}"
                    break
                target = ticks.s0 + k
                slip = 0
                while True:
                    D = ticks.deadline(k)
                    if k == 0:
                        wake = now_ns()
                        break
                    wake = wait_until(D, spin_ns)
                    # the newest reading, waiting (up to state_wait past D) for this tick's
                    while _signed(target - last.seq) > 0:
                        r = robot.read(D + wait_ns)
                        if r is None:
                            break
                        if not ticks.accept(r, k, t):
                            counts["ignored_old"] += 1
                            continue
                        prev, last = last, r
                        if r.mode != P.ENABLED:
                            raise RobotError(
                                f"the robot is {'in fault' if r.mode == P.FAULT else 'disabled'}"
                                + (f": {P.FAULT_NAMES.get(r.fault)}" if r.mode == P.FAULT else "")
                                + f" (sample {k}, t = {t:.4f} s)"
                            )
                    # the phase lock: two ticks in a row arrived after the window -> the
                    # runner's deadlines are early against the robot's tick: move them
                    # to the arrivals and wait again for this tick's reading
                    shift = ticks.late_shift(wait_ns)
                    if shift and not slip and _signed(target - last.seq) > 0:
                        ticks.shifted(shift)
                        slip = shift
                        counts["slips"] += 1
                        continue
                    break
                # the reading for this sample's tick s0 + k, from the last two readings:
                # extrapolated if it has not come (a repeated reading would look like a
                # sudden stop to a law's velocity estimate), interpolated if the runner is
                # catching up after a stall (the law sees every sample, in order)
                off = _signed(target - last.seq)
                a = last.received_ns - ticks.due(last.seq)  # its arrival vs its tick's deadline
                if off == 0:
                    if track_ns:
                        # phase tracking (opt-in): follow a drifting clock by a fifth of the
                        # (true, time-stamped) arrival error, clipped to T_s / 20
                        ticks.t0 += int(0.2 * max(-track_ns, min(track_ns, a)))
                    used_early = used_early + 1 if a < -early_ns else 0
                    if used_early >= 3:  # readings waited in the buffer: deadlines late
                        ticks.shifted(a)
                        slip = a
                        counts["slips"] += 1
                        used_early = 0
                fresh = off <= 0
                safety.watch(fresh, k, t)
                lat = last.cmd_latency * 1e9
                if last.seq != judged:  # each reading's report once (nan, unknown: not late)
                    judged = last.seq
                    late_link = late_link + 1 if lat > trip_link_ns else 0
                    if lat > link_ns:
                        counts["late_link"] += 1
                if late_link >= LATE_LINK_SAMPLES:
                    raise SafetyTrip(
                        f"late link: the robot measured {late_link} commands in a row arriving "
                        f"{lat / 1e6:.3g} ms after their reading's tick (> trip_link_latency "
                        f"{options.trip_link_latency:g} T_s = {trip_link_ns / 1e6:.3g} ms)",
                        k,
                        t,
                    )
                if off == 0 or prev is None or prev.seq == last.seq:
                    q_use = last.qa
                else:
                    span = _signed(last.seq - prev.seq)
                    q_use = last.qa + (max(off, -span) / span) * _wrap(last.qa - prev.qa)
                u = safety.step(k, t, q_use)
                robot.write(u, last.seq)
                sent = now_ns()
                missed = sent - D > budget_ns
                misses = misses + 1 if missed else 0
                # bookkeeping, after the command left
                qa[k], tau[k] = q_use, u
                qe_hat[k] = safety.qe_hat
                inc[k] = safety.last_inconsistency
                if last.qe is not None:
                    qe[k], dqe[k] = last.qe, last.dqe
                tm["wake"][k] = wake - D
                tm["arrival"][k] = last.received_ns - D
                tm["latency"][k] = sent - D
                tm["robot_latency"][k] = lat
                tm["fresh"][k] = fresh
                tm["missed"][k] = missed
                tm["seq"][k] = last.seq
                tm["behind"][k] = off  # ticks the reading used was older than this sample
                tm["age"][k] = sent - last.received_ns  # the reading's age when its torque left
                tm["slip"][k] = slip
                last_k = k
                if log is not None:
                    log.row(t, q_use, u, k, last.seq, fresh, missed, (wake - D) / 1e3,
                            (last.received_ns - D) / 1e3, (sent - D) / 1e3,
                            lat / 1e3)  # fmt: skip
                if misses >= limits.max_missed:
                    raise SafetyTrip(f"missed {misses} deadlines in a row", k, t)
                if progress is not None:
                    progress(1)
        except SafetyTrip as trip:
            robot.write(zeros, last.seq if last is not None else 0)
            if hasattr(robot, "quick_stop"):
                robot.quick_stop()  # a drive's quick-stop reaction, where it has one
            status, reason = TRIPPED, f"safety trip: {trip}"
        except RefusedToEnable:
            if log is not None and hasattr(log, "discard"):
                log.discard()
            robot.close()
            raise
        except RobotError as exc:
            robot.write(zeros, 0)
            status, reason = TRIPPED, f"robot: {exc}"
        except BaseException:
            robot.write(zeros, 0)
            robot.disable(timeout=0.05)
            robot.close()
            raise
        robot.write(zeros, 0)
        final = robot.disable(timeout=0.05)
    if ticks is not None:  # the robot's own overruns during the run (its counter, mod 256)
        counts["robot_overruns"] = (ticks.last.overruns - ticks.s0_overruns) % 256
    link = {**getattr(robot, "counts", {}), **counts, **(ticks.counts if ticks else {})}
    robot.close()
    keep = slice(0, last_k + 1)
    if not truth:
        qe[keep] = qe_hat[keep]
    qe_d, dqe_d, _ = trajectory.evaluate(t_grid)
    res = RunResult(
        controller=getattr(controller, "name", type(controller).__name__),
        t=t_grid[keep],
        qa=qa[keep],
        qa_d=safety.qa_d[keep],
        qe=qe[keep],
        dqe=dqe[keep],
        qe_d=qe_d[keep],
        dqe_d=dqe_d[keep],
        tau=tau[keep],
        inconsistency=inc[keep],
        qe_hat=qe_hat[keep],
        closure_residual=np.full(last_k + 1, np.nan),  # not measured
        stable=status == COMPLETED,
        failure=reason,
        sample_time=Ts,
        settings=safety.settings(),
    )
    return HardwareRun(
        result=res,
        status=status,
        reason=reason,
        timing={k: v[keep] for k, v in tm.items()},
        precheck=pre,
        robot={
            "name": info.name,
            "n": info.n,
            "period_s": info.period,
            "torque_limit_Nm": list(info.torque_limit),
            "command_timeout_s": info.command_timeout,
            "disabled_at_end": final is not None,
            "bring_up": list(getattr(robot, "bring_up", [])),
        },
        realtime=setup.as_dict(),
        truth=truth,
        link=link,
        options=options,
    )
