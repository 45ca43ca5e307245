"""Identification of joint friction (and inertial base parameters) from logs.

See ``docs/identification.md``. Main entry points: :func:`identify_log` (a
``(t, qa, tau)`` log in, an :class:`Identification` out), :func:`estimate` (the
least-squares core on a known task motion), :func:`read_log`, the excitation
:class:`SumOfSines` and :func:`find_base_parameters`; platform machines:
:mod:`.platform` (:func:`identify_log` dispatches to it).
"""

from .differentiate import Differentiator
from .excitation import SumOfSines, check_excitation, default_excitation, synthetic_log
from .friction import Identification, estimate, task_motion
from .from_log import identify_log
from .inertial import (
    BaseParameters,
    IdentificationError,
    apply_inertial,
    find_base_parameters,
    nominal_inertial,
)
from .logs import Log, LogError, read_log, validate_log, write_log
from .platform import estimate_platform, find_platform_base_parameters, identify_platform_log
from .platform_excitation import PoseSumOfSines, pose_excitation, pose_synthetic_log
from .regressor import friction_names, inertial_names, regressor_rows
from .results import apply_friction

__all__ = [
    "BaseParameters",
    "Differentiator",
    "Identification",
    "IdentificationError",
    "Log",
    "LogError",
    "PoseSumOfSines",
    "SumOfSines",
    "apply_friction",
    "apply_inertial",
    "check_excitation",
    "default_excitation",
    "estimate",
    "estimate_platform",
    "find_base_parameters",
    "find_platform_base_parameters",
    "friction_names",
    "identify_log",
    "identify_platform_log",
    "inertial_names",
    "nominal_inertial",
    "pose_excitation",
    "pose_synthetic_log",
    "read_log",
    "regressor_rows",
    "synthetic_log",
    "task_motion",
    "validate_log",
    "write_log",
]
