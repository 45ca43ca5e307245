"""Conventional sliding-mode control in task space, with a boundary layer or as a
super-twisting algorithm (Slotine & Li, *Applied Nonlinear Control*, 1991, ch. 7;
Levant, "Sliding order and sliding accuracy in sliding mode control", IJC 58, 1993):

    e = qe_d - qe,   s = e' + Lambda e                         (m,) [m/s]
    qe_r' = qe_d' + Lambda e,   qe_r'' = qe_d'' + Lambda e'
    tau_e = Me qe_r'' + Ce qe_r' + K s + u_sw                  (m,) [N]
    tau   = (S^T)^+ tau_e + f_a                                (n,) [N m]

with the switching term ``u_sw`` per task coordinate ``j``:

* ``variant = "boundary_layer"``: ``u_sw,j = Ks sat(s_j / phi)`` -- inside the layer
  ``|s_j| < phi`` [m/s] a linear gain ``Ks / phi``, outside a push ``Ks`` [N]. A thin
  layer switches at the sample rate (chatter); a thick one does not.
* ``variant = "super_twisting"``: ``u_sw,j = k1 |s_j|^(1/2) sgn(s_j) + v_j``,
  ``v_j' = k2 sgn(s_j)`` (``v`` integrated by a rectangle rule over one sample, from 0):
  a continuous control whose integral term absorbs a slowly varying disturbance.

``f_a`` is the model friction in joint space (``friction_velocity``, as APD); ``Me, Ce,
S`` at the estimated state. Written for any task dimension ``m = S.shape[1]``.

On a platform machine (m = 3, ``qe = [px, py, phi]``; :func:`sliding_mode_platform_step`)
the error's angle is wrapped to (-pi, pi], the generalised gravity ``g(qe)`` is added to
``tau_e``, and ``s = [s_x, s_y, s_phi]`` is [m/s, m/s, rad/s]. ``Lambda`` [1/s] is a rate
(one number: the same on the three axes); ``K`` [N s/m] a damping in force units (one
number ``k``: ``diag(k, k, k L^2)``, the rotation's in N m s/rad, L the characteristic
length; three numbers or a 3 x 3 matrix as given). The switching term works on the
surface in metres, ``sigma = [s_x, s_y, L s_phi]`` [m/s]: the scalars ``Ks`` [N],
``phi`` [m/s], ``k1``, ``k2`` act on ``sigma_j`` as on a point machine and the rotation's
force is applied as the moment ``L u_sw,phi`` [N m] (the force at the distance L), so the
``u_switch`` signal is [N, N, N m] and ``v`` is kept in force units [N].
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, Literal, NamedTuple

import numpy as np

from .._jit import inline_kernel
from ..mechanism.kernels.actuators import add_compensation
from .law import Law, Signal
from .params import FRICTION_VELOCITY, FrictionVelocity, Gain, ObserverParams, gain_array
from .platform_laws import (
    _matvec_add,
    _nan,
    model_terms,
    wrap_task_error,
)
from .platform_laws import distribute_into as platform_distribute_into
from .task_space import (
    TaskScratch,
    distribute_into,
    record_signals,
    sliding_variables_into,
    task_dim,
    task_matrices_into,
    task_scratch,
)

VARIANTS = ("boundary_layer", "super_twisting")


@dataclasses.dataclass(frozen=True, kw_only=True)
class SlidingModeParams(ObserverParams):
    """Surface, linear and switching gains (SI units)."""

    Lambda: Gain = 60.0  # [1/s] slope of the sliding surface
    K: Gain = 200.0  # [N s/m] linear feedback on s
    variant: Literal["boundary_layer", "super_twisting"] = "boundary_layer"
    Ks: float = 5.0  # [N] switching gain (boundary layer)
    phi: float = dataclasses.field(default=0.02, metadata={"strict": True})  # [m/s]
    k1: float = 10.0  # [N / (m/s)^(1/2)] super-twisting proportional gain
    k2: float = 100.0  # [N/s] super-twisting integral gain
    friction_velocity: FrictionVelocity = "measured"


class SlidingModeGains(NamedTuple):
    L: np.ndarray  # (m, m) [1/s]
    K: np.ndarray  # (m, m) [N s/m]
    variant: int  # VARIANTS index
    Ks: float
    phi: float
    k1: float
    k2: float
    dt: float  # [s]
    friction_mode: int


class SlidingModeState(NamedTuple):
    work: TaskScratch
    s: np.ndarray  # (m,) [m/s]
    vr: np.ndarray  # (m,) qe_r' [m/s]
    ar: np.ndarray  # (m,) qe_r'' [m/s^2]
    usw: np.ndarray  # (m,) [N] the switching force
    v: np.ndarray  # (m,) [N] the super-twisting integral


@inline_kernel
def sliding_mode_step(model, g, state, est, ref, tau, sig):
    """The sliding-mode step; signals ``s`` (m) [m/s], ``u_switch`` (m) [N]."""
    w = state.work
    Me, Ce, tau_e = w.Me, w.Ce, w.tau_e
    s, vr, ar, usw, v = state.s, state.vr, state.ar, state.usw, state.v
    task_matrices_into(model, est.qe, est.dqe, Me, Ce)
    S = model.S
    m = S.shape[1]
    L = g.L
    sliding_variables_into(L, ref, est, s, vr, ar)
    for a in range(m):
        x = s[a]
        if g.variant == 0:
            r = x / g.phi
            usw[a] = g.Ks * (1.0 if r > 1.0 else (-1.0 if r < -1.0 else r))
        else:
            sg = 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)
            v[a] += g.dt * g.k2 * sg
            usw[a] = g.k1 * math.sqrt(abs(x)) * sg + v[a]
    for a in range(m):
        acc = usw[a]
        for b in range(m):
            acc += Me[a, b] * ar[b] + Ce[a, b] * vr[b] + g.K[a, b] * s[b]
        tau_e[a] = acc
    distribute_into(S, tau_e, w.A, w.y, tau)
    add_compensation(model.P, tau, est.dqa, ref.dqa, g.friction_mode)
    record_signals(sig, s, usw)


class SlidingModePlatformGains(NamedTuple):
    L: np.ndarray  # (3, 3) [1/s]
    K: np.ndarray  # (3, 3) [N s/m; N m s/rad for phi]
    variant: int  # VARIANTS index
    Ks: float  # [N]
    phi: float  # [m/s]
    k1: float  # [N / (m/s)^(1/2)]
    k2: float  # [N/s]
    dt: float  # [s]
    friction_mode: int
    length: float  # [m] the characteristic length L


@inline_kernel
def sliding_mode_platform_step(model, g, state, est, ref, tau, sig):
    """The sliding-mode step on a platform (``model`` a
    :class:`~.platform_laws.PlatformKernelModel`; see the module): ``tau = (S^T)^+ (Me
    qe_r'' + Ce qe_r' + g + K s + u_sw) + f_a``; signals ``s`` [m/s, m/s, rad/s],
    ``u_switch`` [N, N, N m]."""
    if not model_terms(model, est):
        _nan(tau)
        return
    pw = model.pw
    s, vr, ar, usw, v = state.s, state.vr, state.ar, state.usw, state.v
    e = model.v[0]
    de = model.v[1]
    for j in range(3):
        e[j] = wrap_task_error(ref.qe, est.qe, j)
        de[j] = ref.dqe[j] - est.dqe[j]
    L = g.L
    for a in range(3):
        le = 0.0
        lde = 0.0
        for b in range(3):
            le += L[a, b] * e[b]
            lde += L[a, b] * de[b]
        s[a] = de[a] + le
        vr[a] = ref.dqe[a] + le
        ar[a] = ref.ddqe[a] + lde
    for a in range(3):
        arm = g.length if a == 2 else 1.0  # the rotation's surface as an arc rate [m/s]
        x = arm * s[a]
        if g.variant == 0:
            r = x / g.phi
            u = g.Ks * (1.0 if r > 1.0 else (-1.0 if r < -1.0 else r))
        else:
            sg = 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)
            v[a] += g.dt * g.k2 * sg
            u = g.k1 * math.sqrt(abs(x)) * sg + v[a]
        usw[a] = arm * u  # [N], the rotation's a moment [N m]
    te = model.v[2]
    for j in range(3):
        te[j] = pw.g[j] + usw[j]
    _matvec_add(te, pw.Me, ar)
    _matvec_add(te, pw.Ce, vr)
    _matvec_add(te, g.K, s)
    if platform_distribute_into(model.S, te, tau, pw.A, model.v[3]):
        add_compensation(model.T, tau, est.dqa, ref.dqa, g.friction_mode)
    for j in range(3):
        sig[j] = s[j]
        sig[3 + j] = usw[j]


class SlidingMode(Law):
    """Task-space sliding mode (boundary layer or super-twisting) on encoder feedback."""

    name = "smc"
    label = "sliding mode"
    color = "#8c564b"
    linestyle = ":"
    Params = SlidingModeParams
    kernel = sliding_mode_step
    fair_gains = ("K", "Ks", "k1", "k2")
    signals_spec = (
        Signal(
            "s", "m", "m/s", "the sliding variable s = e' + Lambda e (on a platform phi in rad/s)"
        ),
        Signal("u_switch", "m", "N", "the switching force (on a platform phi's in N m)"),
    )
    search_space: ClassVar[dict] = {
        "Lambda": (5.0, 200.0),
        "K": (10.0, 2000.0),
        "Ks": (0.0, 50.0),
        "phi": (1.0e-3, 0.5),
    }
    references: ClassVar[dict] = {
        "boundary_layer": {"variant": "boundary_layer"},
        "super_twisting": {"variant": "super_twisting"},
    }
    variants: ClassVar[dict] = {
        "boundary_layer": {"variant": "boundary_layer"},
        "super_twisting": {"variant": "super_twisting"},
    }

    def kernel_params(self):
        p = self.params
        return SlidingModeGains(
            gain_array(p.Lambda),
            gain_array(p.K),
            VARIANTS.index(p.variant),
            p.Ks,
            p.phi,
            p.k1,
            p.k2,
            self.sample_time,
            FRICTION_VELOCITY.index(p.friction_velocity),
        )

    def initial_state(self):
        m = 3 if getattr(self, "_platform", False) else task_dim(self.model)
        z = np.zeros
        return SlidingModeState(task_scratch(m), z(m), z(m), z(m), z(m), z(m))
