"""Discrete-time controllers: APD, the coordination controller, computed torque, joint PD.

Each controller sees only what the real one saw: the measured active-joint angles
at each sample. It estimates ``qe`` by least-squares forward kinematics over all
chains and velocities with a named estimator (:mod:`.observer`), then applies its law.
The laws themselves are pure kernels (one per module) that the batch engine reuses.
"""

from .apd import APD
from .base import Controller, Gains
from .computed_torque import ComputedTorque
from .coordination import Coordination
from .factory import CONTROLLER_KINDS, make_controller
from .observer import EncoderObserver
from .pd import JointPD
from .wrappers import OneSampleDelay, TorqueSaturation

__all__ = [
    "APD",
    "CONTROLLER_KINDS",
    "ComputedTorque",
    "Controller",
    "Coordination",
    "EncoderObserver",
    "Gains",
    "JointPD",
    "OneSampleDelay",
    "TorqueSaturation",
    "make_controller",
]
