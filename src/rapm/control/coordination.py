"""The coordination controller of Shang, Cong & Jiang (2009), eqs. (2)-(16).

    e_a   = qa_d - qa                                   (2)  joint tracking errors
    eps_a = [e_a1 - e_a2, e_a2 - e_a3, ..., e_an - e_a1]  (6)  neighbour differences
    eps_e = S^T eps_a          (map="transpose", eq. 8 as printed)
          | S^+ eps_a          (map="pinv", S^+ = (S^T S)^{-1} S^T: dimensionally a
                                task-space displacement)
    e_cc  = e_t + R int(eps_e) dt,   e_cc' = e_t' + R eps_e          (9), (10)
    s     = e_cc' + P e_cc                                          (11)
    qe_r' = qe_d' + R eps_e + P e_cc,  qe_r'' = qe_d'' + R eps_e' + P e_cc'   (13), (14)
    tau_e = Me qe_r'' + Ce qe_r' + S^T f_a + Kd s                   (15)
    tau_a = (S^T)^+ tau_e   (minimum-norm solution of S^T tau_a = tau_e)

Paper gains: ``R = diag(30)``, ``P = diag(100)``, ``Kd = diag(210)``.

Choices the paper leaves open, each explicit and switchable:

* ``map``: ``"transpose"`` (default, as printed) or ``"pinv"``;
* ``eps_rate``: ``"no_sdot"`` (default) takes ``eps_e' = map(S) eps_a'`` (drops the
  ``S'`` term, second order in the errors); ``"difference"`` takes the backward
  difference of ``eps_e`` over one sample (keeps it, one sample late);
* ``friction``: ``"task"`` (default, eq. 15: ``S^T f_a`` inside ``tau_e``, then
  distributed) or ``"joint"`` (``f_a`` added to each joint after distribution, like APD);
* ``friction_velocity``: ``"measured"`` (default), ``"desired"`` or ``"none"``;
* the integral ``int eps_e dt`` is a rectangle rule including the current sample.
"""

from __future__ import annotations

import numpy as np

from .._jit import kernel
from ..dynamics.distribution import distribute_min_norm_terms
from ..dynamics.friction import friction_one
from ..dynamics.task import task_terms
from ..errors import ParameterError
from ..kinematics.chain import wrap_angle
from ..kinematics.parallel import solve_normal_2_terms
from .base import FRICTION_VELOCITY, LAW_COORDINATION, EncoderController, Gains
from .observer import EncoderObserver

MAPS = ("transpose", "pinv")
EPS_RATES = ("no_sdot", "difference")
FRICTION_PLACES = ("task", "joint")


@kernel
def map_to_task_terms(S, v, use_pinv):
    """:func:`map_to_task` as two scalars (no array)."""
    if use_pinv:
        return solve_normal_2_terms(S, v)  # S^+ v = (S^T S)^{-1} S^T v
    a0 = 0.0
    a1 = 0.0
    for i in range(S.shape[0]):
        a0 += S[i, 0] * v[i]
        a1 += S[i, 1] * v[i]
    return a0, a1


@kernel
def map_to_task(S, v, use_pinv):
    """``S^T v`` or ``S^+ v = (S^T S)^{-1} S^T v`` (2,) for ``v`` (n,)."""
    out = np.empty(2)
    out[0], out[1] = map_to_task_terms(S, v, use_pinv)
    return out


@kernel
def _mv(A, x):
    """``A x`` (2,) for a 2x2 ``A`` (written out: ``@`` inside a kernel calls BLAS)."""
    out = np.empty(2)
    out[0] = A[0, 0] * x[0] + A[0, 1] * x[1]
    out[1] = A[1, 0] * x[0] + A[1, 1] * x[1]
    return out


@kernel
def _neighbour_differences_inplace(e):
    """``e_i <- e_i - e_{i+1}`` (cyclic), the numbers of :func:`neighbour_differences`."""
    n = e.shape[0]
    e0 = e[0]
    for i in range(n - 1):
        e[i] = e[i] - e[i + 1]
    e[n - 1] = e[n - 1] - e0


@kernel
def neighbour_differences(e):
    """``eps_i = e_i - e_{i+1}`` (cyclic) (n,), eq. (6)."""
    out = e.copy()
    _neighbour_differences_inplace(out)
    return out


@kernel
def coordination_torque(
    P,
    me,
    qe,
    dqe,
    dqa,
    qa,
    qed,
    dqed,
    ddqed,
    qad,
    dqad,
    integ,
    eps_e_prev,
    first,
    R,
    Pg,
    Kd,
    use_pinv,
    rate_mode,
    fric_place,
    fric_mode,
    dt,
):
    """One step of eqs. (2)-(16). Returns ``(tau (n,), integ (2,), eps_a (n,), eps_e (2,),
    s (2,))``; ``integ`` is the updated ``int eps_e dt``.

    Written on scalars (2-vectors as pairs, ``A x`` as in :func:`_mv`): the only arrays
    made are the ones returned and ``eps_a'``."""
    Me, Ce, S, _, _, _, _ = task_terms(P, me, qe, dqe)
    n = P.shape[0]
    eps_a = np.empty(n)
    deps_a = np.empty(n)
    for i in range(n):
        eps_a[i] = wrap_angle(qad[i] - qa[i])
        deps_a[i] = dqad[i] - dqa[i]
    _neighbour_differences_inplace(eps_a)
    _neighbour_differences_inplace(deps_a)
    ee0, ee1 = map_to_task_terms(S, eps_a, use_pinv)
    if rate_mode == 0:
        de0, de1 = map_to_task_terms(S, deps_a, use_pinv)
    elif first:
        de0 = 0.0
        de1 = 0.0
    else:
        de0 = (ee0 - eps_e_prev[0]) / dt
        de1 = (ee1 - eps_e_prev[1]) / dt
    i0 = integ[0] + dt * ee0
    i1 = integ[1] + dt * ee1
    # e_cc = e_t + R int, e_cc' = e_t' + R eps_e, s = e_cc' + P e_cc
    rx0 = R[0, 0] * ee0 + R[0, 1] * ee1
    rx1 = R[1, 0] * ee0 + R[1, 1] * ee1
    cc0 = (qed[0] - qe[0]) + (R[0, 0] * i0 + R[0, 1] * i1)
    cc1 = (qed[1] - qe[1]) + (R[1, 0] * i0 + R[1, 1] * i1)
    dc0 = (dqed[0] - dqe[0]) + rx0
    dc1 = (dqed[1] - dqe[1]) + rx1
    pc0 = Pg[0, 0] * cc0 + Pg[0, 1] * cc1
    pc1 = Pg[1, 0] * cc0 + Pg[1, 1] * cc1
    s0 = dc0 + pc0
    s1 = dc1 + pc1
    # qe_r' = qe_d' + R eps_e + P e_cc,  qe_r'' = qe_d'' + R eps_e' + P e_cc'
    vr0 = dqed[0] + rx0 + pc0
    vr1 = dqed[1] + rx1 + pc1
    ar0 = ddqed[0] + (R[0, 0] * de0 + R[0, 1] * de1) + (Pg[0, 0] * dc0 + Pg[0, 1] * dc1)
    ar1 = ddqed[1] + (R[1, 0] * de0 + R[1, 1] * de1) + (Pg[1, 0] * dc0 + Pg[1, 1] * dc1)
    # tau_e = Me qe_r'' + Ce qe_r' + Kd s
    t0 = (
        (Me[0, 0] * ar0 + Me[0, 1] * ar1)
        + (Ce[0, 0] * vr0 + Ce[0, 1] * vr1)
        + (Kd[0, 0] * s0 + Kd[0, 1] * s1)
    )
    t1 = (
        (Me[1, 0] * ar0 + Me[1, 1] * ar1)
        + (Ce[1, 0] * vr0 + Ce[1, 1] * vr1)
        + (Kd[1, 0] * s0 + Kd[1, 1] * s1)
    )
    if fric_place == 0:
        if fric_mode < 2:
            for i in range(n):
                v = dqa[i] if fric_mode == 0 else dqad[i]
                f = friction_one(P, i, v, 0.0)
                t0 += S[i, 0] * f
                t1 += S[i, 1] * f
        tau = distribute_min_norm_terms(S, t0, t1)
    else:
        tau = distribute_min_norm_terms(S, t0, t1)
        if fric_mode < 2:
            for i in range(n):
                v = dqa[i] if fric_mode == 0 else dqad[i]
                tau[i] = tau[i] + friction_one(P, i, v, 0.0)
    integ_out = np.empty(2)
    integ_out[0] = i0
    integ_out[1] = i1
    eps_e = np.empty(2)
    eps_e[0] = ee0
    eps_e[1] = ee1
    s = np.empty(2)
    s[0] = s0
    s[1] = s1
    return tau, integ_out, eps_a, eps_e, s


class Coordination(EncoderController):
    """The coordination controller (eqs. 2-16) on encoder-only feedback."""

    name = "coordination"
    law_id = LAW_COORDINATION
    _law_signals = ("eps_e", "s")

    def __init__(
        self,
        model,
        trajectory,
        sample_time: float = 0.002,
        R=30.0,
        P=100.0,
        Kd=210.0,
        map: str = "transpose",
        eps_rate: str = "no_sdot",
        friction: str = "task",
        friction_velocity: str = "measured",
        velocity: str = "backward_difference",
        cutoff_hz: float = 100.0,
    ):
        super().__init__(
            model, trajectory, sample_time, EncoderObserver(model, sample_time, velocity, cutoff_hz)
        )
        self.R = Gains(R, "R")
        self.P = Gains(P, "P")
        self.Kd = Gains(Kd, "Kd")
        for name, value, allowed in (
            ("map", map, MAPS),
            ("eps_rate", eps_rate, EPS_RATES),
            ("friction", friction, FRICTION_PLACES),
            ("friction_velocity", friction_velocity, FRICTION_VELOCITY),
        ):
            if value not in allowed:
                raise ParameterError(name, value, f"must be one of {allowed}")
        self.map = map
        self.eps_rate = eps_rate
        self.friction = friction
        self.friction_velocity = friction_velocity
        self.name = f"coordination_{map}"

    def settings(self) -> dict:
        return {
            "kind": "coordination",
            "R": self.R.tolist(),
            "P": self.P.tolist(),
            "Kd": self.Kd.tolist(),
            "map": self.map,
            "eps_rate": self.eps_rate,
            "friction": self.friction,
            "friction_velocity": self.friction_velocity,
            **self.observer.settings(),
        }

    def kernel_inputs(self):
        gains = np.zeros((3, 2, 2))
        gains[0], gains[1], gains[2] = self.R, self.P, self.Kd
        iopts = np.array(
            [
                FRICTION_VELOCITY.index(self.friction_velocity),
                1 if self.map == "pinv" else 0,
                EPS_RATES.index(self.eps_rate),
                FRICTION_PLACES.index(self.friction),
            ],
            dtype=np.int64,
        )
        return gains, iopts

    def _reset_law(self) -> None:
        self._integ = np.zeros(2)
        self._eps_e = np.zeros(2)
        self._first = True

    def _law(self, k, qe, dqe, dqa, qa, ref):
        qed, dqed, ddqed, qad, dqad = ref
        tau, self._integ, _eps_a, eps_e, s = coordination_torque(
            self.model.P,
            self.model.me,
            qe,
            dqe,
            dqa,
            qa,
            qed,
            dqed,
            ddqed,
            qad,
            dqad,
            self._integ,
            self._eps_e,
            self._first,
            self.R,
            self.P,
            self.Kd,
            self.map == "pinv",
            EPS_RATES.index(self.eps_rate),
            FRICTION_PLACES.index(self.friction),
            FRICTION_VELOCITY.index(self.friction_velocity),
            self.sample_time,
        )
        self._eps_e = eps_e
        self._first = False
        self._signals.update(eps_e=eps_e, s=s)
        return tau
