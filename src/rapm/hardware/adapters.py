"""Which robot ``rapm run --robot`` drives: ``udp://HOST:PORT`` (the rapm protocol, a
robot side or ``rapm virtual-robot``) or ``package.module:Class``, a Python adapter of
the :class:`~rapm.hardware.robot.Robot` interface (docs/hardware.md, "The robot
interface and an adapter for your drive").

A Python adapter's class is called as ``Class(period=T_s)`` (the experiment's sample
time [s]) and must have every method of :class:`~rapm.hardware.robot.Robot`; it is
imported and checked before the robot is contacted (its constructor must not move
anything: the runner contacts the robot in ``connect()``).
"""

from __future__ import annotations

import importlib
import re
from dataclasses import dataclass

from ..errors import ParameterError
from .robot import Robot

FORMS = "udp://HOST:PORT or package.module:Class (a Python Robot adapter)"
_PY = re.compile(r"^[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)*:[A-Za-z_][\w]*$")


@dataclass(frozen=True)
class RobotSpec:
    """A parsed ``--robot``: ``kind`` ``"udp"`` with ``host, port``, or ``"python"``
    with the adapter class ``factory``."""

    text: str
    kind: str
    host: str = ""
    port: int = 0
    factory: object = None


def parse_robot(text) -> RobotSpec:
    """``--robot`` checked (a UDP address that resolves, or an importable adapter
    class with the Robot methods); nothing is contacted."""
    from .udp import parse_url

    if not isinstance(text, str) or not text.strip():
        raise ParameterError("--robot", text, f"must be {FORMS}")
    if text.startswith("udp:") or "://" in text:
        host, port = parse_url(text)
        return RobotSpec(text, "udp", host, port)
    if not _PY.match(text):
        raise ParameterError("--robot", text, f"must be {FORMS}")
    mod, cls = text.split(":")
    try:
        module = importlib.import_module(mod)
    except Exception as exc:  # an adapter's import error, whatever it is, is one line
        raise ParameterError(
            "--robot", text, f"cannot import {mod}: {type(exc).__name__}: {exc}"
        ) from None
    factory = getattr(module, cls, None)
    if factory is None or not callable(factory):
        raise ParameterError("--robot", text, f"module {mod} has no class {cls}")
    missing = [m for m in ("connect", "read", "write", "enable", "disable", "ping", "close")
               if not callable(getattr(factory, m, None))]  # fmt: skip
    if missing:
        raise ParameterError(
            "--robot", text,
            f"{cls} is not a rapm Robot: no method {', '.join(missing)} (see docs/hardware.md)",
        )  # fmt: skip
    return RobotSpec(text, "python", factory=factory)


def open_robot(spec: RobotSpec, period: float, **udp_options):
    """The robot object of ``spec`` for sample time ``period`` [s] (not yet connected)."""
    if spec.kind == "udp":
        from .udp import UdpRobot

        return UdpRobot(f"udp://{spec.host}:{spec.port}", period, **udp_options)
    try:
        robot = spec.factory(period=period)
    except Exception as exc:
        raise ParameterError(
            "--robot", spec.text, f"{type(exc).__name__} constructing it: {exc}"
        ) from None
    if not isinstance(robot, Robot):
        raise ParameterError("--robot", spec.text, "did not construct a rapm Robot")
    return robot
