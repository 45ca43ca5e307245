"""The rigid-body plant: the task-space model of a (possibly perturbed) mechanism,
integrated by fixed-step RK4 under zero-order-hold torques.

Besides the plant protocol it supplies compiled kernels of itself (:meth:`RigidPlant.kernels`:
measure, advance, truth, closure on a :class:`RigidData` record that shares the plant's
state array), so the closed loop runs compiled end to end on it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._jit import kernel, specialize
from ..kinematics.chain import inverse_kinematics
from ..mechanism import Mechanism
from .base import PlantFailure, PlantKernels
from .integrators import rk4_advance

#: Default RK4 substeps per controller sample (0.2 ms at T_s = 2 ms; see the tests'
#: convergence study).
DEFAULT_SUBSTEPS = 10

#: The integrators a rigid plant can use: name -> advance kernel
#: ``(P, me, x, tau, dt, substeps, use_friction, smoothing) -> (x_next, status)``.
INTEGRATORS = {"rk4": rk4_advance}


class RigidData(NamedTuple):
    """The rigid plant as its kernels read it; ``x = [qe, dqe]`` (4,) is the plant's own
    state array, updated in place."""

    P: np.ndarray
    me: float
    x: np.ndarray
    substeps: int
    friction: bool
    smoothing: float


@kernel
def rigid_measure(plant, qa):
    """Encoder readings into ``qa`` (n,); returns -1, or the chain out of reach."""
    q, _, bad = inverse_kinematics(plant.P, plant.x[0:2])
    if bad >= 0:
        return bad
    for i in range(qa.shape[0]):
        qa[i] = q[i]
    return -1


def rigid_advance(plant, tau, dt):
    """Template: advance by ``dt`` under ``tau`` with the integrator ``INTEGRATE``.
    Returns -1, the chain that left its reach, or -2 (non-finite state; the state is
    then left as it was)."""
    xn, st = INTEGRATE(  # noqa: F821  (bound by rapm._jit.specialize)
        plant.P, plant.me, plant.x, tau, dt, plant.substeps, plant.friction, plant.smoothing
    )
    if st >= 0:
        return st
    for j in range(xn.shape[0]):
        if not np.isfinite(xn[j]):
            return -2
    for j in range(xn.shape[0]):
        plant.x[j] = xn[j]
    return -1


@kernel
def rigid_truth(plant, qe, dqe):
    """The true task position and velocity into ``qe``, ``dqe`` (m,)."""
    m = qe.shape[0]
    for j in range(m):
        qe[j] = plant.x[j]
        dqe[j] = plant.x[m + j]


@kernel
def rigid_closure(plant):
    """Loop-closure residual [m]: 0, the rigid model is closed by construction."""
    return 0.0


#: Messages of the plant kernels' negative statuses.
PLANT_STATUS = {-2: "the plant state became non-finite"}


class RigidPlant:
    """A rigid mechanism integrated by RK4 with ``substeps`` steps per ``advance``.

    ``mechanism`` is the *true* machine (its parameters may differ from the
    controller's model). Friction, if ``friction``, uses the tanh smoothing with
    velocity scale ``smoothing`` [rad/s] (default 1e-3 rad/s) so that the fixed-step
    integration stays accurate through velocity reversals.
    """

    def __init__(
        self,
        mechanism: Mechanism,
        substeps: int = DEFAULT_SUBSTEPS,
        friction: bool = True,
        smoothing: float = 1e-3,
        integrator: str = "rk4",
    ):
        if isinstance(substeps, bool) or int(substeps) != substeps or int(substeps) < 1:
            raise ValueError(f"substeps = {substeps!r}: must be an integer >= 1")
        if not smoothing >= 0:
            raise ValueError(f"smoothing = {smoothing!r}: must be >= 0 [rad/s]")
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator = {integrator!r}: must be one of {sorted(INTEGRATORS)}")
        self.mechanism = mechanism
        self.n = mechanism.n
        self.substeps = int(substeps)
        self.friction = bool(friction)
        self.smoothing = float(smoothing)
        self.integrator = integrator
        self._x = np.concatenate([mechanism.home, np.zeros(2)])

    def _data(self) -> RigidData:
        m = self.mechanism
        return RigidData(m.P, m.me, self._x, self.substeps, self.friction, self.smoothing)

    def kernels(self) -> PlantKernels:
        """The compiled kernels of this plant and their record (sharing its state)."""
        advance = specialize(rigid_advance, INTEGRATE=INTEGRATORS[self.integrator])
        return PlantKernels(
            rigid_measure, advance, rigid_truth, rigid_closure, self._data(), PLANT_STATUS
        )

    def reset(self, qe, dqe) -> None:
        self.mechanism.inverse_kinematics(qe)  # raises if unreachable
        self._x[:2] = np.asarray(qe, float)
        self._x[2:] = np.asarray(dqe, float)

    def advance(self, tau, duration: float) -> None:
        x, st = INTEGRATORS[self.integrator](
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

    def closure_residual(self) -> float:
        return 0.0
