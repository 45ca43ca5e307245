"""``check_mechanism``: the physics identities every mechanism model must satisfy.

Run on any machine of :mod:`rapm.mechanism` -- a point :class:`~rapm.mechanism.Mechanism`
or a :class:`~rapm.mechanism.PlatformMechanism` (every shipped preset is run through it
in the tests) -- at seeded random configurations inside the workspace. Each identity is
independent of the numbers it checks: finite differences, energy conservation,
inverse/forward round trips, and a second derivation (relative coordinates for the
point machine; for a platform, the kinetic energy summed body by body and the
Lagrange equations by finite differences). The point machine's identities are in
:mod:`.point`, the platform's in :mod:`.platform`, the report in :mod:`.report`.
"""

from __future__ import annotations

from .platform import check_platform
from .point import IDENTITIES, check_point, sample_configurations
from .report import CheckReport

__all__ = [
    "IDENTITIES",
    "CheckReport",
    "check_mechanism",
    "check_platform",
    "check_point",
    "sample_configurations",
]


def check_mechanism(
    m,
    samples: int = 8,
    seed: int = 0,
    energy_duration: float = 1.0,
    energy_dt: float = 1e-4,
) -> CheckReport:
    """Check the model's identities, on any machine of :mod:`rapm.mechanism`; raise
    :class:`~rapm.errors.MechanismCheckError` naming the first that fails, else return a
    :class:`CheckReport` of the largest errors seen. ``energy_duration`` [s] of free
    motion for the energy check (``energy_dt`` [s] its RK4 step on a point machine)."""
    if getattr(m, "task", "point") == "platform":
        return check_platform(m, samples, seed, energy_duration)
    return check_point(m, samples, seed, energy_duration, energy_dt)
