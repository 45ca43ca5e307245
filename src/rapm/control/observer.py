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

import numpy as np

from .._jit import kernel
from ..errors import ParameterError, WorkspaceError
from ..kinematics.chain import wrap_angle
from ..kinematics.parallel import forward_kinematics, jacobian, solve_normal_2
from ..mechanism import Mechanism
from .base import check_number, check_sample_time

VELOCITY_ESTIMATORS = ("backward_difference", "filtered")


@kernel
def observe(P, qa, qa_prev, qe_guess, dqa_prev, dt, alpha):
    """One estimation step; returns ``(qe_hat, inconsistency, dqa_hat, dqe_hat, status)``
    with ``status`` that of :func:`rapm.kinematics.parallel.forward_kinematics`."""
    qe, r, _, status = forward_kinematics(P, qa, qe_guess, True, 1e-13, 30)
    n = P.shape[0]
    dqa = np.empty(n)
    for i in range(n):
        raw = wrap_angle(qa[i] - qa_prev[i]) / dt
        dqa[i] = alpha * dqa_prev[i] + (1.0 - alpha) * raw
    S, bad, _ = jacobian(P, qe)
    if bad >= 0:
        return qe, r, dqa, np.full(2, np.nan), 1
    dqe = solve_normal_2(S, dqa)
    return qe, r, dqa, dqe, status


class EncoderObserver:
    """Estimates ``qe, dqe, dqa`` from encoder angles with a named velocity estimator."""

    def __init__(
        self,
        model: Mechanism,
        sample_time: float,
        velocity: str = "backward_difference",
        cutoff_hz: float = 100.0,
    ):
        if velocity not in VELOCITY_ESTIMATORS:
            raise ParameterError("velocity", velocity, f"must be one of {VELOCITY_ESTIMATORS}")
        cutoff_hz = check_number("cutoff_hz", cutoff_hz, strict=True)
        self.model = model
        self.dt = check_sample_time(sample_time)
        self.velocity = velocity
        self.cutoff_hz = float(cutoff_hz)
        self.alpha = (
            math.exp(-2 * math.pi * cutoff_hz * sample_time) if velocity == "filtered" else 0.0
        )

    def settings(self) -> dict:
        return {"velocity": self.velocity, "cutoff_hz": self.cutoff_hz}

    def reset(self, qa) -> None:
        qa = np.asarray(qa, dtype=float)
        self._qa_prev = qa.copy()
        self._dqa = np.zeros(self.model.n)
        self._qe = self.model.forward_kinematics(qa)

    def update(self, qa):
        """``(qe_hat, inconsistency, dqa_hat, dqe_hat)`` from this sample's encoders."""
        qa = np.asarray(qa, dtype=float)
        qe, r, dqa, dqe, status = observe(
            self.model.P, qa, self._qa_prev, self._qe, self._dqa, self.dt, self.alpha
        )
        if status == 1:
            raise WorkspaceError(
                f"the encoder readings qa = {np.round(qa, 6).tolist()} rad do not assemble"
            )
        self._qa_prev = qa
        self._dqa = dqa
        self._qe = qe
        return qe, r, dqa, dqe
