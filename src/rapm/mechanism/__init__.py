"""Machines behind one interface: :class:`BaseMechanism` (:mod:`.base`), the point
machine :class:`Mechanism` (:mod:`.point`, n RR chains meeting at one point) and
:class:`PlatformMechanism` (:mod:`.platform`, n RRR/PRR/RPR chains carrying a moving
platform), loaded from a file or preset by :func:`load_mechanism` (:mod:`.loading`),
which dispatches on the file's ``[mechanism].task``.

This package is the one gate to the kernels: above it nothing imports
:mod:`rapm.kinematics` or :mod:`rapm.dynamics`. Python code calls a machine's methods;
compiled code (laws, plants, the loop) calls the kernels of the contract
:mod:`rapm.mechanism.kernels` (``.point``, ``.platform``, ``.actuators``: what each
kernel takes, the packed layouts, what it returns, units), and ``mechanism.kernels`` is
the set of the machine's class (tests/test_layers.py holds every layer to this).
"""

from .base import DEFAULT_MIN_TRANSMISSION, BaseMechanism, ForwardKinematicsSolution
from .loading import load_mechanism
from .platform import PlatformMechanism
from .point import Mechanism

__all__ = [
    "DEFAULT_MIN_TRANSMISSION",
    "BaseMechanism",
    "ForwardKinematicsSolution",
    "Mechanism",
    "PlatformMechanism",
    "load_mechanism",
]
