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
from ..dynamics.distribution import distribute_min_norm
from ..dynamics.friction import friction
from ..dynamics.task import task_model
from ..errors import ParameterError
from ..kinematics.chain import wrap_angle
from .apd import FRICTION_VELOCITY
from .base import EncoderController, Gains
from .observer import EncoderObserver

MAPS = ("transpose", "pinv")
EPS_RATES = ("no_sdot", "difference")
FRICTION_PLACES = ("task", "joint")


@kernel
def map_to_task(S, v, use_pinv):
    """``S^T v`` or ``S^+ v = (S^T S)^{-1} S^T v`` (2,) for ``v`` (n,)."""
    a = np.zeros(2)
    for i in range(S.shape[0]):
        a[0] += S[i, 0] * v[i]
        a[1] += S[i, 1] * v[i]
    if not use_pinv:
        return a
    g00 = 0.0
    g01 = 0.0
    g11 = 0.0
    for i in range(S.shape[0]):
        g00 += S[i, 0] * S[i, 0]
        g01 += S[i, 0] * S[i, 1]
        g11 += S[i, 1] * S[i, 1]
    det = g00 * g11 - g01 * g01
    out = np.empty(2)
    out[0] = (g11 * a[0] - g01 * a[1]) / det
    out[1] = (g00 * a[1] - g01 * a[0]) / det
    return out


@kernel
def _mv(A, x):
    """``A x`` (2,) for a 2x2 ``A`` (written out: ``@`` inside a kernel calls BLAS)."""
    out = np.empty(2)
    out[0] = A[0, 0] * x[0] + A[0, 1] * x[1]
    out[1] = A[1, 0] * x[0] + A[1, 1] * x[1]
    return out


@kernel
def neighbour_differences(e):
    """``eps_i = e_i - e_{i+1}`` (cyclic) (n,), eq. (6)."""
    n = e.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = e[i] - e[(i + 1) % n]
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
    s (2,))``; ``integ`` is the updated ``int eps_e dt``."""
    Me, Ce, S, _, _, _, _, _, _ = task_model(P, me, qe, dqe)
    n = P.shape[0]
    e_a = np.empty(n)
    de_a = np.empty(n)
    for i in range(n):
        e_a[i] = wrap_angle(qad[i] - qa[i])
        de_a[i] = dqad[i] - dqa[i]
    eps_a = neighbour_differences(e_a)
    deps_a = neighbour_differences(de_a)
    eps_e = map_to_task(S, eps_a, use_pinv)
    if rate_mode == 0:
        deps_e = map_to_task(S, deps_a, use_pinv)
    elif first:
        deps_e = np.zeros(2)
    else:
        deps_e = (eps_e - eps_e_prev) / dt
    integ = integ + dt * eps_e
    e_t = qed - qe
    de_t = dqed - dqe
    e_cc = e_t + _mv(R, integ)
    de_cc = de_t + _mv(R, eps_e)
    s = de_cc + _mv(Pg, e_cc)
    dqer = dqed + _mv(R, eps_e) + _mv(Pg, e_cc)
    ddqer = ddqed + _mv(R, deps_e) + _mv(Pg, de_cc)
    tau_e = _mv(Me, ddqer) + _mv(Ce, dqer) + _mv(Kd, s)
    if fric_mode == 0:
        f = friction(P, dqa, 0.0)
    elif fric_mode == 1:
        f = friction(P, dqad, 0.0)
    else:
        f = np.zeros(n)
    if fric_place == 0:
        for i in range(n):
            tau_e[0] += S[i, 0] * f[i]
            tau_e[1] += S[i, 1] * f[i]
        tau = distribute_min_norm(S, tau_e)
    else:
        tau = distribute_min_norm(S, tau_e) + f
    return tau, integ, eps_a, eps_e, s


class Coordination(EncoderController):
    """The coordination controller (eqs. 2-16) on encoder-only feedback."""

    name = "coordination"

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
