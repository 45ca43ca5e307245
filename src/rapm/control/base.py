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

from ..errors import ParameterError, WorkspaceError
from ..kinematics.parallel import joint_reference
from ..mechanism import Mechanism
from ..trajectories import Trajectory

#: Where the friction model is evaluated: measured rates, desired rates, or not at all.
FRICTION_VELOCITY = ("measured", "desired", "none")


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


#: Ids of the shipped laws in the compiled controller step (:mod:`.step`).
LAW_APD, LAW_COORDINATION, LAW_COMPUTED_TORQUE, LAW_PD = 0, 1, 2, 3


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
        self.qa, self.dqa, bad = joint_reference(model.P, self.qe, self.dqe)
        if bad >= 0:
            model.inverse_kinematics(self.qe[bad])  # raises WorkspaceError naming the chain
        self._table = None

    @property
    def table(self) -> np.ndarray:
        """The rows packed as ``[qe, dqe, ddqe, qa, dqa]`` (steps, 6 + 2 n), the form
        the compiled controller step reads (:func:`.step.reference_table`)."""
        if self._table is None:
            from .step import reference_table

            self._table = reference_table(self.qe, self.dqe, self.ddqe, self.qa, self.dqa)
        return self._table

    def table_row(self, k: int) -> tuple[np.ndarray, int]:
        """``(table, row)`` holding sample ``k`` (past the horizon: a one-row table)."""
        if k < len(self.qe):
            return self.table, k
        from .step import reference_table

        row = [np.atleast_2d(a) for a in self.at(k)]
        return reference_table(*row), 0

    def _joint(self, qe, dqe):
        qe = np.ascontiguousarray(qe, dtype=float).reshape(1, 2)
        dqe = np.ascontiguousarray(dqe, dtype=float).reshape(1, 2)
        qa, dqa, bad = joint_reference(self.model.P, qe, dqe)
        if bad >= 0:
            self.model.inverse_kinematics(qe[0])  # raises WorkspaceError naming the chain
        return qa[0], dqa[0]

    def at(self, k: int):
        """``(qe_d, dqe_d, ddqe_d, qa_d, dqa_d)`` at sample ``k``."""
        if k < len(self.qe):
            return self.qe[k], self.dqe[k], self.ddqe[k], self.qa[k], self.dqa[k]
        qe, dqe, ddqe = self.trajectory.evaluate(k * self.sample_time)
        qa, dqa = self._joint(qe, dqe)
        return qe, dqe, ddqe, qa, dqa


_STEP = None


def _controller_step():
    """:func:`.step.controller_step` (imported on first use: it needs the law modules,
    which import this one)."""
    global _STEP
    if _STEP is None:
        from .step import controller_step

        _STEP = controller_step
    return _STEP


class EncoderController:
    """Abstract base of the model-based controllers: owns the nominal ``model``, the
    :class:`Reference` and an :class:`~.observer.EncoderObserver`; a subclass implements
    ``_law(k, qe, dqe, dqa, qa, ref) -> tau`` only.

    The shipped laws also set ``law_id`` and :meth:`kernel_inputs`: their ``step`` is
    then one call of the compiled :func:`.step.controller_step` (observer and law, the
    kernel the compiled closed loop runs), with the controller's memory in one array.
    """

    name = "controller"
    #: ``LAW_*`` id of the compiled step, or None to run ``observer.update`` + ``_law``.
    law_id: int | None = None

    def __init__(self, model: Mechanism, trajectory: Trajectory, sample_time: float, observer):
        self.model = model
        self.n = model.n
        self.trajectory = trajectory
        self.sample_time = check_sample_time(sample_time)
        self.observer = observer
        self.ref = Reference(model, trajectory, self.sample_time)
        self._signals: dict[str, np.ndarray] = {}
        self._sig = None
        self._law_kernel = None

    def settings(self) -> dict:
        """Every option of this controller, for the record beside results."""
        raise NotImplementedError

    def _reset_law(self) -> None:
        """Reset the law's own state (integrators); none by default."""

    def kernel_inputs(self) -> tuple[np.ndarray, np.ndarray]:
        """``(gains (3, 2, 2), iopts (4,) int)`` of :func:`.step.controller_step`."""
        raise NotImplementedError

    def initial_state(self, qa) -> np.ndarray:
        """The compiled step's ``state`` after ``reset(qa)`` (:func:`.step.state_layout`)."""
        from .step import state_layout

        lay = state_layout(self.n)
        state = np.zeros(2 * self.n + 7)
        state[lay["qa_prev"]] = self.observer._qa_prev
        state[lay["qe_prev"]] = self.observer._qe
        state[lay["first"]] = 1.0
        return state

    def reset(self, qa) -> None:
        self.observer.reset(qa)
        self._reset_law()
        self._signals = {}
        self._sig = None
        self._law_kernel = self._compiled_law()
        if self._law_kernel is not None:
            self._gains, self._iopts = self.kernel_inputs()
            self._state = self.initial_state(qa)

    def _compiled_law(self) -> int | None:
        """``law_id``, unless a subclass overrides ``_law`` below the class that set it
        (then its own ``_law`` runs)."""
        for klass in type(self).__mro__:
            if "law_id" in klass.__dict__:
                lid = klass.__dict__["law_id"]
                return lid if type(self)._law is klass._law else None
        return None

    def step(self, k: int, t: float, qa) -> np.ndarray:
        if self._law_kernel is None:
            qa = np.asarray(qa, dtype=float)
            qe, r, dqa, dqe = self.observer.update(qa)
            tau = self._law(k, qe, dqe, dqa, qa, self.ref.at(k))
            self._signals.update(qe_hat=qe, dqe_hat=dqe, dqa_hat=dqa, inconsistency=r)
            return tau
        qa = np.ascontiguousarray(qa, dtype=float)
        table, row = self.ref.table_row(k)
        tau, sig, status = _controller_step()(
            self._law_kernel,
            self.model.P,
            self.model.me,
            qa,
            table,
            row,
            self._state,
            self._gains,
            self._iopts,
            self.observer.alpha,
            self.sample_time,
        )
        if status == 1:
            raise WorkspaceError(
                f"the encoder readings qa = {np.round(qa, 6).tolist()} rad do not assemble"
            )
        self._sig = sig
        return tau

    #: Signals of the compiled step, beyond the observer's (``signals()`` keys).
    _law_signals: tuple[str, ...] = ()

    def signals(self) -> dict[str, np.ndarray]:
        if self._sig is not None:  # the compiled step's packed signals, as views
            from .step import signal_layout

            lay = signal_layout(self.n)
            keys = ("qe_hat", "dqe_hat", "dqa_hat", "inconsistency", *self._law_signals)
            self._signals = {key: self._sig[lay[key]] for key in keys}
            self._sig = None
        return self._signals

    def _law(self, k, qe, dqe, dqa, qa, ref):  # pragma: no cover - abstract
        raise NotImplementedError


def check_choice(name: str, value, allowed: tuple) -> int:
    """The index of ``value`` in ``allowed``, or a :class:`ParameterError` naming ``name``."""
    if value not in allowed:
        raise ParameterError(name, value, f"must be one of {allowed}")
    return allowed.index(value)


class TaskSpacePD(EncoderController):
    """Abstract base of the task-space PD-type laws (APD, computed torque): gains
    ``Kp, Kv`` (2, 2), friction compensated at ``friction_velocity``; a subclass sets
    ``name``, ``law_id``, ``DEFAULT_KP``, ``DEFAULT_KV`` and ``torque_kernel``."""

    DEFAULT_KP: float
    DEFAULT_KV: float
    torque_kernel = (
        None  # staticmethod(kernel(P, me, qe, dqe, dqa, qed, dqed, ddqed, dqad, Kp, Kv, mode))
    )

    def __init__(
        self,
        model,
        trajectory,
        sample_time: float = 0.002,
        Kp=None,
        Kv=None,
        friction_velocity: str = "measured",
        velocity: str = "backward_difference",
        cutoff_hz: float = 100.0,
    ):
        from .observer import EncoderObserver

        super().__init__(
            model, trajectory, sample_time, EncoderObserver(model, sample_time, velocity, cutoff_hz)
        )
        self.Kp = Gains(self.DEFAULT_KP if Kp is None else Kp, "Kp")
        self.Kv = Gains(self.DEFAULT_KV if Kv is None else Kv, "Kv")
        self._fmode = check_choice("friction_velocity", friction_velocity, FRICTION_VELOCITY)
        self.friction_velocity = friction_velocity

    def settings(self) -> dict:
        return {
            "kind": self.name,
            "Kp": self.Kp.tolist(),
            "Kv": self.Kv.tolist(),
            "friction_velocity": self.friction_velocity,
            **self.observer.settings(),
        }

    def kernel_inputs(self):
        gains = np.zeros((3, 2, 2))
        gains[0], gains[1] = self.Kp, self.Kv
        iopts = np.array([self._fmode, 0, 0, 0], dtype=np.int64)
        return gains, iopts

    def _law(self, k, qe, dqe, dqa, qa, ref):
        qed, dqed, ddqed, _, dqad = ref
        return self.torque_kernel(
            self.model.P,
            self.model.me,
            qe,
            dqe,
            dqa,
            qed,
            dqed,
            ddqed,
            dqad,
            self.Kp,
            self.Kv,
            self._fmode,
        )
