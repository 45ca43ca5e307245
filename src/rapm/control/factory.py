"""Build a controller from its kind and options (as in an experiment file's
``[controller]`` table)."""

from __future__ import annotations

import inspect

from ..errors import ParameterError
from .apd import APD
from .computed_torque import ComputedTorque
from .coordination import Coordination
from .pd import JointPD

CONTROLLER_KINDS = {
    "apd": APD,
    "coordination": Coordination,
    "computed_torque": ComputedTorque,
    "pd": JointPD,
}


def make_controller(kind: str, model, trajectory, sample_time: float, **options):
    """A controller of ``kind`` for the nominal ``model``; unknown options are refused."""
    if kind not in CONTROLLER_KINDS:
        raise ParameterError("controller.kind", kind, f"must be one of {sorted(CONTROLLER_KINDS)}")
    cls = CONTROLLER_KINDS[kind]
    allowed = [
        p
        for p in inspect.signature(cls.__init__).parameters
        if p not in ("self", "model", "trajectory", "sample_time")
    ]
    for key in options:
        if key not in allowed:
            raise ParameterError(
                f"controller.{key}",
                options[key],
                f"unknown option for kind '{kind}'; allowed: {allowed}",
            )
    return cls(model, trajectory, sample_time, **options)
