"""The controller protocol and what every model-based controller shares.

Timing: at sample ``k`` (time ``t_k = k T_s``) the loop calls ``step(k, t_k, qa)``
with the encoder angles read at ``t_k``; the returned torques are held until
``t_{k+1}``. A controller precomputes its reference (``qe_d, dqe_d, ddqe_d`` and the
nominal ``qa_d = IK(qe_d)``, ``dqa_d = S(qe_d) dqe_d``) on the sample grid.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np

from ..errors import ParameterError
from ..kinematics.chain import inverse_kinematics
from ..kinematics.parallel import jacobian_from_angles
from ..mechanism import Mechanism
from ..trajectories import Trajectory


@runtime_checkable
class Controller(Protocol):
    """A discrete-time controller: encoder angles in, actuator torques out."""

    name: str
    n: int

    def reset(self, qa: np.ndarray) -> None:
        """Forget all state; ``qa`` (n,) [rad] are the encoder readings at ``t = 0``."""
        ...

    def step(self, k: int, t: float, qa: np.ndarray) -> np.ndarray:
        """Actuator torques ``tau`` (n,) [N m] for sample ``k`` at time ``t`` [s] from the
        measured active-joint angles ``qa`` (n,) [rad]."""
        ...

    def signals(self) -> dict[str, np.ndarray]:
        """The last step's internal signals (e.g. ``qe_hat``), for logging."""
        ...


def Gains(value, name: str, size: int = 2) -> np.ndarray:
    """A gain as a (size, size) matrix from a scalar (``k I``), a diagonal list, or a
    full symmetric positive-semidefinite matrix."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(
            name, value, f"must be a number, {size} numbers (a diagonal) or a {size}x{size} matrix"
        ) from None
    if a.ndim == 0:
        a = float(a) * np.eye(size)
    elif a.shape == (size,):
        a = np.diag(a)
    if a.shape != (size, size) or not np.all(np.isfinite(a)):
        raise ParameterError(
            name, value, f"must be a number, {size} numbers (a diagonal) or a {size}x{size} matrix"
        )
    if not np.allclose(a, a.T) or np.min(np.linalg.eigvalsh(0.5 * (a + a.T))) < 0:
        raise ParameterError(name, value, "must be symmetric positive semi-definite")
    return np.ascontiguousarray(a)


def check_number(name: str, value, minimum: float = 0.0, strict: bool = False) -> float:
    """``value`` as a float, or a :class:`ParameterError` naming ``name``."""
    ok = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
    if ok:
        v = float(value)
        ok = math.isfinite(v) and (v > minimum if strict else v >= minimum)
    if not ok:
        rel = ">" if strict else ">="
        raise ParameterError(name, value, f"must be a finite number {rel} {minimum:g}")
    return v


def check_sample_time(sample_time) -> float:
    if (
        isinstance(sample_time, bool)
        or not isinstance(sample_time, (int, float))
        or not (math.isfinite(sample_time) and sample_time > 0)
    ):
        raise ParameterError("sample_time", sample_time, "must be a finite number > 0 [s]")
    return float(sample_time)


class Reference:
    """The desired trajectory on the sample grid ``t_k = k T_s``, with the nominal
    model's joint references. Rows beyond the precomputed horizon are computed on
    demand."""

    def __init__(self, model: Mechanism, trajectory: Trajectory, sample_time: float):
        self.model = model
        self.trajectory = trajectory
        self.sample_time = sample_time
        steps = math.ceil(trajectory.duration / sample_time) + 2
        t = np.arange(steps) * sample_time
        self.qe, self.dqe, self.ddqe = (np.ascontiguousarray(a) for a in trajectory.evaluate(t))
        self.qa = np.empty((steps, model.n))
        self.dqa = np.empty((steps, model.n))
        for k in range(steps):
            self.qa[k], self.dqa[k] = self._joint(self.qe[k], self.dqe[k])

    def _joint(self, qe, dqe):
        qa, phi, bad = inverse_kinematics(self.model.P, qe)
        if bad >= 0:
            self.model.inverse_kinematics(qe)  # raises WorkspaceError naming the chain
        S, _ = jacobian_from_angles(self.model.P, qa, phi)
        return qa, S @ dqe

    def at(self, k: int):
        """``(qe_d, dqe_d, ddqe_d, qa_d, dqa_d)`` at sample ``k``."""
        if k < len(self.qe):
            return self.qe[k], self.dqe[k], self.ddqe[k], self.qa[k], self.dqa[k]
        qe, dqe, ddqe = self.trajectory.evaluate(k * self.sample_time)
        qa, dqa = self._joint(qe, dqe)
        return qe, dqe, ddqe, qa, dqa


class EncoderController:
    """Abstract base of the model-based controllers: owns the nominal ``model``, the
    :class:`Reference` and an :class:`~.observer.EncoderObserver`; a subclass implements
    ``_law(k, qe, dqe, dqa, qa, ref) -> tau`` only."""

    name = "controller"

    def __init__(self, model: Mechanism, trajectory: Trajectory, sample_time: float, observer):
        self.model = model
        self.n = model.n
        self.trajectory = trajectory
        self.sample_time = check_sample_time(sample_time)
        self.observer = observer
        self.ref = Reference(model, trajectory, self.sample_time)
        self._signals: dict[str, np.ndarray] = {}

    def settings(self) -> dict:
        """Every option of this controller, for the record beside results."""
        raise NotImplementedError

    def _reset_law(self) -> None:
        """Reset the law's own state (integrators); none by default."""

    def reset(self, qa) -> None:
        self.observer.reset(qa)
        self._reset_law()
        self._signals = {}

    def step(self, k: int, t: float, qa) -> np.ndarray:
        qa = np.asarray(qa, dtype=float)
        qe, r, dqa, dqe = self.observer.update(qa)
        tau = self._law(k, qe, dqe, dqa, qa, self.ref.at(k))
        self._signals.update(qe_hat=qe, dqe_hat=dqe, dqa_hat=dqa, inconsistency=r)
        return tau

    def signals(self) -> dict[str, np.ndarray]:
        return self._signals

    def _law(self, k, qe, dqe, dqa, qa, ref):  # pragma: no cover - abstract
        raise NotImplementedError
