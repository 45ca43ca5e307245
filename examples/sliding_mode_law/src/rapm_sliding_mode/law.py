"""Task-space sliding-mode control with a boundary layer (Slotine & Li, *Applied
Nonlinear Control*, 1991, ch. 7; for parallel robots e.g. Kim et al., "Robust
nonlinear task space control for 6 DOF parallel manipulator", Automatica 2005):

    e = qe_d - qe,   s = e' + Lambda e
    qe_r' = qe_d' + Lambda e,   qe_r'' = qe_d'' + Lambda e'
    tau_e = Me qe_r'' + Ce qe_r' + S^T f_a(dqa) + K s + Ks sat(s / phi)
    tau   = (S^T)^+ tau_e        (minimum-norm distribution over the n actuators)

``sat`` is the unit saturation per coordinate: inside the boundary layer ``|s| < phi``
the switching term is linear (no chattering), outside it pushes with ``Ks`` [N].

A user's law in one file, written in plain Python on rapm's public API: the base
class :class:`rapm.control.Law` supplies the observer, the reference, reset/step/
signals/settings; this file supplies the parameter record, the law and its signals.
It runs in rapm's closed loop through the loop's Python path.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from rapm.control import Gain, Law, ObserverParams, Signal
from rapm.control.params import gain_array
from rapm.mechanism.kernels.point import wrap_angle


@dataclasses.dataclass(frozen=True, kw_only=True)
class SlidingModeParams(ObserverParams):
    """Gains of the sliding-mode law (SI units)."""

    Lambda: Gain = 60.0  # [1/s] sliding-surface slope
    K: Gain = 200.0  # [N s/m] linear feedback on s
    Ks: float = 5.0  # [N] switching gain
    phi: float = dataclasses.field(default=0.02, metadata={"strict": True})  # [m/s]
    friction_compensation: bool = True


class SlidingMode(Law):
    """Task-space sliding mode with a boundary layer, on encoder-only feedback."""

    name = "sliding_mode"
    label = "sliding mode"
    color = "#8c564b"
    Params = SlidingModeParams
    fair_gains = ("K", "Ks")
    #: What ``rapm compare`` tunes: a decade either side of the defaults.
    search_space: ClassVar = {"Lambda": (6.0, 600.0), "K": (20.0, 2000.0)}
    signals_spec = (
        Signal("s", "m", "m/s", "the sliding variable s = e' + Lambda e"),
        Signal("e_a", "n", "rad", "joint error qa_d - qa_hat, wrapped to (-pi, pi]"),
    )

    def __init__(self, model, trajectory, sample_time=0.002, **parameters):
        super().__init__(model, trajectory, sample_time, **parameters)
        p = self.params
        self._L, self._K = gain_array(p.Lambda), gain_array(p.K)

    def law(self, k, est, ref):
        m = self.model
        e = ref.qe - est.qe
        de = ref.dqe - est.dqe
        s = de + self._L @ e
        Me, Ce = m.task_dynamics(est.qe, est.dqe)
        S = m.jacobian(est.qe)
        tau_e = Me @ (ref.ddqe + self._L @ de) + Ce @ (ref.dqe + self._L @ e)
        tau_e = tau_e + self._K @ s + self.params.Ks * np.clip(s / self.params.phi, -1.0, 1.0)
        if self.params.friction_compensation:
            tau_e = tau_e + S.T @ m.friction(est.dqa)
        tau = S @ np.linalg.solve(S.T @ S, tau_e)  # (S^T)^+ tau_e
        # angle differences wrapped: on the paper's circle qa_2 crosses +-pi, where the
        # plain difference ref.qa - est.qa jumps by 2 pi
        e_a = np.array([wrap_angle(a - b) for a, b in zip(ref.qa, est.qa, strict=True)])
        return tau, {"s": s, "e_a": e_a}
