"""The rigid-body plant: the task-space model of a (possibly perturbed) mechanism,
integrated under zero-order-hold torques by one of the kernels of
:mod:`.integrators` (default: ``bs3``, Bogacki-Shampine 3(2) with error control, one
trial step per sample).

Besides the plant protocol it supplies compiled kernels of itself (:meth:`RigidPlant.kernels`:
measure, advance, truth, closure on a :class:`RigidData` record that shares the plant's
state array), so the closed loop runs compiled end to end on it.

``RigidPlant(mechanism)`` of a platform machine (``mechanism.task == "platform"``) is a
:class:`~.platform_plant.PlatformRigidPlant`: this module sits above the platform plant
and dispatches to it; what both plants share is :mod:`.rigid_base`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import inline_kernel, specialize
from ..mechanism import Mechanism
from ..mechanism.kernels.point import chain_directions, encoder_reading, inverse_kinematics
from ..model.derived import chain_constants
from .base import PlantFailure, PlantKernels
from .integrators import INTEGRATORS, INTEGRATORS_INTO
from .platform_plant import PlatformRigidPlant
from .rigid_base import (  # noqa: F401  (DEFAULT_SUBSTEPS, INTEGRATOR_SUBSTEPS: re-exported)
    DEFAULT_INTEGRATOR,
    DEFAULT_SUBSTEPS,
    INTEGRATOR_SUBSTEPS,
    RigidPlantBase,
    check_substeps,
    rigid_closure,
    rigid_truth,
)


class RigidData(NamedTuple):
    """The rigid plant as its kernels read it; ``x = [qe, dqe]`` (4,) is the plant's own
    state array, updated in place. ``K``, ``xn`` and ``work`` are made once per
    :meth:`RigidPlant.kernels` so that the kernels allocate nothing."""

    P: np.ndarray
    me: float
    x: np.ndarray
    substeps: int
    friction: bool
    smoothing: float
    K: np.ndarray  # (n, KCOL) chain_constants(P)
    xn: np.ndarray  # (4,) scratch: the integrator's result
    work: np.ndarray  # (8, 4) scratch: the integrator's stages


@inline_kernel
def rigid_measure(plant, qa):
    """Encoder readings into ``qa`` (n,); returns -1, or the chain out of reach."""
    P = plant.P
    x = plant.x
    for i in range(qa.shape[0]):  # inverse_kinematics' readings, without its arrays
        ok, ca, sa, _, _, _, _ = chain_directions(P, i, x[0], x[1])
        if not ok:
            return i  # qa is then partly written
        qa[i] = encoder_reading(P, i, math.atan2(sa, ca))
    return -1


def rigid_advance(plant, tau, dt):
    """Template: advance by ``dt`` under ``tau`` with the integrator ``INTEGRATE``.
    Returns -1, the chain that left its reach, or -2 (non-finite state; the state is
    then left as it was)."""
    _, me, x, substeps, friction, smoothing, K, xn, work = plant
    st = INTEGRATE(K, me, x, tau, dt, substeps, friction, smoothing, xn, work)  # noqa: F821
    if st >= 0:
        return st
    for j in range(xn.shape[0]):
        if not np.isfinite(xn[j]):
            return -2
    for j in range(xn.shape[0]):
        x[j] = xn[j]
    return -1


#: Messages of the plant kernels' negative statuses.
PLANT_STATUS = {-2: "the plant state became non-finite"}


class RigidPlant(RigidPlantBase):
    """A rigid mechanism integrated by ``integrator`` (a name of
    :data:`~.integrators.INTEGRATORS`: ``"rk4"``, ``"semi_implicit"``, ``"dopri5"``,
    ``"bs3"``) with ``substeps`` steps per ``advance`` (default
    :data:`INTEGRATOR_SUBSTEPS`; for the error-controlled ``"dopri5"`` and ``"bs3"`` the
    first trial step is ``duration / substeps``, then the error control chooses). The
    kernel is :attr:`kernel`, with the arguments and return of
    :func:`~.integrators.rk4_advance`; :meth:`kernels` binds it into the compiled loop.
    Each integrator's accuracy on the paper run is stated in
    :data:`rapm.studies.accuracy.CONTRACT` and checked by a test.

    ``mechanism`` is the *true* machine (its parameters may differ from the
    controller's model). Friction, if ``friction``, uses the tanh smoothing with
    velocity scale ``smoothing`` [rad/s] (default 1e-3 rad/s) so that the fixed-step
    integration stays accurate through velocity reversals.
    """

    def __new__(cls, mechanism=None, *args, **kwargs):
        # the rigid plant of a platform machine is its own class beside this one (the
        # pose state and kernels of rapm.simulation.platform_plant), made here whole:
        # it is no RigidPlant, so Python does not run __init__ on it again
        if cls is RigidPlant and getattr(mechanism, "task", "point") == "platform":
            return PlatformRigidPlant(mechanism, *args, **kwargs)
        return object.__new__(cls)

    def __init__(
        self,
        mechanism: Mechanism,
        substeps: int | None = None,
        friction: bool = True,
        smoothing: float = 1e-3,
        integrator: str = DEFAULT_INTEGRATOR,
    ):
        substeps = check_substeps(integrator, INTEGRATORS, substeps)
        if not smoothing >= 0:
            raise ValueError(f"smoothing = {smoothing!r}: must be >= 0 [rad/s]")
        self.mechanism = mechanism
        self.integrator = integrator
        self.kernel = INTEGRATORS[integrator]
        self.n = mechanism.n
        self.substeps = int(substeps)
        self.friction = bool(friction)
        self.smoothing = float(smoothing)
        self._x = np.concatenate([mechanism.home, np.zeros(2)])

    def _data(self) -> RigidData:
        m = self.mechanism
        return RigidData(
            m.P,
            m.me,
            self._x,
            self.substeps,
            self.friction,
            self.smoothing,
            chain_constants(m.P),
            np.zeros(4),
            np.zeros((8, 4)),
        )

    def kernels(self) -> PlantKernels:
        """The compiled kernels of this plant and their record (sharing its state)."""
        # typed once per integrator and inlined by LLVM: a loop for another law on this
        # plant does not type the integrator's stages again (~7 s of a cold compile for
        # bs3; the warm loop is as fast as with numba's IR inlining, docs/performance.md)
        advance = specialize(
            rigid_advance, inline="llvm", INTEGRATE=INTEGRATORS_INTO[self.integrator]
        )
        return PlantKernels(
            rigid_measure, advance, rigid_truth, rigid_closure, self._data(), PLANT_STATUS
        )

    def reset(self, qe, dqe) -> None:
        self.mechanism.inverse_kinematics(qe)  # raises if unreachable
        self._x[:2] = np.asarray(qe, float)
        self._x[2:] = np.asarray(dqe, float)

    def advance(self, tau, duration: float) -> None:
        x, st = self.kernel(
            self.mechanism.P,
            self.mechanism.me,
            self._x,
            np.asarray(tau, dtype=float),
            float(duration),
            self.substeps,
            self.friction,
            self.smoothing,
        )
        if st >= 0:
            raise PlantFailure(f"the plant left the reach of chain {st + 1}")
        if not np.all(np.isfinite(x)):
            raise PlantFailure(PLANT_STATUS[-2])
        self._x[:] = x

    def measure(self) -> np.ndarray:
        qa, _, bad = inverse_kinematics(self.mechanism.P, self._x[:2])
        if bad >= 0:
            raise PlantFailure(f"the plant left the reach of chain {bad + 1}")
        return qa

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return self._x[:2].copy(), self._x[2:].copy()
