"""A robot on the other end of a UDP socket, speaking :mod:`rapm.hardware.protocol`."""

from __future__ import annotations

import math
import select
import socket
from urllib.parse import urlparse

import numpy as np

from ..errors import ParameterError
from . import protocol as P
from .realtime import now_ns
from .robot import Reading, RobotError, RobotInfo


def parse_url(url: str) -> tuple[str, int]:
    """``udp://HOST:PORT`` -> ``(host, port)``."""
    u = urlparse(url)
    if u.scheme != "udp" or not u.hostname or u.port is None:
        raise ParameterError("--robot", url, "must be udp://HOST:PORT, e.g. udp://127.0.0.1:9870")
    return u.hostname, u.port


class UdpRobot:
    """The runner's end of the link. ``period`` [s] is requested in HELLO; the robot
    refuses a different one."""

    def __init__(self, url: str, period: float, connect_timeout: float = 1.0):
        self.address = parse_url(url)
        self.period = float(period)
        self.connect_timeout = float(connect_timeout)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("0.0.0.0" if self.address[0] != "127.0.0.1" else "127.0.0.1", 0))
        self.sock.setblocking(False)
        self.session = 0
        self.info: RobotInfo | None = None
        self._last_seq: int | None = None
        self._cmd_seq = 0
        self.counts = {"states": 0, "stale_or_duplicate": 0, "bad": 0, "commands": 0}

    # ----------------------------------------------------------- plumbing
    def _send(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self.address)
        except OSError as exc:  # e.g. ECONNREFUSED reported from an earlier datagram
            self.counts.setdefault("send_errors", 0)
            self.counts["send_errors"] += 1
            self._send_error = exc

    def _recv(self):
        try:
            data, _addr = self.sock.recvfrom(2048)
        except (BlockingIOError, InterruptedError):
            return None
        except ConnectionRefusedError:
            return None
        return data

    def _wait_readable(self, until_ns: int) -> bool:
        rest = (until_ns - now_ns()) * 1e-9
        if rest <= 0:
            return False
        r, _, _ = select.select([self.sock], [], [], rest)
        return bool(r)

    # ----------------------------------------------------------- Robot protocol
    def connect(self) -> RobotInfo:
        deadline = now_ns() + int(self.connect_timeout * 1e9)
        msg = P.hello(P.period_ns(self.period))
        next_try = 0
        while now_ns() < deadline:
            if now_ns() >= next_try:
                self._send(msg)
                next_try = now_ns() + 100_000_000
            if not self._wait_readable(min(deadline, next_try)):
                continue
            data = self._recv()
            if data is None:
                continue
            try:
                h = P.parse_header(data)
                if h.type != P.WELCOME:
                    continue
                w = P.parse_welcome(data)
            except P.ProtocolError:
                continue
            if w.status != P.OK:
                raise RobotError(
                    f"robot {self._url()} refused this runner: {P.STATUS_NAMES.get(w.status)}"
                    + (
                        f" (it runs at {w.period_ns / 1e6:g} ms)"
                        if w.status == P.BAD_PERIOD
                        else ""
                    )
                )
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
        )

    def _url(self) -> str:
        return f"udp://{self.address[0]}:{self.address[1]}"

    def read(self, until_ns: int) -> Reading | None:
        newest = None
        while True:
            data = self._recv()
            if data is None:
                if newest is not None or not self._wait_readable(until_ns):
                    return newest
                continue
            t = now_ns()
            try:
                h = P.parse_header(data)
                if h.type != P.STATE or h.session != self.session:
                    continue
                s = P.parse_state(data, h)
            except P.ProtocolError:
                self.counts["bad"] += 1
                continue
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
            )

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

    def enable(self, timeout: float = 1.0) -> Reading:
        r = self._until_mode(P.ENABLE, P.ENABLED, timeout)
        if r is None:
            raise RobotError(f"robot did not confirm ENABLE within {timeout:g} s")
        return r

    def disable(self, timeout: float = 0.05) -> Reading | None:
        return self._until_mode(P.DISABLE, P.DISABLED, timeout)

    def ping(self) -> None:
        self._send(P.simple(P.PING, self.session))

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
