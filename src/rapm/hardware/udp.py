"""A robot on the other end of a UDP socket, speaking :mod:`rapm.hardware.protocol`."""

from __future__ import annotations

import math
import secrets
import select
import socket
import struct
import time
from urllib.parse import urlparse

import numpy as np

from ..errors import ParameterError
from . import protocol as P
from .realtime import now_ns
from .robot import Reading, RobotError, RobotInfo

URL_FORM = "must be udp://HOST:PORT with PORT in 1..65535, e.g. udp://127.0.0.1:9870"


def parse_url(url: str) -> tuple[str, int]:
    """``udp://HOST:PORT`` -> ``(host, port)``; the host must resolve (nothing is sent)."""
    if not isinstance(url, str):
        raise ParameterError("--robot", url, URL_FORM)
    try:
        u = urlparse(url)
        port = u.port  # ValueError for a port out of 0..65535 or not a number
    except ValueError:
        raise ParameterError("--robot", url, URL_FORM) from None
    if (
        u.scheme != "udp" or not u.hostname or port is None or not 1 <= port <= 65535
        or u.path not in ("", "/") or u.query or u.fragment or u.username or u.password
    ):  # fmt: skip
        raise ParameterError("--robot", url, URL_FORM)
    try:
        socket.getaddrinfo(u.hostname, port, socket.AF_INET, socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise ParameterError(
            "--robot", url, f"host {u.hostname!r} does not resolve ({exc})"
        ) from None
    return u.hostname, port


def _mono_from_realtime() -> int:
    """``perf_counter_ns() - time_ns()`` now: converts a kernel receive time stamp
    (CLOCK_REALTIME) to the runner's clock."""
    return now_ns() - time.time_ns()


class UdpRobot:
    """The runner's end of the link. ``period`` [s] is requested in HELLO; the robot
    refuses a different one. Only datagrams from the robot's address (the one the
    handshake was sent to) are read; with ``key`` (bytes, :func:`protocol.load_key`)
    every datagram is authenticated both ways (docs/hardware.md, "Authenticity").

    Each reading's ``received_ns`` is the kernel's receive time stamp of its datagram
    (``SO_TIMESTAMPNS``), converted to ``perf_counter_ns``: when it arrived, not when
    the runner read it."""

    def __init__(
        self, url: str, period: float, connect_timeout: float = 1.0, key: bytes | None = None
    ):
        self.address = parse_url(url)
        self.period = float(period)
        self.connect_timeout = float(connect_timeout)
        self.key = key
        self.peer = (socket.gethostbyname(self.address[0]), self.address[1])
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1" if self.peer[0].startswith("127.") else "0.0.0.0", 0))
        self.sock.setblocking(False)
        self._stamps = hasattr(socket, "SO_TIMESTAMPNS")
        if self._stamps:
            try:
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_TIMESTAMPNS, 1)
            except OSError:
                self._stamps = False
        self.session = 0
        self.info: RobotInfo | None = None
        self._last_seq: int | None = None
        self._cmd_seq = 0
        self._nonce = secrets.randbits(32) or 1
        self.drive_reported = False  # the robot's STATEs carry a CiA 402-style state
        self.bring_up: list[str] = []  # the drive states seen while enabling
        self.counts = {
            "states": 0, "stale_or_duplicate": 0, "bad": 0, "commands": 0, "foreign": 0,
            "unauthenticated": 0,
        }  # fmt: skip

    # ----------------------------------------------------------- plumbing
    def _send(self, data: bytes) -> None:
        try:
            self.sock.sendto(P.sign(data, self.key), self.address)
        except OSError as exc:  # e.g. ECONNREFUSED reported from an earlier datagram
            self.counts.setdefault("send_errors", 0)
            self.counts["send_errors"] += 1
            self._send_error = exc

    def _recv(self):
        """``(message, arrival_ns)`` of the next datagram from the robot (authenticated
        if a key is set), or None; others are counted and dropped."""
        while True:
            try:
                if self._stamps:
                    data, anc, _flags, addr = self.sock.recvmsg(
                        P.MAX_DATAGRAM + 1, socket.CMSG_SPACE(16)
                    )
                else:
                    data, addr = self.sock.recvfrom(P.MAX_DATAGRAM + 1)
                    anc = ()
            except (BlockingIOError, InterruptedError):
                return None
            except ConnectionRefusedError:
                return None
            arrival = None
            for level, kind, raw in anc:
                if level == socket.SOL_SOCKET and kind == socket.SO_TIMESTAMPNS and len(raw) >= 16:
                    sec, nsec = struct.unpack("qq", raw[:16])
                    arrival = sec * 1_000_000_000 + nsec + _mono_from_realtime()
            if arrival is None:
                arrival = now_ns()
            if addr[:2] != self.peer:
                self.counts["foreign"] += 1  # not the robot of the handshake: forged or stray
                continue
            try:
                data = P.verify(data, self.key)
            except P.ProtocolError:
                self.counts["unauthenticated"] += 1
                continue
            return data, min(arrival, now_ns())

    def _wait_readable(self, until_ns: int) -> bool:
        rest = (until_ns - now_ns()) * 1e-9
        if rest <= 0:
            return False
        r, _, _ = select.select([self.sock], [], [], rest)
        return bool(r)

    # ----------------------------------------------------------- Robot protocol
    def connect(self) -> RobotInfo:
        deadline = now_ns() + int(self.connect_timeout * 1e9)
        # the HELLO's seq is a nonce the WELCOME echoes (required with a key: a recorded
        # WELCOME replayed is refused)
        msg = P.hello(P.period_ns(self.period), self._nonce)
        next_try = 0
        while now_ns() < deadline:
            if now_ns() >= next_try:
                self._send(msg)
                next_try = now_ns() + 100_000_000
            if not self._wait_readable(min(deadline, next_try)):
                continue
            got = self._recv()
            if got is None:
                continue
            data, _ = got
            try:
                h = P.parse_header(data)
                if h.type != P.WELCOME:
                    continue
                P.check_size(data, h)
                w = P.parse_welcome(data)
            except P.ProtocolError:
                self.counts["bad"] += 1
                continue
            if h.seq != self._nonce and (self.key is not None or h.seq != 0):
                self.counts["stale_or_duplicate"] += 1  # an answer to another HELLO
                continue
            if w.status != P.OK:
                raise RobotError(
                    f"robot {self._url()} refused this runner: "
                    f"{P.STATUS_NAMES.get(w.status, f'status {w.status}')}"
                    + (
                        f" (it runs at {w.period_ns / 1e6:g} ms)"
                        if w.status == P.BAD_PERIOD
                        else ""
                    )
                )
            if w.session == 0:
                raise RobotError(f"robot {self._url()} granted session 0 (not a session)")
            self.session = w.session
            self.info = RobotInfo(
                n=w.n,
                period=w.period_ns * 1e-9,
                torque_limit=tuple(w.torque_limit),
                command_timeout=w.command_timeout_ns * 1e-9,
                name=w.name,
            )
            return self.info
        raise RobotError(
            f"robot {self._url()} did not answer within {self.connect_timeout:g} s "
            "(is `rapm virtual-robot` or the robot running on that port?)"
            + (" (or it has another key)" if self.key is not None else "")
        )

    def _url(self) -> str:
        return f"udp://{self.address[0]}:{self.address[1]}"

    def read(self, until_ns: int) -> Reading | None:
        """The newest new STATE, waiting until ``until_ns`` for one. A STATE of this
        session that is malformed (another joint count than the WELCOME's, a length its
        header does not give) raises :class:`RobotError`: the robot is not speaking the
        protocol."""
        newest = None
        while True:
            got = self._recv()
            if got is None:
                if newest is not None or not self._wait_readable(until_ns):
                    return newest
                continue
            data, t = got
            try:
                h = P.parse_header(data)
            except P.ProtocolError:
                self.counts["bad"] += 1
                continue
            if h.type != P.STATE or h.session != self.session:
                continue
            n = self.info.n if self.info is not None else h.n
            try:
                if h.n != n:
                    raise P.ProtocolError(f"STATE with n = {h.n}, the robot declared {n} joints")
                P.check_size(data, h)
                s = P.parse_state(data, h)
            except P.ProtocolError as exc:
                self.counts["bad"] += 1
                raise RobotError(f"malformed STATE (tick {h.seq}): {exc}") from None
            self.counts["states"] += 1
            if self._last_seq is not None and not P.newer(s.seq, self._last_seq):
                self.counts["stale_or_duplicate"] += 1
                continue
            self._last_seq = s.seq
            newest = Reading(
                seq=s.seq,
                t_robot=s.t_ns * 1e-9,
                qa=s.qa,
                mode=s.mode,
                fault=s.fault,
                applied_seq=s.applied_seq,
                cmd_latency=s.cmd_latency_ns * 1e-9 if s.cmd_latency_ns >= 0 else math.nan,
                received_ns=t,
                t_ns=s.t_ns,
                qe=s.qe,
                dqe=s.dqe,
                drive=s.drive,
                overruns=s.overruns,
            )
            if s.drive:
                self.drive_reported = True

    def write(self, tau, state_seq: int) -> None:
        self._cmd_seq += 1
        self.counts["commands"] += 1
        self._send(P.command(self.session, self._cmd_seq, state_seq, tau))

    def _until_mode(self, kind: int, mode: int, timeout: float) -> Reading | None:
        deadline = now_ns() + int(timeout * 1e9)
        while now_ns() < deadline:
            self._send(P.simple(kind, self.session))
            until = min(deadline, now_ns() + int(4 * self.period * 1e9))
            while now_ns() < until:
                r = self.read(until)
                if r is None:
                    break
                if r.mode == mode or (kind == P.DISABLE and r.mode == P.FAULT):
                    return r  # a faulted robot has its torques off too
                if r.mode == P.FAULT and kind == P.ENABLE:
                    raise RobotError(
                        f"robot reports a fault: {P.FAULT_NAMES.get(r.fault, r.fault)}"
                    )
        return None

    def _until_drive(self, cmd: int, want: int, deadline: int, record=False) -> Reading | None:
        """Send CONTROL ``cmd`` every 4 periods until a STATE shows drive state ``want``
        (a fault raises) or ``deadline`` passes."""
        while now_ns() < deadline:
            self._send(P.control(self.session, cmd))
            until = min(deadline, now_ns() + int(4 * self.period * 1e9))
            while now_ns() < until:
                r = self.read(until)
                if r is None:
                    break
                name = P.DRIVE_NAMES.get(r.drive, str(r.drive))
                if record and (not self.bring_up or self.bring_up[-1] != name):
                    self.bring_up.append(name)
                if r.drive == want:
                    return r
                if r.drive == P.FAULT_STATE:
                    if cmd == P.DISABLE_VOLTAGE:
                        return r  # torques are off in fault too
                    raise RobotError(
                        f"robot reports a fault: {P.FAULT_NAMES.get(r.fault, r.fault)}"
                    )
        return None

    def enable(self, timeout: float = 1.0) -> Reading:
        """ENABLE; with a robot that reports CiA 402-style drive states, the bring-up
        sequence shutdown -> ready to switch on, switch on -> switched on, enable
        operation -> operation enabled, each confirmed by a STATE (:attr:`bring_up`)."""
        if not self.drive_reported:
            r = self._until_mode(P.ENABLE, P.ENABLED, timeout)
            if r is None:
                raise RobotError(f"robot did not confirm ENABLE within {timeout:g} s")
            return r
        deadline = now_ns() + int(timeout * 1e9)
        r = None
        for cmd, want in ((P.SHUTDOWN, P.READY_TO_SWITCH_ON), (P.SWITCH_ON, P.SWITCHED_ON),
                          (P.ENABLE_OPERATION, P.OPERATION_ENABLED)):  # fmt: skip
            r = self._until_drive(cmd, want, deadline, record=True)
            if r is None:
                raise RobotError(
                    f"robot did not confirm ENABLE within {timeout:g} s: no "
                    f"'{P.DRIVE_NAMES[want]}' after '{P.COMMAND_NAMES[cmd]}' (drive states "
                    f"seen: {', '.join(self.bring_up) or 'none'})"
                )
        return r

    def disable(self, timeout: float = 0.05) -> Reading | None:
        if self.drive_reported:
            return self._until_drive(
                P.DISABLE_VOLTAGE, P.SWITCH_ON_DISABLED, now_ns() + int(timeout * 1e9)
            )
        return self._until_mode(P.DISABLE, P.DISABLED, timeout)

    def quick_stop(self) -> None:
        """CONTROL quick stop (sent at once, not confirmed): a robot that reports drive
        states stops with its quick-stop reaction, then disables."""
        if self.drive_reported:
            self._send(P.control(self.session, P.QUICK_STOP))

    def fault_reset(self, timeout: float = 0.2) -> Reading | None:
        """CONTROL fault reset: a robot in fault returns to switch on disabled (the
        reading that shows it, or None)."""
        return self._until_drive(P.FAULT_RESET, P.SWITCH_ON_DISABLED, now_ns() + int(timeout * 1e9))

    def ping(self) -> None:
        """PING naming the newest STATE read (its seq): a robot that measures it reports
        the latency of the PING in its next STATEs while disabled (the round trip)."""
        self._send(P.simple(P.PING, self.session, self._last_seq or 0))

    def close(self) -> None:
        if self.session:
            self._send(P.command(self.session, self._cmd_seq + 1, 0, np.zeros(self.info.n)))
            self._send(P.simple(P.DISABLE, self.session))
            self._send(P.simple(P.BYE, self.session))
            self.session = 0
        self.sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
