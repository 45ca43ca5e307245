"""Task-space adaptive control with friction compensation, in the manner of Shang &
Cong ("Nonlinear adaptive task space control for a 2-DOF redundantly actuated parallel
manipulator", Nonlinear Dynamics 59, 2010): a Slotine-Li law on the regressor of the
model's inertial and friction parameters.

    e = qe_d - qe,   s = e' + Lambda e,   qe_r' = qe_d' + Lambda e,   qe_r'' = qe_d'' + Lambda e'
    tau_e = Y(qe, qe', qe_r', qe_r'', qa') theta_hat + K s,        tau = (S^T)^+ tau_e
    theta_hat' = Gamma Y^T s,     then projected onto the box  lo <= theta_hat <= hi

The regressor ``Y`` (m, 5n+1) is linear in
``theta = [J1_1, J2_1, h_1, ..., J1_n, J2_n, h_n, me, Fc_1..Fc_n, Fv_1..Fv_n]`` (the
inertial constants of :mod:`rapm.dynamics.open_chain` and the order of
:func:`rapm.identify.regressor.inertial_vector`, then the Coulomb [N m] and viscous
[N m s/rad] friction of each active joint) with

    Y theta = Me(qe) qe_r'' + Ce(qe, qe') qe_r' + S^T f_a(qa'),
    f_a,i = Fc_i sgn(qa'_i) + Fv_i qa'_i.

Its inertial columns are the model's own projection (:func:`rapm.dynamics.task.
chain_task_core`) evaluated with one unit constant at a time -- ``Me`` and ``Ce`` are
linear in ``(J1, J2, h, me)`` -- so ``Y theta`` is the model's ``Me, Ce`` term for term
(checked at random states by the tests).

With ``V = 1/2 s^T Me s + 1/2 theta_err^T Gamma^-1 theta_err`` and the skew symmetry of
``Me' - 2 Ce``, ``V' = -s^T K s`` on the exact model (continuous time, exact state).
``Gamma`` is diagonal: ``gamma_inertia theta_model,k^2`` for the inertial parameters
(a relative rate, [1/J]), ``gamma_coulomb``, ``gamma_viscous`` for the friction. For a
diagonal ``Gamma`` clipping each estimate to its interval is the projection in the
``Gamma^-1`` metric, which does not increase ``V``'s parameter term when the true
parameters lie in the box. The box: inertial parameters within ``[inertia_min,
inertia_max]`` times the model's (so positive: the estimated masses and inertias stay
physical), friction within ``[0, coulomb_max]``, ``[0, viscous_max]``. The update is
explicit Euler over one sample, after the torque of the sample is computed. The
estimates start from the model's (friction times ``friction0_scale``) and are
**estimates**, logged as the signals ``J1_hat, J2_hat, h_hat, me_hat, Fc_hat, Fv_hat``.

``friction_velocity`` chooses the joint rates of the friction columns: the measured
(estimated) ones or the desired ones. Written for any task dimension ``m = S.shape[1]``
and chain count ``n``; the regressor is the point machine's (today's model layer).

On a platform machine (m = 3, ``qe = [px, py, phi]``; :func:`adaptive_platform_step`)
only the **friction** part adapts: the platform's inertial regressor (the rigid bodies
of n chains and a platform with its rotation) is not in the model layer yet, so the
inertial terms are the nominal model's ``Me, Ce`` and the generalised gravity ``g``,

    tau_e = Me qe_r'' + Ce qe_r' + g + K s + S^T f_hat(qa'),   tau = (S^T)^+ tau_e
    Fc_hat_i' = gamma_coulomb sgn(qa'_i) S_i s,   Fv_hat_i' = gamma_viscous qa'_i S_i s

(``S_i`` the i-th row of S; the same Euler step and box ``[0, coulomb_max]``,
``[0, viscous_max]`` as on a point machine), with the error's angle wrapped. On the
exact inertial model the Lyapunov argument above holds with the friction parameters
alone (``V = 1/2 s^T Me s + 1/2 F_err^T Gamma^-1 F_err``, ``V' = -s^T K s``); an
inertial mismatch is not adapted to. The inertial signals ``J1_hat, J2_hat, h_hat,
me_hat`` are NaN on a platform (not estimated); ``s`` is [m/s, m/s, rad/s]; the
friction estimates are in the chain's actuated units (N m, N m s/rad for an RRR chain,
N, N s/m for a slider or leg). ``Lambda`` [1/s] is a rate (rotation as given), ``K``
[N s/m] a damping in force units (one number k: ``diag(k, k, k L^2)``, L the
characteristic length); ``gamma_inertia``, ``inertia_min``, ``inertia_max`` do nothing
there.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar, Literal, NamedTuple

import numpy as np

from .._jit import inline_kernel, kernel
from ..mechanism.kernels.point import chain_directions, chain_task_core
from ..model.derived import chain_inertia_constants
from ..model.layout import FC, FV, L1, L2
from .law import Law, Signal
from .params import Gain, ObserverParams, gain_array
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
    sliding_variables_into,
    task_dim,
    task_scratch,
)


@dataclasses.dataclass(frozen=True, kw_only=True)
class AdaptiveParams(ObserverParams):
    """Gains, adaptation rates and the projection box (SI units)."""

    Lambda: Gain = 60.0  # [1/s]
    K: Gain = 200.0  # [N s/m]
    gamma_inertia: float = 100.0  # [1/J] relative rate of the inertial parameters
    gamma_coulomb: float = 20.0  # [N m/rad] rate of F_c
    gamma_viscous: float = 5.0  # [N m s^2/rad^3] rate of F_v
    inertia_min: float = 0.2  # x the model's value
    inertia_max: float = dataclasses.field(default=5.0, metadata={"min": 1.0})
    coulomb_max: float = 5.0  # [N m]
    viscous_max: float = 5.0  # [N m s/rad]
    friction0_scale: float = 1.0  # initial friction estimates = scale x the model's
    friction_velocity: Literal["measured", "desired"] = "measured"

    def check(self):
        if self.inertia_min > 1.0:
            from ..errors import ParameterError

            raise ParameterError(
                "inertia_min", self.inertia_min, "must be in [0, 1] (x the model's value)"
            )


class AdaptiveGains(NamedTuple):
    L: np.ndarray  # (m, m) [1/s]
    K: np.ndarray  # (m, m) [N s/m]
    gamma: np.ndarray  # (p,) diagonal of Gamma
    lo: np.ndarray  # (p,) projection box
    hi: np.ndarray  # (p,)
    dt: float  # [s]
    desired_rates: bool


class AdaptiveState(NamedTuple):
    work: TaskScratch
    theta: np.ndarray  # (5n + 1,) the estimates
    Y: np.ndarray  # (m, 5n + 1) scratch: the regressor
    s: np.ndarray  # (m,) [m/s]
    vr: np.ndarray  # (m,) [m/s]
    ar: np.ndarray  # (m,) [m/s^2]


def parameter_count(n: int) -> int:
    """Length of ``theta`` for ``n`` chains: 3 inertial constants per chain, ``me``,
    Coulomb and viscous friction per joint."""
    return 5 * n + 1


def model_theta(model) -> np.ndarray:
    """``theta`` of the nominal ``model`` (see the module)."""
    P = model.P
    inertial = [c for i in range(P.shape[0]) for c in chain_inertia_constants(P, i)]
    return np.concatenate([inertial, [model.me], P[:, FC], P[:, FV]])


@kernel
def regressor_into(P, qe, dqe, vr, ar, dqa, Y, S):
    """The regressor ``Y`` (m, 5n+1) with ``Y theta = Me(qe) ar + Ce(qe, dqe) vr + S^T
    f_a(dqa)`` (see the module) and ``S`` (n, m) [rad/m] into the buffers; ``qe`` [m],
    ``dqe, vr`` [m/s], ``ar`` [m/s^2], ``dqa`` (n,) [rad/s]. Returns -1, or the first
    chain that cannot reach ``qe`` (then ``Y`` and ``S`` are NaN)."""
    n = P.shape[0]
    m = S.shape[1]
    for i in range(n):
        ok, ca, sa, cp, sp, sd, cd = chain_directions(P, i, qe[0], qe[1])
        if not ok:
            for a in range(m):
                for j in range(Y.shape[1]):
                    Y[a, j] = np.nan
                for j in range(n):
                    S[j, a] = np.nan
            return i
        l1 = P[i, L1]
        l2 = P[i, L2]
        for p in range(3):  # one unit inertial constant at a time: J1, J2, h
            g00, g01, _, _, e00, e01, e10, e11, f00, f01, f10, f11 = chain_task_core(
                l1,
                l2,
                1.0 if p == 0 else 0.0,
                1.0 if p == 1 else 0.0,
                1.0 if p == 2 else 0.0,
                ca,
                sa,
                cp,
                sp,
                sd,
                cd,
                dqe[0],
                dqe[1],
            )
            Y[0, 3 * i + p] = e00 * ar[0] + e01 * ar[1] + f00 * vr[0] + f01 * vr[1]
            Y[1, 3 * i + p] = e10 * ar[0] + e11 * ar[1] + f10 * vr[0] + f11 * vr[1]
        S[i, 0] = g00
        S[i, 1] = g01
    for a in range(m):
        Y[a, 3 * n] = ar[a]  # the end-effector mass
        for i in range(n):
            v = dqa[i]
            sg = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
            Y[a, 3 * n + 1 + i] = S[i, a] * sg
            Y[a, 4 * n + 1 + i] = S[i, a] * v
    return -1


@inline_kernel
def adaptive_step(model, g, state, est, ref, tau, sig):
    """The adaptive step; signals ``s`` (m), then the estimates ``J1_hat, J2_hat,
    h_hat`` (n each), ``me_hat`` (1), ``Fc_hat, Fv_hat`` (n each)."""
    w = state.work
    theta, Y, s, vr, ar, tau_e = state.theta, state.Y, state.s, state.vr, state.ar, w.tau_e
    S = model.S
    n, m = S.shape
    L = g.L
    sliding_variables_into(L, ref, est, s, vr, ar)
    regressor_into(model.P, est.qe, est.dqe, vr, ar, ref.dqa if g.desired_rates else est.dqa, Y, S)
    p = theta.shape[0]
    for a in range(m):
        acc = 0.0
        for j in range(p):
            acc += Y[a, j] * theta[j]
        for b in range(m):
            acc += g.K[a, b] * s[b]
        tau_e[a] = acc
    distribute_into(S, tau_e, w.A, w.y, tau)
    for j in range(p):  # theta' = Gamma Y^T s, one explicit Euler step, projected
        ys = 0.0
        for a in range(m):
            ys += Y[a, j] * s[a]
        x = theta[j] + g.dt * g.gamma[j] * ys
        theta[j] = g.lo[j] if x < g.lo[j] else (g.hi[j] if x > g.hi[j] else x)
    for a in range(m):
        sig[a] = s[a]
    for i in range(n):
        sig[m + i] = theta[3 * i]
        sig[m + n + i] = theta[3 * i + 1]
        sig[m + 2 * n + i] = theta[3 * i + 2]
    sig[m + 3 * n] = theta[3 * n]
    for j in range(2 * n):
        sig[m + 3 * n + 1 + j] = theta[3 * n + 1 + j]


class AdaptivePlatformGains(NamedTuple):
    L: np.ndarray  # (3, 3) [1/s]
    K: np.ndarray  # (3, 3) [N s/m; N m s/rad for phi]
    gamma_coulomb: float
    gamma_viscous: float
    coulomb_max: float
    viscous_max: float
    dt: float  # [s]
    desired_rates: bool


@inline_kernel
def adaptive_platform_step(model, g, state, est, ref, tau, sig):
    """The friction-adaptive step on a platform (``model`` a
    :class:`~.platform_laws.PlatformKernelModel`; see the module): the inertial terms
    nominal, the per-chain Coulomb and viscous estimates adapted and projected; signals
    as on a point machine with the inertial ones NaN."""
    theta, s, vr, ar = state.theta, state.s, state.vr, state.ar
    if not model_terms(model, est):
        _nan(tau)
        return
    pw = model.pw
    S = model.S
    n = S.shape[0]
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
    te = model.v[2]
    for j in range(3):
        te[j] = pw.g[j]
    _matvec_add(te, pw.Me, ar)
    _matvec_add(te, pw.Ce, vr)
    _matvec_add(te, g.K, s)
    for i in range(n):
        v = ref.dqa[i] if g.desired_rates else est.dqa[i]
        sg = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
        f = theta[3 * n + 1 + i] * sg + theta[4 * n + 1 + i] * v
        for j in range(3):
            te[j] += S[i, j] * f
    platform_distribute_into(S, te, tau, pw.A, model.v[3])
    for i in range(n):  # F' = Gamma Y_f^T s, one explicit Euler step, projected
        v = ref.dqa[i] if g.desired_rates else est.dqa[i]
        sg = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
        ss = S[i, 0] * s[0] + S[i, 1] * s[1] + S[i, 2] * s[2]
        x = theta[3 * n + 1 + i] + g.dt * g.gamma_coulomb * sg * ss
        theta[3 * n + 1 + i] = 0.0 if x < 0.0 else (g.coulomb_max if x > g.coulomb_max else x)
        x = theta[4 * n + 1 + i] + g.dt * g.gamma_viscous * v * ss
        theta[4 * n + 1 + i] = 0.0 if x < 0.0 else (g.viscous_max if x > g.viscous_max else x)
    for a in range(3):
        sig[a] = s[a]
    for j in range(3 * n + 1):  # the inertial parameters: not estimated on a platform
        sig[3 + j] = np.nan
    for j in range(2 * n):
        sig[3 + 3 * n + 1 + j] = theta[3 * n + 1 + j]


class Adaptive(Law):
    """Slotine-Li adaptive task-space control of the inertial and friction parameters."""

    name = "adaptive"
    label = "adaptive (Shang & Cong 2010)"
    color = "#17becf"
    linestyle = "--"
    Params = AdaptiveParams
    kernel = adaptive_step
    fair_gains = ("K",)
    signals_spec = (
        Signal(
            "s", "m", "m/s", "the sliding variable s = e' + Lambda e (on a platform phi in rad/s)"
        ),
        Signal("J1_hat", "n", "kg m^2", "estimated active-side inertia constant J1 (estimate)"),
        Signal("J2_hat", "n", "kg m^2", "estimated passive-link inertia constant J2 (estimate)"),
        Signal("h_hat", "n", "kg m^2", "estimated coupling constant h = m2 l1 c2 (estimate)"),
        Signal("me_hat", 1, "kg", "estimated end-effector mass (estimate)"),
        Signal("Fc_hat", "n", "N m", "estimated Coulomb friction (estimate)"),
        Signal("Fv_hat", "n", "N m s/rad", "estimated viscous friction (estimate)"),
    )
    search_space: ClassVar[dict] = {
        "Lambda": (5.0, 200.0),
        "K": (10.0, 2000.0),
        "gamma_inertia": (0.0, 1000.0),
        "gamma_coulomb": (0.0, 200.0),
        "gamma_viscous": (0.0, 50.0),
    }
    references: ClassVar[dict] = {}
    variants: ClassVar[dict] = {
        "no_adaptation": {"gamma_inertia": 0.0, "gamma_coulomb": 0.0, "gamma_viscous": 0.0}
    }

    def kernel_params(self):
        p = self.params
        n = self.model.n
        t0 = model_theta(self.model)
        ni = 3 * n + 1
        gamma = np.concatenate(
            [
                p.gamma_inertia * t0[:ni] ** 2,
                np.full(n, p.gamma_coulomb),
                np.full(n, p.gamma_viscous),
            ]
        )
        lo = np.concatenate([p.inertia_min * np.abs(t0[:ni]), np.zeros(2 * n)])
        hi = np.concatenate(
            [p.inertia_max * np.abs(t0[:ni]), np.full(n, p.coulomb_max), np.full(n, p.viscous_max)]
        )
        return AdaptiveGains(
            gain_array(p.Lambda),
            gain_array(p.K),
            gamma,
            lo,
            hi,
            self.sample_time,
            p.friction_velocity == "desired",
        )

    def initial_state(self):
        n = self.model.n
        if getattr(self, "_platform", False):
            return self._platform_initial_state()
        m = task_dim(self.model)
        theta = model_theta(self.model)
        theta[3 * n + 1 :] *= self.params.friction0_scale
        g = self._kparams
        theta = np.minimum(np.maximum(theta, g.lo), g.hi)
        z = np.zeros
        return AdaptiveState(task_scratch(m), theta, z((m, parameter_count(n))), z(m), z(m), z(m))

    def _platform_initial_state(self):
        """The platform's: the inertial entries NaN (not estimated), the friction ones
        the model's (x ``friction0_scale``) clipped to the box."""
        n = self.model.n
        p = self.params
        T = self.model.T
        theta = np.full(parameter_count(n), np.nan)
        theta[3 * n + 1 : 4 * n + 1] = np.clip(T[:, FC] * p.friction0_scale, 0.0, p.coulomb_max)
        theta[4 * n + 1 :] = np.clip(T[:, FV] * p.friction0_scale, 0.0, p.viscous_max)
        z = np.zeros
        return AdaptiveState(task_scratch(3), theta, z((3, parameter_count(n))), z(3), z(3), z(3))
