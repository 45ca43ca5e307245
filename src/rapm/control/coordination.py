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

import dataclasses
from typing import ClassVar, Literal, NamedTuple

import numpy as np

from .._jit import inline_kernel, kernel, llvm_inline_kernel
from ..mechanism.kernels.actuators import distribute_min_norm_into, friction_one
from ..mechanism.kernels.point import solve_normal_2_terms, task_terms_into, wrap_angle
from .law import Law, Signal
from .params import FRICTION_VELOCITY, FrictionVelocity, Gain, ObserverParams, gain_array
from .task_space import neighbour_differences_inplace

MAPS = ("transpose", "pinv")
EPS_RATES = ("no_sdot", "difference")
FRICTION_PLACES = ("task", "joint")


@dataclasses.dataclass(frozen=True, kw_only=True)
class CoordinationParams(ObserverParams):
    """The coordination controller's gains (the paper's by default) and the choices the
    paper leaves open (see the module docstring)."""

    R: Gain = 30.0
    P: Gain = 100.0  # [1/s]
    Kd: Gain = 210.0  # [N s/m]
    map: Literal["transpose", "pinv"] = "transpose"
    eps_rate: Literal["no_sdot", "difference"] = "no_sdot"
    friction: Literal["task", "joint"] = "task"
    friction_velocity: FrictionVelocity = "measured"


class CoordinationGains(NamedTuple):
    """:class:`CoordinationParams` as the kernel reads them."""

    R: np.ndarray  # (m, m)
    P: np.ndarray  # (m, m) [1/s]
    Kd: np.ndarray  # (m, m) [N s/m]
    use_pinv: bool  # map == "pinv"
    rate_mode: int  # index in EPS_RATES
    friction_place: int  # index in FRICTION_PLACES
    friction_mode: int  # index in FRICTION_VELOCITY
    dt: float  # the sample time [s]


class CoordinationState(NamedTuple):
    """The law's memory (updated in place)."""

    integ: np.ndarray  # (m,) int eps_e dt
    eps_e_prev: np.ndarray  # (m,) the previous sample's eps_e
    first: np.ndarray  # (1,) 1.0 until the first step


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
def neighbour_differences(e):
    """``eps_i = e_i - e_{i+1}`` (cyclic) (n,), eq. (6)."""
    out = e.copy()
    neighbour_differences_inplace(out)
    return out


@llvm_inline_kernel
def coordination_into(model, g, state, est, ref, tau):
    """One step of eqs. (2)-(16) from the estimate ``est`` and the reference row ``ref``,
    with the memory ``state`` (:class:`CoordinationState`, updated in place): the
    torques into ``tau`` (n,), ``eps_a`` into ``model.work[0]``; returns ``(eps_e0,
    eps_e1, s0, s1)``.

    Written on scalars (2-vectors as pairs, ``A x`` written out) on the model's scratch
    (``S`` into ``model.S``, ``eps_a, eps_a'`` into ``model.work``): allocates nothing."""
    P = model.P
    qe, dqe, dqa, qa = est.qe, est.dqe, est.dqa, est.qa
    qed, dqed, ddqed, qad, dqad = ref.qe, ref.dqe, ref.ddqe, ref.qa, ref.dqa
    R, Pg, Kd, dt = g.R, g.P, g.Kd, g.dt
    S = model.S
    me00, me01, me10, me11, ce00, ce01, ce10, ce11, _, _ = task_terms_into(P, model.me, qe, dqe, S)
    n = P.shape[0]
    eps_a = model.work[0]
    deps_a = model.work[1]
    for i in range(n):
        eps_a[i] = wrap_angle(qad[i] - qa[i])
        deps_a[i] = dqad[i] - dqa[i]
    neighbour_differences_inplace(eps_a)
    neighbour_differences_inplace(deps_a)
    ee0, ee1 = map_to_task_terms(S, eps_a, g.use_pinv)
    if g.rate_mode == 0:
        de0, de1 = map_to_task_terms(S, deps_a, g.use_pinv)
    elif state.first[0] != 0.0:
        de0 = 0.0
        de1 = 0.0
    else:
        de0 = (ee0 - state.eps_e_prev[0]) / dt
        de1 = (ee1 - state.eps_e_prev[1]) / dt
    i0 = state.integ[0] + dt * ee0
    i1 = state.integ[1] + dt * ee1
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
    t0 = (me00 * ar0 + me01 * ar1) + (ce00 * vr0 + ce01 * vr1) + (Kd[0, 0] * s0 + Kd[0, 1] * s1)
    t1 = (me10 * ar0 + me11 * ar1) + (ce10 * vr0 + ce11 * vr1) + (Kd[1, 0] * s0 + Kd[1, 1] * s1)
    fric_mode = g.friction_mode
    if g.friction_place == 0:
        if fric_mode < 2:
            for i in range(n):
                v = dqa[i] if fric_mode == 0 else dqad[i]
                f = friction_one(P, i, v, 0.0)
                t0 += S[i, 0] * f
                t1 += S[i, 1] * f
        distribute_min_norm_into(S, t0, t1, tau)
    else:
        distribute_min_norm_into(S, t0, t1, tau)
        if fric_mode < 2:
            for i in range(n):
                v = dqa[i] if fric_mode == 0 else dqad[i]
                tau[i] = tau[i] + friction_one(P, i, v, 0.0)
    state.integ[0] = i0
    state.integ[1] = i1
    state.eps_e_prev[0] = ee0
    state.eps_e_prev[1] = ee1
    state.first[0] = 0.0
    return ee0, ee1, s0, s1


@kernel
def coordination_torque(model, g, state, est, ref):
    """:func:`coordination_into` returning ``(tau (n,), eps_a (n,), eps_e0, eps_e1, s0,
    s1)`` as new arrays."""
    tau = np.empty(model.P.shape[0])
    ee0, ee1, s0, s1 = coordination_into(model, g, state, est, ref, tau)
    return tau, model.work[0].copy(), ee0, ee1, s0, s1


@inline_kernel
def coordination_step(model, params, state, est, ref, tau, sig):
    """The coordination law step (the :class:`~.law.Law` kernel form); signals
    ``eps_e`` (m), ``s`` (m)."""
    ee0, ee1, s0, s1 = coordination_into(model, params, state, est, ref, tau)
    sig[0] = ee0
    sig[1] = ee1
    sig[2] = s0
    sig[3] = s1


class Coordination(Law):
    """The coordination controller (eqs. 2-16) on encoder-only feedback; its ``name`` is
    ``coordination_<map>``."""

    name = "coordination"
    label = "coordination"
    #: The same box for both maps, a decade or more either side of the paper's gains.
    search_space: ClassVar = {"R": (0.1, 300.0), "P": (10.0, 1000.0), "Kd": (20.0, 2000.0)}
    variants: ClassVar = {"pinv": {"map": "pinv"}, "transpose": {"map": "transpose"}}
    references: ClassVar = {"paper": {"R": 30.0, "P": 100.0, "Kd": 210.0, "map": "pinv"}}
    variant_looks: ClassVar = {
        "transpose": {"color": "#d62728", "label": "Coordination (Sᵀ, eq. 8)"},
        "pinv": {"color": "#2ca02c", "label": "Coordination (S⁺)"},
        "pinv_fair": {
            "color": "#9467bd",
            "label": "Coordination (S⁺), torque ≤ APD's",
            "linestyle": "-.",
        },
    }
    Params = CoordinationParams
    kernel = coordination_step
    fair_gains = ("P", "Kd")
    signals_spec = (
        Signal("eps_e", "m", "m (pinv map) or rad^2/m (transpose map)", "eps_e, eq. (8)"),
        Signal("s", "m", "m/s", "the sliding variable s, eq. (11)"),
    )

    def __init__(self, model, trajectory, sample_time: float = 0.002, **parameters):
        super().__init__(model, trajectory, sample_time, **parameters)
        self.name = f"coordination_{self.params.map}"

    def settings(self) -> dict:
        return {**super().settings(), "kind": "coordination"}

    def kernel_params(self):
        p = self.params
        return CoordinationGains(
            gain_array(p.R),
            gain_array(p.P),
            gain_array(p.Kd),
            p.map == "pinv",
            EPS_RATES.index(p.eps_rate),
            FRICTION_PLACES.index(p.friction),
            FRICTION_VELOCITY.index(p.friction_velocity),
            self.sample_time,
        )

    def initial_state(self):
        m = getattr(self.model, "task_dim", 2)
        return CoordinationState(np.zeros(m), np.zeros(m), np.ones(1))
