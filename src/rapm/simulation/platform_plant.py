"""The rigid-body plant of a platform machine: its task-space model integrated under
zero-order-hold efforts by one of :data:`.platform_integrators.PLATFORM_INTEGRATORS`
(default ``bs3``, as for the point plant), with compiled kernels of itself for the
closed loop (measure, advance, truth, closure on a :class:`PlatformRigidData` record
sharing the plant's state array).

State ``x = [qe, dqe]`` (6,): the pose ``[px, py, phi]`` (m, m, rad) and its rates;
the encoders read ``qa = IK(qe)`` (rad for RRR chains, m for PRR and RPR).
:class:`~.rigid.RigidPlant` of a platform mechanism is this class (the dispatch sits in
:mod:`.rigid`, above both plants; what they share is :mod:`.rigid_base`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._jit import inline_kernel, specialize
from ..mechanism.kernels.platform import PlatformWork, kinematics_into, platform_work
from .base import PlantFailure, PlantKernels
from .platform_integrators import NOT_SPD, PLATFORM_INTEGRATORS
from .rigid_base import RigidPlantBase, check_substeps, rigid_closure, rigid_truth


class PlatformRigidData(NamedTuple):
    """The platform plant as its kernels read it; ``x`` (6,) is the plant's own state
    array, updated in place; ``xn``, ``work``, ``pw`` scratch made once."""

    T: np.ndarray
    pl: np.ndarray
    x: np.ndarray
    substeps: int
    friction: bool
    smoothing: float
    xn: np.ndarray  # (6,)
    work: np.ndarray  # (8, 6)
    pw: PlatformWork


@inline_kernel
def platform_measure(plant, qa):
    """Encoder readings into ``qa`` (n,); returns -1, or the chain out of reach."""
    bad, _ = kinematics_into(plant.T, plant.x[:3], plant.pw)
    if bad >= 0:
        return bad
    for i in range(qa.shape[0]):
        qa[i] = plant.pw.qa[i]
    return -1


def platform_advance(plant, tau, dt):
    """Template: advance by ``dt`` under ``tau`` with the integrator ``INTEGRATE``;
    returns -1, the chain that left its reach, -2 (non-finite state) or -3 (``Me`` not
    positive definite); the state is kept as it was unless the status is -1."""
    T, pl, x, substeps, friction, smoothing, xn, work, pw = plant
    st = INTEGRATE(T, pl, x, tau, dt, substeps, friction, smoothing, xn, work, pw)  # noqa: F821
    if st != -1:
        return st
    for j in range(xn.shape[0]):
        if not np.isfinite(xn[j]):
            return -2
    for j in range(xn.shape[0]):
        x[j] = xn[j]
    return -1


#: Messages of the platform plant kernels' negative statuses.
PLATFORM_PLANT_STATUS = {
    -2: "the plant state became non-finite",
    NOT_SPD: "the platform's task inertia Me lost positive definiteness",
}


class PlatformRigidPlant(RigidPlantBase):
    """A rigid platform machine integrated by ``integrator`` (``"rk4"``, ``"dopri5"``,
    ``"bs3"``) with ``substeps`` per ``advance``; friction on the actuated coordinates
    with the tanh smoothing ``smoothing`` [rad/s or m/s] (default 1e-3). ``mechanism``
    is the *true* machine (a :class:`~rapm.mechanism.PlatformMechanism`)."""

    def __init__(
        self,
        mechanism,
        substeps: int | None = None,
        friction: bool = True,
        smoothing: float = 1e-3,
        integrator: str = "bs3",
    ):
        substeps = check_substeps(
            integrator, PLATFORM_INTEGRATORS, substeps, " on a platform machine"
        )
        if not smoothing >= 0:
            raise ValueError(f"smoothing = {smoothing!r}: must be >= 0 [rad/s or m/s]")
        self.mechanism = mechanism
        self.integrator = integrator
        self.kernel = PLATFORM_INTEGRATORS[integrator]
        self.n = mechanism.n
        self.task_dim = 3
        self.substeps = int(substeps)
        self.friction = bool(friction)
        self.smoothing = float(smoothing)
        self._x = np.concatenate([mechanism.home, np.zeros(3)])
        self._d = self._data()

    def _data(self) -> PlatformRigidData:
        m = self.mechanism
        return PlatformRigidData(
            m.T,
            m.pl,
            self._x,
            self.substeps,
            self.friction,
            self.smoothing,
            np.zeros(6),
            np.zeros((8, 6)),
            platform_work(m.n),
        )

    def kernels(self) -> PlantKernels:
        advance = specialize(platform_advance, inline="llvm", INTEGRATE=self.kernel)
        return PlantKernels(
            platform_measure,
            advance,
            rigid_truth,
            rigid_closure,
            self._d,
            PLATFORM_PLANT_STATUS,
        )

    def reset(self, qe, dqe) -> None:
        self.mechanism.inverse_kinematics(qe)  # raises naming the chain
        self._x[:3] = np.asarray(qe, float)
        self._x[3:] = np.asarray(dqe, float)

    def advance(self, tau, duration: float) -> None:
        d = self._d
        st = self.kernel(
            d.T,
            d.pl,
            self._x,
            np.ascontiguousarray(tau, dtype=float),
            float(duration),
            d.substeps,
            d.friction,
            d.smoothing,
            d.xn,
            d.work,
            d.pw,
        )
        if st >= 0:
            raise PlantFailure(f"the plant left the reach of chain {st + 1}")
        if st != -1:
            raise PlantFailure(PLATFORM_PLANT_STATUS[st])
        if not np.all(np.isfinite(d.xn)):
            raise PlantFailure(PLATFORM_PLANT_STATUS[-2])
        self._x[:] = d.xn

    def measure(self) -> np.ndarray:
        qa = np.empty(self.n)
        bad = platform_measure(self._d, qa)
        if bad >= 0:
            raise PlantFailure(f"the plant left the reach of chain {bad + 1}")
        return qa

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return self._x[:3].copy(), self._x[3:].copy()
