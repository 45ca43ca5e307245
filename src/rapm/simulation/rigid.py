"""The rigid-body plant: the task-space model of a (possibly perturbed) mechanism,
integrated under zero-order-hold torques by one of the kernels of
:mod:`.integrators` (default: fixed-step RK4, 10 substeps per sample)."""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..kinematics.chain import inverse_kinematics
from ..mechanism import Mechanism
from .base import PlantFailure
from .integrators import INTEGRATORS

#: The default integrator (a key of :data:`.integrators.INTEGRATORS`).
DEFAULT_INTEGRATOR = "rk4"

#: Default RK4 substeps per controller sample (0.2 ms at T_s = 2 ms; see the tests'
#: convergence study and the accuracy contract, rapm.experiments.accuracy).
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


class RigidPlant:
    """A rigid mechanism integrated by ``integrator`` (a name of
    :data:`~.integrators.INTEGRATORS`: ``"rk4"``, ``"semi_implicit"``, ``"dopri5"``,
    ``"bs3"``) with ``substeps`` steps per ``advance`` (default
    :data:`INTEGRATOR_SUBSTEPS`; for the error-controlled ``"dopri5"`` and ``"bs3"`` the
    first trial step is ``duration / substeps``, then the error control chooses). The
    kernel is :attr:`kernel`, with the arguments and return of
    :func:`~.integrators.rk4_advance`. Each integrator's accuracy on the paper run is
    stated in :data:`rapm.experiments.accuracy.CONTRACT` and checked by a test.

    ``mechanism`` is the *true* machine (its parameters may differ from the
    controller's model). Friction, if ``friction``, uses the tanh smoothing with
    velocity scale ``smoothing`` [rad/s] (default 1e-3 rad/s) so that the fixed-step
    integration stays accurate through velocity reversals.
    """

    def __init__(
        self,
        mechanism: Mechanism,
        substeps: int | None = None,
        friction: bool = True,
        smoothing: float = 1e-3,
        integrator: str = DEFAULT_INTEGRATOR,
    ):
        if not isinstance(integrator, str) or integrator not in INTEGRATORS:
            raise ParameterError("integrator", integrator, f"must be one of {tuple(INTEGRATORS)}")
        if substeps is None:
            substeps = INTEGRATOR_SUBSTEPS[integrator]
        if int(substeps) < 1:
            raise ValueError(f"substeps = {substeps!r}: must be an integer >= 1")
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

    def reset(self, qe, dqe) -> None:
        self.mechanism.inverse_kinematics(qe)  # raises if unreachable
        self._x = np.concatenate([np.asarray(qe, float), np.asarray(dqe, float)])

    def advance(self, tau, duration: float) -> None:
        tau = np.asarray(tau, dtype=float)
        x, status = self.kernel(
            self.mechanism.P,
            self.mechanism.me,
            self._x,
            tau,
            float(duration),
            self.substeps,
            self.friction,
            self.smoothing,
        )
        if status >= 0:
            raise PlantFailure(f"the plant left the reach of chain {status + 1}")
        if not np.all(np.isfinite(x)):
            raise PlantFailure("the plant state became non-finite")
        self._x = x

    def measure(self) -> np.ndarray:
        qa, _, bad = inverse_kinematics(self.mechanism.P, self._x[:2])
        if bad >= 0:
            raise PlantFailure(f"the plant left the reach of chain {bad + 1}")
        return qa

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return self._x[:2].copy(), self._x[2:].copy()

    def closure_residual(self) -> float:
        return 0.0
