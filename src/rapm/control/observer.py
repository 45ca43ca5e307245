"""State estimation from the encoders alone.

``qe_hat`` is the least-squares forward kinematics over all ``n`` encoders (started
from the previous estimate); its residual is the *encoder inconsistency*. Joint rates
come from one of two named estimators on the encoder angles:

* ``"backward_difference"`` (default): ``dqa_k = (qa_k - qa_{k-1}) / T_s``;
* ``"filtered"``: that difference through a first-order low-pass of cut-off
  ``cutoff_hz``, ``dqa_k = a dqa_{k-1} + (1 - a) (qa_k - qa_{k-1}) / T_s``,
  ``a = exp(-2 pi cutoff_hz T_s)``.

``dqe_hat = S(qe_hat)^+ dqa_hat`` (least squares, consistent with the FK). At
``k = 0`` the previous reading is the first one: the machine is assumed at rest.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import inline_kernel, kernel, llvm_inline_kernel
from ..errors import WorkspaceError
from ..mechanism import Mechanism
from ..mechanism.kernels.point import (
    gauss_newton_into,
    jacobian_into,
    solve_normal_2_terms,
    wrap_angle,
)
from .params import ObserverParams, check_sample_time
from .platform_laws import platform_observe, platform_observer_work


@kernel
def observe(P, qa, qa_prev, qe_guess, dqa_prev, dt, alpha):
    """One estimation step; returns ``(qe_hat, inconsistency, dqa_hat, dqe_hat, status)``
    with ``status`` that of :func:`rapm.kinematics.parallel.forward_kinematics`."""
    n = P.shape[0]
    w = ObserverWork(np.empty(n), np.empty((n, 2)), np.empty(n), np.empty(n), np.empty(n))
    x, y, d0, d1, status = observe_core(P, qa, qa_prev, qe_guess, dqa_prev, dt, alpha, w)
    qe = np.empty(2)
    qe[0] = x
    qe[1] = y
    dqe = np.empty(2)
    dqe[0] = d0
    dqe[1] = d1
    return qe, w.r, w.dqa, dqe, status


class ObserverWork(NamedTuple):
    """Scratch of :func:`observe_core` (allocated once per run; overwritten each step)."""

    r: np.ndarray  # (n,) the FK residual (the encoder inconsistency)
    S: np.ndarray  # (n, 2) the Jacobian at the estimate
    cq: np.ndarray  # (n,) cos of the link angles
    sq: np.ndarray  # (n,) sin of the link angles
    dqa: np.ndarray  # (n,) the joint rate estimate


def observer_work(n: int) -> ObserverWork:
    """Fresh :class:`ObserverWork` for ``n`` chains."""
    return ObserverWork(np.zeros(n), np.zeros((n, 2)), np.zeros(n), np.zeros(n), np.zeros(n))


@llvm_inline_kernel
def observe_core(P, qa, qa_prev, qe_guess, dqa_prev, dt, alpha, w):
    """:func:`observe` on the scratch ``w`` (:class:`ObserverWork`; allocates nothing):
    ``(x, y, dqe0, dqe1, status)`` with the residual in ``w.r`` and ``dqa_hat`` in
    ``w.dqa`` (``dqe`` NaN with status 1). The Jacobian for ``dqe`` is the one of the
    Gauss-Newton iteration's last residual, evaluated at the returned point when it
    converged (the same numbers as :func:`~rapm.kinematics.parallel.jacobian` there),
    else evaluated afresh."""
    r, S, cq, sq, dqa = w
    # int(): numba types it as forward_kinematics' callers' int64, not as the literal 30,
    # so gauss_newton_into compiles once for both (not twice on a cold cache)
    max_iter = int(30)  # noqa: UP018, RUF046
    x, y, _, status = gauss_newton_into(
        P, qa, qe_guess[0], qe_guess[1], 1e-13, max_iter, r, S, cq, sq
    )
    n = P.shape[0]
    for i in range(n):
        raw = wrap_angle(qa[i] - qa_prev[i]) / dt
        dqa[i] = alpha * dqa_prev[i] + (1.0 - alpha) * raw
    if status != 0:
        bad, _ = jacobian_into(P, x, y, S)
        if bad >= 0:
            return x, y, np.nan, np.nan, 1
    d0, d1 = solve_normal_2_terms(S, dqa)
    return x, y, d0, d1, status


class Estimate(NamedTuple):
    """What a law sees of the machine at one sample (the observer's output)."""

    qe: np.ndarray  # (m,) [m] least-squares FK of the encoders
    dqe: np.ndarray  # (m,) [m/s]
    qa: np.ndarray  # (n,) [rad] the encoder readings
    dqa: np.ndarray  # (n,) [rad/s] estimated joint rates
    inconsistency: np.ndarray  # (n,) [rad] qa - IK(qe_hat)


class ObserverData(NamedTuple):
    """The observer's constants and memory, as compiled kernels read them."""

    alpha: float
    dt: float
    qa_prev: np.ndarray  # (n,) updated in place
    dqa_prev: np.ndarray  # (n,)
    qe_prev: np.ndarray  # (m,)


@inline_kernel
def observe_into(P, obs, qa, est, w):
    """:func:`observe` with the memory in ``obs`` (:class:`ObserverData`) and the result
    written into ``est`` (:class:`Estimate`); both updated in place, ``w`` the scratch
    (:class:`ObserverWork`). Allocates nothing. Returns the status (1: the readings do
    not assemble; then nothing is updated)."""
    alpha, dt, qa_prev, dqa_prev, qe_prev = obs  # locals: no refcounting per element
    e_qe, e_dqe, e_qa, e_dqa, e_inc = est
    x, y, d0, d1, st = observe_core(P, qa, qa_prev, qe_prev, dqa_prev, dt, alpha, w)
    if st == 1:
        return st
    r = w.r
    dqa = w.dqa
    n = qa.shape[0]
    for i in range(n):
        e_qa[i] = qa[i]
        e_dqa[i] = dqa[i]
        e_inc[i] = r[i]
        qa_prev[i] = qa[i]
        dqa_prev[i] = dqa[i]
    e_qe[0] = x
    e_qe[1] = y
    e_dqe[0] = d0
    e_dqe[1] = d1
    qe_prev[0] = x
    qe_prev[1] = y
    return st


class EncoderObserver:
    """Estimates ``qe, dqe, dqa`` from encoder angles with a named velocity estimator.

    Its memory (:attr:`data`) and its last estimate (:attr:`estimate`) are arrays
    updated in place, so a compiled law step can run it without a copy.
    """

    def __init__(
        self,
        model: Mechanism,
        sample_time: float,
        velocity: str = "backward_difference",
        cutoff_hz: float = 100.0,
    ):
        self.params = ObserverParams(velocity=velocity, cutoff_hz=cutoff_hz)
        self.model = model
        self.dt = check_sample_time(sample_time)
        self.alpha = (
            math.exp(-2 * math.pi * self.params.cutoff_hz * self.dt)
            if self.params.velocity == "filtered"
            else 0.0
        )
        n, m = model.n, getattr(model, "task_dim", 2)
        self._platform = getattr(model, "task", "point") == "platform"
        self.data = ObserverData(self.alpha, self.dt, np.zeros(n), np.zeros(n), np.zeros(m))
        self.estimate = Estimate(np.zeros(m), np.zeros(m), np.zeros(n), np.zeros(n), np.zeros(n))

    def settings(self) -> dict:
        return self.params.settings()

    def reset(self, qa) -> None:
        qa = np.asarray(qa, dtype=float)
        self.data.qa_prev[:] = qa
        self.data.dqa_prev[:] = 0.0
        self.data.qe_prev[:] = self.model.forward_kinematics(qa)

    def update(self, qa):
        """``(qe_hat, inconsistency, dqa_hat, dqe_hat)`` from this sample's encoders
        (copies; :attr:`estimate` holds the same numbers in place)."""
        qa = np.ascontiguousarray(qa, dtype=float)
        d, e = self.data, self.estimate
        # what observe_into does, with array arguments only (records of arrays are slow
        # to pass from Python to a compiled function)
        if self._platform:  # the platform's kernels (rapm.control.platform_laws)
            qe, r, dqa, dqe, st = _platform_update(self.model, qa, d)
        else:
            qe, r, dqa, dqe, st = observe(
                self.model.P, qa, d.qa_prev, d.qe_prev, d.dqa_prev, d.dt, d.alpha
            )
        if st == 1:
            raise WorkspaceError(
                f"the encoder readings qa = {np.round(qa, 6).tolist()} rad do not assemble"
            )
        e.qa[:], e.dqa[:], e.inconsistency[:], e.qe[:], e.dqe[:] = qa, dqa, r, qe, dqe
        d.qa_prev[:], d.dqa_prev[:], d.qe_prev[:] = qa, dqa, qe
        return e.qe.copy(), e.inconsistency.copy(), e.dqa.copy(), e.dqe.copy()


def _platform_update(model, qa, d):
    w = platform_observer_work(model.n)
    st = platform_observe(model.T, qa, d.qa_prev, d.qe_prev, d.dqa_prev, d.dt, d.alpha, w)
    return w.x.copy(), w.pw.r.copy(), w.dqa.copy(), w.dqe.copy(), st
