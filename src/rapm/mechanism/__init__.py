"""Machines behind one interface: :class:`BaseMechanism` (:mod:`.base`), the point
machine :class:`Mechanism` (:mod:`.point`, n RR chains meeting at one point) and
:class:`PlatformMechanism` (:mod:`.platform`, n RRR/PRR/RPR chains carrying a moving
platform), loaded from a file or preset by :func:`load_mechanism` (:mod:`.loading`),
which dispatches on the file's ``[mechanism].task``.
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
