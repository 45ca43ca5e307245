"""Computed torque with a nonlinear PD in task space (in the manner of Shang & Cong,
"Nonlinear computed torque control for a high-speed planar parallel manipulator",
Mechatronics 19, 2009):

    tau = (S^T)^+ (Me (qe_d'' + Kv phi_v(e') + Kp phi_p(e)) + Ce qe') + f_a,   e = qe_d - qe,

with ``phi`` acting on the error vector's length (rotation invariant; ``phi(0) = 0``):

* ``shape = "tanh"`` (saturating): ``phi(e) = w tanh(|e| / w) e / |e|`` -- the linear PD
  for ``|e| << w``, a bounded push ``Kp w`` for ``|e| >> w``;
* ``shape = "power"`` (fractional power): ``phi(e) = w (|e| / w)^alpha e / |e|``,
  ``0 < alpha <= 1`` -- stiffer than linear below ``|e| = w`` (finite-time-like
  convergence), softer above; ``alpha = 1`` is the linear PD.

``w`` is ``width`` [m] for ``phi_p`` and ``rate_width`` [m/s] for ``phi_v``. The gains
are given as ``Kp, Kv`` or as ``omega, zeta`` (``Kp = omega^2 I``, ``Kv = 2 zeta omega
I``), as for :mod:`.computed_torque`; ``f_a`` is the model friction in joint space
(``friction_velocity``). Written for any task dimension ``m = S.shape[1]``.

On a platform machine (m = 3, ``qe = [px, py, phi]``; :func:`nonlinear_ct_platform_step`)
the law adds the generalised gravity ``g(qe)`` to the task force and wraps the error's
angle to (-pi, pi]. The shaping acts on the length of the error measured in metres,
``[e_x, e_y, L e_phi]`` (L the characteristic length, so a rotation counts as the arc it
moves a point at L), and the shaped angle is divided by L again: one ``width`` [m] and
one ``rate_width`` [m/s] for all three coordinates, and the shaped errors ``phi_e,
phi_de`` are [m, m, rad] and [m/s, m/s, rad/s]. ``Kp`` [1/s^2] and ``Kv`` [1/s] are
rates: one number is the same on all three axes, three numbers (or a 3 x 3 matrix) are
[x, y, phi] as given.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, Literal, NamedTuple

import numpy as np

from .._jit import inline_kernel
from ..mechanism.kernels.actuators import add_compensation
from .computed_torque import ComputedTorqueParams
from .law import Law, Signal
from .params import FRICTION_VELOCITY, gain_array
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
    task_dim,
    task_matrices_into,
    task_scratch,
)

SHAPES = ("tanh", "power")


@dataclasses.dataclass(frozen=True, kw_only=True)
class NonlinearCTParams(ComputedTorqueParams):
    """Computed-torque gains (``Kp, Kv`` or ``omega, zeta``) and the nonlinear PD."""

    shape: Literal["tanh", "power"] = "tanh"
    width: float = dataclasses.field(default=1.0e-3, metadata={"strict": True})  # [m]
    rate_width: float = dataclasses.field(default=0.05, metadata={"strict": True})  # [m/s]
    alpha: float = dataclasses.field(default=0.7, metadata={"strict": True})  # power shape

    def check(self):
        super().check()
        if self.alpha > 1.0:
            from ..errors import ParameterError

            raise ParameterError("alpha", self.alpha, "must be in (0, 1] (1: the linear PD)")


class NonlinearCTGains(NamedTuple):
    Kp: np.ndarray  # (m, m) [1/s^2]
    Kv: np.ndarray  # (m, m) [1/s]
    friction_mode: int  # FRICTION_VELOCITY index
    shape: int  # SHAPES index
    width: float  # [m]
    rate_width: float  # [m/s]
    alpha: float


class NonlinearCTState(NamedTuple):
    work: TaskScratch
    pe: np.ndarray  # (m,) phi_p(e) [m]
    pde: np.ndarray  # (m,) phi_v(e') [m/s]


@inline_kernel
def shaped_into(x, out, shape, w, alpha):
    """``out = phi(x)`` (see the module) for a vector ``x`` (m,); ``w > 0`` its width."""
    m = x.shape[0]
    r2 = 0.0
    for a in range(m):
        r2 += x[a] * x[a]
    r = math.sqrt(r2)
    if r == 0.0:
        for a in range(m):
            out[a] = 0.0
        return
    if shape == 0:
        g = w * math.tanh(r / w) / r
    else:
        g = w * (r / w) ** alpha / r
    for a in range(m):
        out[a] = g * x[a]


@inline_kernel
def nonlinear_ct_step(model, g, state, est, ref, tau, sig):
    """The nonlinear computed-torque step; signals ``phi_e`` (m) [m], ``phi_de`` (m)
    [m/s]."""
    w = state.work
    Me, Ce, tau_e, pe, pde = w.Me, w.Ce, w.tau_e, state.pe, state.pde
    task_matrices_into(model, est.qe, est.dqe, Me, Ce)
    S = model.S
    m = S.shape[1]
    for a in range(m):  # e and e' first, shaped in place
        pe[a] = ref.qe[a] - est.qe[a]
        pde[a] = ref.dqe[a] - est.dqe[a]
    shaped_into(pe, pe, g.shape, g.width, g.alpha)
    shaped_into(pde, pde, g.shape, g.rate_width, g.alpha)
    v = w.y  # the commanded acceleration, before y is scratch for the distribution
    for a in range(m):
        acc = ref.ddqe[a]
        for b in range(m):
            acc += g.Kv[a, b] * pde[b] + g.Kp[a, b] * pe[b]
        v[a] = acc
    for a in range(m):
        acc = 0.0
        for b in range(m):
            acc += Me[a, b] * v[b] + Ce[a, b] * est.dqe[b]
        tau_e[a] = acc
    distribute_into(S, tau_e, w.A, w.y, tau)
    add_compensation(model.P, tau, est.dqa, ref.dqa, g.friction_mode)
    record_signals(sig, pe, pde)


class NonlinearCTPlatformGains(NamedTuple):
    Kp: np.ndarray  # (3, 3) [1/s^2]
    Kv: np.ndarray  # (3, 3) [1/s]
    friction_mode: int  # FRICTION_VELOCITY index
    shape: int  # SHAPES index
    width: float  # [m]
    rate_width: float  # [m/s]
    alpha: float
    length: float  # [m] the characteristic length L (the angle's arc scale)


@inline_kernel
def nonlinear_ct_platform_step(model, g, state, est, ref, tau, sig):
    """The nonlinear computed-torque step on a platform (``model`` a
    :class:`~.platform_laws.PlatformKernelModel`): ``tau = (S^T)^+ (Me (qe_d'' + Kv
    phi_v(e') + Kp phi_p(e)) + Ce qe' + g) + f_a``, ``e`` with its angle wrapped and
    shaped as ``[e_x, e_y, L e_phi]`` (see the module); signals ``phi_e`` [m, m, rad],
    ``phi_de`` [m/s, m/s, rad/s]."""
    if not model_terms(model, est):
        _nan(tau)
        return
    pw = model.pw
    pe, pde = state.pe, state.pde
    Lc = g.length
    for j in range(3):
        pe[j] = wrap_task_error(ref.qe, est.qe, j)
        pde[j] = ref.dqe[j] - est.dqe[j]
    pe[2] *= Lc  # the angle as the arc at L [m], its rate [m/s]
    pde[2] *= Lc
    shaped_into(pe, pe, g.shape, g.width, g.alpha)
    shaped_into(pde, pde, g.shape, g.rate_width, g.alpha)
    pe[2] /= Lc
    pde[2] /= Lc
    v = model.v[2]
    te = model.v[3]
    for j in range(3):
        v[j] = ref.ddqe[j]
    _matvec_add(v, g.Kv, pde)
    _matvec_add(v, g.Kp, pe)
    for j in range(3):
        te[j] = pw.g[j]
    _matvec_add(te, pw.Me, v)
    _matvec_add(te, pw.Ce, est.dqe)
    if platform_distribute_into(model.S, te, tau, pw.A, model.v[0]):
        add_compensation(model.T, tau, est.dqa, ref.dqa, g.friction_mode)
    for j in range(3):
        sig[j] = pe[j]
        sig[3 + j] = pde[j]


class NonlinearComputedTorque(Law):
    """Task-space computed torque with a saturating or fractional-power PD."""

    name = "nonlinear_ct"
    label = "nonlinear computed torque"
    color = "#bcbd22"
    linestyle = "-."
    Params = NonlinearCTParams
    kernel = nonlinear_ct_step
    fair_gains = ("Kp", "Kv")
    signals_spec = (
        Signal("phi_e", "m", "m", "the shaped position error phi_p(e) (on a platform phi in rad)"),
        Signal(
            "phi_de", "m", "m/s", "the shaped rate error phi_v(e') (on a platform phi in rad/s)"
        ),
    )
    search_space: ClassVar[dict] = {
        "omega": (20.0, 400.0),
        "zeta": (0.3, 2.0),
        "width": (1.0e-4, 1.0e-2),
        "rate_width": (5.0e-3, 0.5),
    }
    references: ClassVar[dict] = {
        "tanh": {"shape": "tanh"},
        "power": {"shape": "power", "alpha": 0.7},
    }
    variants: ClassVar[dict] = {"tanh": {"shape": "tanh"}, "power": {"shape": "power"}}

    def kernel_params(self):
        p = self.params
        return NonlinearCTGains(
            gain_array(p.Kp),
            gain_array(p.Kv),
            FRICTION_VELOCITY.index(p.friction_velocity),
            SHAPES.index(p.shape),
            p.width,
            p.rate_width,
            p.alpha,
        )

    def initial_state(self):
        m = 3 if getattr(self, "_platform", False) else task_dim(self.model)
        return NonlinearCTState(task_scratch(m), np.zeros(m), np.zeros(m))
