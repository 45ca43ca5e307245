"""What every rigid plant shares (the point plant :class:`~.rigid.RigidPlant`, the
platform plant :class:`~.platform_plant.PlatformRigidPlant`): the substep defaults per
integrator, the checks of the plant's options, the kernels of the true state and of the
loop closure, and the base class :class:`RigidPlantBase`.

The two plants sit beside each other on this module; which one serves a machine is
decided one level up, where :class:`~.rigid.RigidPlant` dispatches on the mechanism's
``task`` (a point or a platform).

Vocabulary and units: the state ``x = [qe, dqe]`` (2 m,) with ``qe`` the task position
(m, and rad for a platform's angle) and ``dqe`` its rate.
"""

from __future__ import annotations

from .._jit import inline_kernel
from ..errors import ParameterError

#: The default integrator (a key of :data:`.integrators.INTEGRATORS`): Bogacki-Shampine
#: 3(2) with error control, chosen by the accuracy-cost curve of docs/performance.md
#: (on the paper run 65x more accurate in one sample than RK4 with 10 substeps, and the
#: only default that meets the 1e-6 rad contract in closed loop too, for ~4x less work).
DEFAULT_INTEGRATOR = "bs3"

#: RK4 (and semi-implicit) substeps per controller sample when not given (0.2 ms at
#: T_s = 2 ms; see the accuracy contract, rapm.studies.accuracy).
DEFAULT_SUBSTEPS = 10

#: ``substeps`` when not given, per integrator: fixed-step schemes take
#: :data:`DEFAULT_SUBSTEPS`; the error-controlled pairs start with one trial step per
#: sample and shorten it only where needed.
INTEGRATOR_SUBSTEPS = {
    "rk4": DEFAULT_SUBSTEPS,
    "semi_implicit": DEFAULT_SUBSTEPS,
    "dopri5": 1,
    "bs3": 1,
}


def check_substeps(integrator: str, integrators, substeps, where: str = "") -> int:
    """The substeps of a rigid plant with ``integrator`` (one of ``integrators``;
    ``substeps`` None: :data:`INTEGRATOR_SUBSTEPS`), refusing a bad integrator (a
    :class:`~rapm.errors.ParameterError` naming ``integrator``; ``where`` ends its
    message) and a non-integer or < 1 ``substeps`` (a ``ValueError``)."""
    if not isinstance(integrator, str) or integrator not in integrators:
        raise ParameterError(
            "integrator", integrator, f"must be one of {tuple(integrators)}{where}"
        )
    if substeps is None:
        substeps = INTEGRATOR_SUBSTEPS[integrator]
    if isinstance(substeps, bool) or int(substeps) != substeps or int(substeps) < 1:
        raise ValueError(f"substeps = {substeps!r}: must be an integer >= 1")
    return int(substeps)


@inline_kernel
def rigid_truth(plant, qe, dqe):
    """The true task position and velocity into ``qe``, ``dqe`` (m,)."""
    x = plant.x
    m = qe.shape[0]
    for j in range(m):
        qe[j] = x[j]
        dqe[j] = x[m + j]


@inline_kernel
def rigid_closure(plant):
    """Loop-closure residual [m]: 0, the rigid model is closed by construction."""
    return 0.0


class RigidPlantBase:
    """The part of the plant protocol (:class:`~.base.Plant`) every rigid plant shares;
    a subclass sets ``integrator`` and implements ``reset``, ``advance``, ``measure``,
    ``state`` and ``kernels``."""

    integrator: str

    @property
    def description(self) -> str:
        """What this plant is called in messages: "the rigid plant (bs3)"."""
        return f"the rigid plant ({self.integrator})"

    def closure_residual(self) -> float:
        """0 [m]: the rigid model is closed by construction."""
        return 0.0
