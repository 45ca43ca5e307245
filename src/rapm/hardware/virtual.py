"""A virtual robot: a simulated plant served over UDP in real time.

:class:`VirtualRobot` owns a plant (``RigidPlant`` or ``MujocoPlant`` of the *true*
mechanism a scenario draws, wrapped by the scenario's encoder quantisation) and runs
it on its own clock, in its own process, like a drive: every ``T_s`` it publishes a
STATE and advances the plant by ``T_s`` under the torque it holds (zero-order hold).

When a command takes effect (the scenario's latency):

* ``delay_samples = 0``: the command answering STATE ``j`` takes effect **when it
  arrives**, if it arrives within ``command_window * T_s`` of tick ``j``: the plant is
  integrated under the old torque up to the arrival instant and under the new one from
  there (the measured runner latency is part of the physics). A command arriving later
  takes effect at the next tick.
* ``delay_samples = 1``: every command takes effect at the next tick (a one-sample
  computation delay, as the scenario's ``OneSampleDelay`` in simulation).

No command in time: the last torque is held; after ``command_timeout`` samples
without one the robot faults (torques zero, drives disabled), as a drive's watchdog.
Torques are clipped to the scenario's ``torque_limit`` (the drive's saturation).
"""

from __future__ import annotations

import math
import os
import secrets
import select
import socket
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..simulation.base import PlantFailure
from . import protocol as P
from .faults import Link, LinkFaults, RobotFaults
from .realtime import now_ns, wait_until

NO_LINK_FAULTS = LinkFaults()
NO_ROBOT_FAULTS = RobotFaults()


@dataclass(frozen=True)
class TickFaults:
    """Faults of the robot's tick and clock, from ``at`` [s] after enabling (for tests
    of the runner's plausibility checks and phase lock): ``seq_jump`` ticks added to
    every STATE's seq; ``clock`` ``"freeze"`` (every STATE stamped with the same
    time) or ``"back"`` (stamps 10 periods back); ``phase_step`` [fraction of T_s]:
    the tick grid moves that much later once (a robot that stalled and re-based its
    timer); ``late`` [s]: every STATE leaves that much after its tick (a link that
    became slow)."""

    at: float = 0.0
    seq_jump: int = 0
    clock: str | None = None
    phase_step: float = 0.0
    late: float = 0.0

    def __post_init__(self):
        if not (math.isfinite(self.at) and self.at >= 0):
            raise ParameterError("tick_faults.at", self.at, "must be a time >= 0 [s]")
        if self.clock not in (None, "freeze", "back"):
            raise ParameterError("tick_faults.clock", self.clock, "must be freeze or back")
        if not (math.isfinite(self.phase_step) and 0 <= self.phase_step < 10):
            raise ParameterError("tick_faults.phase_step", self.phase_step, "must be in [0, 10)")
        if not (math.isfinite(self.late) and 0 <= self.late <= 1):
            raise ParameterError("tick_faults.late", self.late, "must be in [0, 1] [s]")

    @property
    def active(self) -> bool:
        return bool(self.seq_jump or self.clock or self.phase_step or self.late)


NO_TICK_FAULTS = TickFaults()


class VirtualRobot:
    """``VirtualRobot(plant, at, period, port)`` serving on ``127.0.0.1:port`` (0: any
    free port, see :attr:`port`)."""

    def __init__(
        self,
        plant,
        at,
        period: float = 0.002,
        port: int = 0,
        host: str = "127.0.0.1",
        delay_samples: int = 0,
        torque_limit: float = math.inf,
        command_window: float = 0.6,
        command_timeout: int = 5,
        lease: float = 1.0,
        truth: bool = True,
        faults_in: LinkFaults = NO_LINK_FAULTS,
        faults_out: LinkFaults = NO_LINK_FAULTS,
        robot_faults: RobotFaults = NO_ROBOT_FAULTS,
        fault_seed: int = 0,
        name: str = "virtual",
        once: bool = False,
        max_idle: float | None = None,
        reset_on_session: bool = True,
        clock_ppm: float = 0.0,
        key: bytes | None = None,
        tick_faults: TickFaults = NO_TICK_FAULTS,
        port_field: str = "port",
    ):
        self.plant = plant
        self.n = plant.n
        self.at = np.asarray(at, dtype=float)
        self.Ts = float(period)
        self.Ts_ns = P.period_ns(period)
        self.delay_samples = int(delay_samples)
        self.torque_limit = np.broadcast_to(np.asarray(torque_limit, float), (self.n,)).copy()
        self.window_ns = int(command_window * self.Ts_ns)
        self.command_timeout = int(command_timeout)
        self.lease_ns = int(lease * 1e9)
        self.truth = truth
        s_in, s_out = np.random.SeedSequence(fault_seed).spawn(2)
        self.link_in = Link(faults_in, s_in)
        self.link_out = Link(faults_out, s_out)
        self.faults = robot_faults
        self.name = name
        self.once = once
        self.max_idle_ns = None if max_idle is None else int(max_idle * 1e9)
        self.reset_on_session = reset_on_session
        # its crystal: ticks every Ts of its own clock, (1 + ppm 1e-6) Ts of real time
        self.tick_ns = self.Ts_ns * (1.0 + clock_ppm * 1e-6)
        self.key = key
        self.tick_faults = tick_faults
        self._phase_ns = 0  # added to the tick grid by a phase_step fault
        self._tf_on = None  # robot time at which the tick faults started
        self._late_sum = self._late_n = self._late_max = 0
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, port))
        except OSError as exc:
            self.sock.close()
            raise ParameterError(
                port_field, port, f"cannot serve on {host}: {exc.strerror} (in use by another "
                "program? 0 picks a free port)",
            ) from None  # fmt: skip
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.owner = None
        self.session = 0
        self.mode = P.DISABLED
        self.drive = P.SWITCH_ON_DISABLED
        self.fault = P.NO_FAULT
        self.tau = np.zeros(self.n)
        self.applied_seq = 0
        self.cmd_latency_ns = -1
        self._newest_seq = None  # newest accepted command seq
        self._pending = None  # (seq, state_seq, tau, arrival_ns) not yet applied
        self._frozen = None
        self._done = False
        self.stats = dict.fromkeys(
            (
                "sessions",
                "refused",
                "enabled",
                "commands",
                "commands_ignored",
                "late_commands",
                "timeouts",
                "overruns",
                "ticks",
                "bad_datagrams",
                "bad_version",
                "controls_ignored",
                "drive_transitions",
            ),
            0,
        )
        self.warm_up()

    def warm_up(self) -> None:
        """Call everything a tick calls on the plant once (compiling it on a first run),
        then put the plant back at :attr:`at` at rest: a robot answers from its first tick,
        and a compilation inside :meth:`serve` (under ``SCHED_FIFO``) would stall its core
        for seconds."""
        zeros = np.zeros(self.n)
        self.plant.reset(self.at, np.zeros(len(self.at)))
        try:
            self.plant.advance(zeros, self.Ts)
            self.plant.advance(zeros, 0.5 * self.Ts)  # a command inside the sample
            self.plant.measure()
            self.plant.state()
        except PlantFailure:
            pass  # reported by the first tick that meets it
        self.plant.reset(self.at, np.zeros(len(self.at)))

    # ------------------------------------------------------------- messages
    def _sendto(self, data: bytes, addr) -> None:
        try:
            self.sock.sendto(P.sign(data, self.key), addr)
        except OSError:
            pass

    def _send_out(self, data: bytes, now: int, at: int | None = None) -> None:
        """Send ``data`` through the impaired link (held until ``at`` if given)."""
        self.link_out.put(data, now if at is None else at)
        for d in self.link_out.due(now):
            self._sendto(d, self.owner)

    def _receive(self, now: int) -> None:
        while True:
            try:
                data, addr = self.sock.recvfrom(P.MAX_DATAGRAM + 1)
            except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                break
            self.link_in.put((data, addr), now)
        for data, addr in self.link_in.due(now):
            self._handle(data, addr, now)
        if self.owner is not None:
            for d in self.link_out.due(now):
                self._sendto(d, self.owner)

    def _release(self) -> None:
        self.owner = None
        self.session = 0
        self.mode, self.drive = P.DISABLED, P.SWITCH_ON_DISABLED
        self.tau = np.zeros(self.n)
        self._pending = None
        if self.once:
            self._done = True

    def _handle(self, data: bytes, addr, now: int) -> None:
        try:
            data = P.verify(data, self.key)
            h = P.parse_header(data)
            P.check_size(data, h)
        except P.ProtocolError:
            self.stats["bad_datagrams"] += 1
            if len(data) >= 8 and data[:4] == P.HEADER.pack(P.MAGIC, 0, 0, 0, 0, 0, 0)[:4]:
                if data[4] != P.VERSION and data[5] == P.HELLO:  # answered, as specified
                    self.stats["bad_version"] += 1
                    w = P.Welcome(P.BAD_VERSION, 0, self.n, self.Ts_ns, 0, self.name,
                                  tuple(self.torque_limit.tolist()))  # fmt: skip
                    self._sendto(P.welcome(w, int.from_bytes(data[12:16], "little")), addr)
            return
        if h.type == P.HELLO:
            self._hello(data, addr, now)
            return
        if addr != self.owner or h.session != self.session or self.session == 0:
            return
        self._heard = now
        if h.type == P.ENABLE:  # the shortcut to operation enabled
            if self.drive in (P.SWITCH_ON_DISABLED, P.READY_TO_SWITCH_ON, P.SWITCHED_ON):
                self._to(P.OPERATION_ENABLED)
        elif h.type == P.DISABLE:  # the shortcut to switch on disabled (disable voltage)
            if self.drive != P.FAULT_STATE:
                self._to(P.SWITCH_ON_DISABLED)
            self.tau = np.zeros(self.n)  # in FAULT too: it stays FAULT, torques zero
            self._pending = None
        elif h.type == P.CONTROL:
            cmd = P.parse_control(data)
            nxt = P.TRANSITIONS.get((self.drive, cmd))
            if nxt is None:
                self.stats["controls_ignored"] += 1
            else:
                if cmd == P.FAULT_RESET:
                    self.fault = P.NO_FAULT
                self._to(nxt)
        elif h.type == P.PING:
            if self.mode != P.ENABLED and h.seq:
                # the latency of the PING answering STATE h.seq (its tick to this arrival):
                # the round trip a runner measures before ENABLE
                sent = self._r0 + self._phase_ns + round(h.seq * self.tick_ns)
                self.cmd_latency_ns = now - sent if 0 <= now - sent < 2**31 else -1
        elif h.type == P.BYE:
            self._release()
        elif h.type == P.COMMAND:
            try:
                state_seq, tau = P.parse_command(data, h)
            except P.ProtocolError:
                return
            if self.mode != P.ENABLED or h.n != self.n:
                self.stats["commands_ignored"] += 1
                return
            if self._newest_seq is not None and not P.newer(h.seq, self._newest_seq):
                self.stats["commands_ignored"] += 1  # duplicate or reordered: older
                return
            if not np.all(np.isfinite(tau)):
                self._fault(P.BAD_COMMAND)
                return
            self._newest_seq = h.seq
            self._pending = (
                h.seq,
                state_seq,
                np.clip(tau, -self.torque_limit, self.torque_limit),
                now,
            )
            self.stats["commands"] += 1

    def _hello(self, data, addr, now) -> None:
        try:
            want = P.parse_hello(data)
        except P.ProtocolError:
            return
        h_seq = P.parse_header(data).seq  # the runner's nonce, echoed
        status, session = P.OK, 0
        if self.owner is not None and addr != self.owner:
            status = P.BUSY
        elif want not in (0, self.Ts_ns):
            status = P.BAD_PERIOD
        elif self.owner is None:
            self.owner = addr
            self.session = secrets.randbits(31) + 1
            self.mode, self.drive, self.fault = P.DISABLED, P.SWITCH_ON_DISABLED, P.NO_FAULT
            self.tau = np.zeros(self.n)
            self._newest_seq = None
            self._pending = None
            self.applied_seq, self.cmd_latency_ns = 0, -1
            self.stats["sessions"] += 1
            if self.reset_on_session:
                self.plant.reset(self.at, np.zeros(len(self.at)))
        if status == P.OK:
            session = self.session
            self._heard = now
        else:
            self.stats["refused"] += 1
        w = P.Welcome(
            status, session, self.n, self.Ts_ns, self.command_timeout * self.Ts_ns,
            self.name, tuple(self.torque_limit.tolist()),
        )  # fmt: skip
        self._sendto(P.welcome(w, h_seq), addr)

    def _fault(self, code: int) -> None:
        self.drive, self.mode = P.FAULT_STATE, P.FAULT
        self.fault = code
        self.tau = np.zeros(self.n)
        self._pending = None

    def _to(self, drive: int) -> None:
        """Enter the CiA 402-style state ``drive``: torques zero outside operation
        enabled; entering it starts the command watchdog and the fault clocks."""
        if drive == P.OPERATION_ENABLED and self.drive != P.OPERATION_ENABLED:
            self._last_cmd_tick = self._tick
            self._enabled_tick = self._tick
            self._frozen = None
            self.cmd_latency_ns = -1  # the PINGs' latency no longer
            self.stats["enabled"] += 1
        if drive != P.OPERATION_ENABLED:
            self._pending = None
        self.tau = np.zeros(self.n)
        self.drive, self.mode = drive, P.mode_of(drive)
        self.stats["drive_transitions"] += 1

    # ------------------------------------------------------------- the clock
    def _service(self, until: int, stop_on_pending: bool = False) -> None:
        """Serve the socket and the links until ``until`` (``perf_counter_ns``); with
        ``stop_on_pending``, return as soon as a command is waiting."""
        spin = 200_000
        while True:
            self._receive(now_ns())
            if stop_on_pending and self._pending is not None:
                return
            t = now_ns()
            if t >= until:
                return
            nxt = until if stop_on_pending else until - spin
            for q in (self.link_in.next_release_ns(), self.link_out.next_release_ns()):
                if q is not None:
                    nxt = min(nxt, q)
            if nxt > t:
                select.select([self.sock], [], [], (nxt - t) * 1e-9)
            elif not stop_on_pending:
                wait_until(until, spin)

    def _measure(self) -> np.ndarray:
        qa = np.array(self.plant.measure(), dtype=float)
        f = self.faults
        if f.offset is not None:
            qa[f.offset[0] - 1] += f.offset[1]
        if f.freeze is not None and self.mode == P.ENABLED:
            j, t_f = f.freeze
            if (self._tick - self._enabled_tick) * self.Ts >= t_f:
                if self._frozen is None:
                    self._frozen = qa[j - 1]
                qa[j - 1] = self._frozen
        return qa

    def _advance(self, tau, duration_ns: int) -> None:
        if duration_ns <= 1000:
            return
        try:
            self.plant.advance(tau if self.mode == P.ENABLED else np.zeros(self.n),
                               duration_ns * 1e-9)  # fmt: skip
        except PlantFailure:
            self._fault(P.PLANT_FAILURE)
            self.plant.reset(self.at, np.zeros(len(self.at)))

    def _apply_pending(self, tick_ns: int, effective_ns: int) -> None:
        seq, state_seq, tau, arrival = self._pending
        self._pending = None
        self.tau = tau
        self.applied_seq = seq
        # when the state it answers went out (its tick)
        sent = self._r0 + self._phase_ns + round(state_seq * self.tick_ns)
        self.cmd_latency_ns = arrival - sent if 0 <= arrival - sent < 2**31 else -1
        self._last_cmd_tick = self._tick

    def tick(self, j: int, R: int) -> None:
        """Tick ``j`` at ``R``: publish the state, then advance the plant one sample."""
        self._tick = j
        self.stats["ticks"] += 1
        self._receive(R)
        if self._pending is not None:  # arrived since the last window: from this tick
            if self.delay_samples == 0:
                self.stats["late_commands"] += 1
            self._apply_pending(R, R)
        if self.mode == P.ENABLED:
            if self.faults.die_after is not None and (
                (j - self._enabled_tick) * self.Ts >= self.faults.die_after
            ):
                os._exit(3)  # a power cut: no last word
            if j - self._last_cmd_tick > self.command_timeout:
                self.stats["timeouts"] += 1
                self._fault(P.COMMAND_TIMEOUT)
        if self.owner is not None and R - self._heard > self.lease_ns:
            self._release()
        if self.owner is not None:
            qa = self._measure()
            qe = dqe = None
            if self.truth:
                qe, dqe = self.plant.state()
            stamp = self._r0 + j * self.Ts_ns  # its own clock
            seq = j
            tf = self.tick_faults
            if tf.active and self.mode == P.ENABLED and (j - self._enabled_tick) * self.Ts >= tf.at:
                if self._tf_on is None:  # the fault starts now
                    self._tf_on = stamp
                    self._phase_ns += round(tf.phase_step * self.Ts_ns)
                seq = j + tf.seq_jump
                if tf.clock == "freeze":
                    stamp = self._tf_on
                elif tf.clock == "back":
                    stamp -= 10 * self.Ts_ns
            s = P.State(seq, stamp, self.mode, self.fault, self.applied_seq,
                        int(self.cmd_latency_ns), qa, qe, dqe, self.drive,
                        self.stats["overruns"] & 0xFF)  # fmt: skip
            if self.drive == P.QUICK_STOP_ACTIVE:  # torques were zeroed: the stop is done
                self._to(P.SWITCH_ON_DISABLED)
            sent = now_ns()
            late = round(tf.late * 1e9) if self._tf_on is not None else 0
            self._send_out(P.state(self.session, s), sent, sent + late)
            self._late_sum += sent - R  # how late after its nominal tick a STATE leaves
            self._late_n += 1
            self._late_max = max(self._late_max, sent - R)
        if self.delay_samples == 1 or self.mode != P.ENABLED:
            self._advance(self.tau, self.Ts_ns)
            return
        self._service(R + self.window_ns, stop_on_pending=True)
        if self._pending is not None:
            a = min(max(self._pending[3], R), R + self.Ts_ns)
            old = self.tau
            self._advance(old, a - R)
            self._apply_pending(R, a)
            self._advance(self.tau, R + self.Ts_ns - a)
        else:
            self._advance(self.tau, self.Ts_ns)

    def serve(self, stop=lambda: False) -> dict:
        """Run until ``stop()`` is true, or after one session if ``once``, or after
        ``max_idle`` [s] without an owner; returns :attr:`stats`."""
        self._tick = 0
        self._heard = now_ns()
        self._last_cmd_tick = self._enabled_tick = 0
        r0 = self._r0 = now_ns()
        idle_since = r0
        j = 0
        while not (stop() or self._done):
            R = r0 + self._phase_ns + round(j * self.tick_ns)
            self._service(R)
            self.tick(j, R)
            j += 1
            late = now_ns() - (r0 + self._phase_ns + round(j * self.tick_ns))
            if late > self.Ts_ns:  # fell behind by whole samples: keep the plant in real time
                skip = late // self.Ts_ns
                self.stats["overruns"] += 1
                self._advance(self.tau, skip * self.Ts_ns)
                j += skip
            if self.owner is not None:
                idle_since = now_ns()
            elif self.max_idle_ns is not None and now_ns() - idle_since > self.max_idle_ns:
                break
        self.sock.close()
        late = {
            "state_late_mean_us": self._late_sum / max(self._late_n, 1) / 1e3,
            "state_late_max_us": self._late_max / 1e3,
        }
        return dict(self.stats, **late, link_in=self.link_in.counts, link_out=self.link_out.counts)
