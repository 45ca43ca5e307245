"""From simulation to the machine: the robot interface, the real-time runner, the
safety layer every hardware run passes through, the UDP wire protocol, its client and
a virtual robot that serves a simulated plant in real time (docs/hardware.md); on a
platform machine the safety layer is :class:`PlatformSafetyLayer` (3-D pose)."""

from .mock import MockRobot
from .platform_safety import PlatformSafetyLayer, safety_layer_class
from .robot import Reading, RefusedToEnable, Robot, RobotError, RobotInfo
from .runner import HardwareRun, RunnerOptions, TimingBounds, run_on_robot
from .safety import SafetyLayer, SafetyLimits, SafetyTrip, load_limits

__all__ = [
    "HardwareRun",
    "MockRobot",
    "PlatformSafetyLayer",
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
    "safety_layer_class",
]
