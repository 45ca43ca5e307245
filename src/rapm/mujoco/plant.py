"""The MuJoCo plant (the same :class:`~rapm.simulation.base.Plant` protocol as
:class:`~rapm.simulation.rigid.RigidPlant`, simulated by MuJoCo on the MJCF of the *true*
mechanism): ``MujocoPlant(mechanism, ...)`` of a point machine is the plant of
:mod:`.plant_base` (friction modes and options documented there), of a platform machine
(``mechanism.task == "platform"``) the :class:`~.plant_platform.PlatformMujocoPlant`.
This module sits above both, so that neither imports the other back.
"""

from __future__ import annotations

from .plant_base import (
    DEFAULT_MAX_CLOSURE_RESIDUAL,
    FRICTION_MODES,
    RK4_FRICTION_LIMIT,
    MujocoPlantBase,
    friction_slope,
)
from .plant_platform import PlatformMujocoPlant

__all__ = [
    "DEFAULT_MAX_CLOSURE_RESIDUAL",
    "FRICTION_MODES",
    "RK4_FRICTION_LIMIT",
    "MujocoPlant",
    "PlatformMujocoPlant",
    "friction_slope",
]


class MujocoPlant(MujocoPlantBase):
    __doc__ = MujocoPlantBase.__doc__

    def __new__(cls, mechanism=None, *args, **kwargs):
        # a platform machine's MuJoCo plant is its own class beside this one (the pose
        # read from the platform's joints, prismatic drives), made here whole: it is no
        # MujocoPlant, so Python does not run __init__ on it again
        if cls is MujocoPlant and getattr(mechanism, "task", "point") == "platform":
            return PlatformMujocoPlant(mechanism, *args, **kwargs)
        return object.__new__(cls)
