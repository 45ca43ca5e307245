"""The robot interface a runner drives: read encoders (with their tick and time
stamp), write torques, enable, disable; its period and limits.

An adapter for drive hardware is a small class with these methods (a skeleton is in
``docs/hardware.md``); :class:`rapm.hardware.udp.UdpRobot` speaks the rapm UDP
protocol to a robot-side implementation or to ``rapm virtual-robot``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..errors import RapmError


class RobotError(RapmError):
    """The robot cannot be reached, refuses the runner, or reports a fault."""


class RefusedToEnable(RobotError):
    """The pre-enable checks failed: torques were never enabled."""


@dataclass(frozen=True)
class RobotInfo:
    """What a robot declares when a runner takes it: ``n`` joints, its sample
    ``period`` [s], per-joint ``torque_limit`` [N m] (inf: none declared), its
    ``command_timeout`` [s] (it disables itself after that long without a command)."""

    n: int
    period: float
    torque_limit: tuple
    command_timeout: float
    name: str = ""


@dataclass
class Reading:
    """One encoder sample: the robot's tick ``seq``, its clock ``t_robot`` [s], ``qa``
    (n,) [rad], ``mode`` (0 disabled, 1 enabled, 2 fault), ``fault`` code, the seq of
    the command the robot applies (``applied_seq``) and that command's latency
    ``cmd_latency`` [s] as the robot measured it (nan if unknown); ``received_ns``
    the runner's ``perf_counter_ns`` at arrival; ``qe, dqe`` the true task state if the
    robot is simulated (None on hardware); ``t_ns`` the robot clock in integer ns;
    ``drive`` its CiA 402-style drive state if it reports one."""

    seq: int
    t_robot: float
    qa: np.ndarray
    mode: int
    fault: int
    applied_seq: int
    cmd_latency: float
    received_ns: int
    t_ns: int = 0
    qe: np.ndarray | None = None
    dqe: np.ndarray | None = None
    drive: int = 0  # CiA 402-style drive state (protocol.DRIVE_NAMES); 0: not reported
    overruns: int = 0  # the robot's own overruns (ticks it ran a period late), mod 256


@runtime_checkable
class Robot(Protocol):
    """A machine the real-time runner can drive."""

    def connect(self) -> RobotInfo:
        """Take exclusive ownership (raise :class:`RobotError` if refused)."""
        ...

    def read(self, until_ns: int) -> Reading | None:
        """The newest reading not returned before, waiting until ``until_ns``
        (``perf_counter_ns``) at most for one; None if none arrived."""
        ...

    def write(self, tau: np.ndarray, state_seq: int) -> None:
        """Send torques ``tau`` (n,) [N m], computed from reading ``state_seq``."""
        ...

    def enable(self, timeout: float) -> Reading:
        """Enable the drives (torques zero); return the first reading that shows it."""
        ...

    def disable(self, timeout: float) -> Reading | None:
        """Torques zero, drives disabled; the reading that confirms it (None if the
        robot does not answer)."""
        ...

    def ping(self) -> None:
        """Tell the robot the runner is alive while no commands flow (ownership lease)."""
        ...

    def close(self) -> None:
        """Disable if needed and release ownership."""
        ...
