"""From simulation to the machine: the robot interface, the real-time runner, the
safety layer every hardware run passes through, the UDP wire protocol, its client and
a virtual robot that serves a simulated plant in real time (docs/hardware.md)."""

from .mock import MockRobot
from .robot import Reading, RefusedToEnable, Robot, RobotError, RobotInfo
from .runner import HardwareRun, RunnerOptions, TimingBounds, run_on_robot
from .safety import SafetyLayer, SafetyLimits, SafetyTrip, load_limits

__all__ = [
    "HardwareRun",
    "MockRobot",
    "Reading",
    "RefusedToEnable",
    "Robot",
    "RobotError",
    "RobotInfo",
    "RunnerOptions",
    "SafetyLayer",
    "SafetyLimits",
    "SafetyTrip",
    "TimingBounds",
    "load_limits",
    "run_on_robot",
]
