"""Discrete-time controllers: APD, the coordination controller, computed torque, joint PD,
adaptive, nonlinear computed torque, sliding mode, iterative learning -- and yours,
defined the same way (:class:`Law`) or as any class with the protocol.

Each controller sees only what the real one saw: the measured active-joint angles
at each sample. It estimates ``qe`` by least-squares forward kinematics over all
chains and velocities with a named estimator (:mod:`.observer`), then applies its law.
"""

from . import platform_builtins  # noqa: F401  (registers the built-in laws' platform kernels)
from .adaptive import Adaptive
from .apd import APD
from .computed_torque import ComputedTorque
from .coordination import Coordination
from .ilc import ILC
from .law import Law, RefRow, Signal
from .nonlinear_ct import NonlinearComputedTorque
from .observer import EncoderObserver, Estimate
from .params import Gain, LawParams, ObserverParams, gain_matrix
from .pd import JointPD
from .protocol import Controller
from .registry import BUILTINS, available, make_controller, resolve
from .sliding_mode import SlidingMode
from .wrappers import OneSampleDelay, TorqueSaturation

__all__ = [
    "APD",
    "BUILTINS",
    "ILC",
    "Adaptive",
    "ComputedTorque",
    "Controller",
    "Coordination",
    "EncoderObserver",
    "Estimate",
    "Gain",
    "JointPD",
    "Law",
    "LawParams",
    "NonlinearComputedTorque",
    "ObserverParams",
    "OneSampleDelay",
    "RefRow",
    "Signal",
    "SlidingMode",
    "TorqueSaturation",
    "available",
    "gain_matrix",
    "make_controller",
    "resolve",
]
