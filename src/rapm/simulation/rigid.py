"""The rigid-body plant: the task-space model of a (possibly perturbed) mechanism,
integrated by fixed-step RK4 under zero-order-hold torques."""

from __future__ import annotations

import numpy as np

from ..kinematics.chain import inverse_kinematics
from ..mechanism import Mechanism
from .base import PlantFailure
from .integrators import rk4_advance

#: Default RK4 substeps per controller sample (0.2 ms at T_s = 2 ms; see the tests'
#: convergence study).
DEFAULT_SUBSTEPS = 10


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
    ):
        if int(substeps) < 1:
            raise ValueError(f"substeps = {substeps!r}: must be an integer >= 1")
        if not smoothing >= 0:
            raise ValueError(f"smoothing = {smoothing!r}: must be >= 0 [rad/s]")
        self.mechanism = mechanism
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
        x, status = rk4_advance(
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
