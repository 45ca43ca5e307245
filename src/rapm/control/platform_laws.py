"""The built-in laws on a platform machine (task dimension m = 3): the observer, the
model the law kernels read, the compiled controller step and the kernels of APD,
computed torque, the coordination controller and joint PD, written for any number of
chains n and the pose ``qe = [px, py, phi]`` (m, m, rad).

What changes against the point machine (docs/controllers.md, "On a platform"):

* the estimate ``qe_hat`` is the least-squares FK over the n encoders on the platform
  kernels (Gauss-Newton warm-started from the previous estimate); the joint rates are
  backward differences (or filtered), the RRR angles' differences wrapped, the sliders'
  and legs' not; ``dqe_hat = S^+ dqa_hat``;
* every task error ``qe_d - qe`` has its angle wrapped to (-pi, pi]
  (:func:`wrap_task_error`, the helper :meth:`~rapm.mechanism.BaseMechanism.task_difference`
  applies from Python), every joint error ``qa_d - qa`` of an RRR chain too;
* the model-based laws add the generalised gravity ``g(qe_hat)`` (zero on a horizontal
  machine, so the point laws' equations are the m = 2 case);
* gains: a gain given as one number ``k`` (stored ``k I_2``) becomes
  ``diag(k, k, k_phi)``: ``k_phi = k L^2`` for a stiffness or damping in force units
  (APD's ``Kp, Kv``, coordination's ``Kd``: the same force on a point at the
  characteristic distance L, so N m/rad = N/m x m^2), ``k_phi = k`` for a rate
  (computed torque's ``Kp, Kv`` in 1/s^2 and 1/s, coordination's ``P`` [1/s] and its
  ``R`` with the ``pinv`` map), ``k_phi = k / L^2`` for coordination's ``R`` with the
  ``transpose`` map (``S^T eps_a``'s rotation entry is ~L times its position entries).
  Three numbers (a diagonal) or a 3 x 3 matrix are taken as given;
* the coordination controller's ``eps_a`` (n neighbour differences of the joint
  errors) is unchanged; ``eps_e = S^T eps_a`` or ``S^+ eps_a`` is 3-D, and so are
  ``e_cc``, ``s``, ``qe_r``.

Which point law runs on a platform with which of these kernels is registered
(:func:`register_platform_kernel`; the built-in laws' in
:mod:`rapm.control.platform_builtins`): this module imports no law, so the laws
(:mod:`.law` and the modules above it) import it and never the reverse.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import inline_kernel, kernel, specialize
from ..errors import ParameterError
from ..mechanism.kernels.actuators import add_compensation, friction_one
from ..mechanism.kernels.platform import (
    KIND,
    RRR,
    PlatformWork,
    forward_kinematics_into,
    kinematics_into,
    normal_solve_into,
    platform_work,
    solve3_into,
    task_terms_into,
)
from .task_space import neighbour_differences_inplace

M = 3  # the platform's task dimension


# ------------------------------------------------------------------- helpers
@inline_kernel
def wrap(a):
    """An angle [rad] wrapped to (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


@inline_kernel
def wrap_task_error(qd, q, j):
    """``qd[j] - q[j]``, wrapped when ``j`` is the platform angle (j = 2)."""
    d = qd[j] - q[j]
    return wrap(d) if j == 2 else d


@inline_kernel
def joint_error(T, i, qad, qa):
    """``qad - qa`` of chain ``i``: wrapped for an RRR chain's angle, plain for a
    slider or leg length [m]."""
    d = qad - qa
    return wrap(d) if T[i, KIND] == RRR else d


class PlatformKernelModel(NamedTuple):
    """The nominal platform model as the platform law kernels read it: the packed table
    ``T`` and platform vector ``pl`` (:mod:`rapm.kinematics.platform_kernels`), scratch
    ``S`` (n, 3) (the laws' S at the estimate), ``work`` (2, n), ``pw`` the kernels'
    work record (``Me, Ce, g`` at the estimate after a law step), ``v`` (4, 3)."""

    T: np.ndarray
    pl: np.ndarray
    S: np.ndarray
    work: np.ndarray
    pw: PlatformWork
    v: np.ndarray


def platform_kernel_model(model) -> PlatformKernelModel:
    """The :class:`PlatformKernelModel` of the nominal platform ``model`` (fresh scratch)."""
    n = model.n
    return PlatformKernelModel(
        model.T, model.pl, np.zeros((n, 3)), np.zeros((2, n)), platform_work(n), np.zeros((4, 3))
    )


# ------------------------------------------------------------------- observer
class PlatformObserverWork(NamedTuple):
    """The platform observer's scratch (allocated once per run)."""

    pw: PlatformWork
    x: np.ndarray  # (3,) the FK iterate
    dqa: np.ndarray  # (n,)
    dqe: np.ndarray  # (3,)


def platform_observer_work(n: int) -> PlatformObserverWork:
    return PlatformObserverWork(platform_work(n), np.zeros(3), np.zeros(n), np.zeros(3))


@inline_kernel
def platform_observe_core(T, qa, qa_prev, qe_guess, dqa_prev, dt, alpha, w):
    """One estimation step into ``w``: the FK pose ``w.x`` from ``qe_guess``, the
    residual ``w.pw.r``, the joint rates ``w.dqa``, ``w.dqe = S(x)^+ dqa``. Returns the
    status (0 converged, 1 the readings do not assemble, 2 not converged)."""
    max_iter = int(30)  # noqa: UP018, RUF046
    _, st = forward_kinematics_into(T, qa, qe_guess, 1e-13, max_iter, w.pw, w.x)
    if st == 1:
        return 1
    n = T.shape[0]
    for i in range(n):
        raw = joint_error(T, i, qa[i], qa_prev[i]) / dt
        w.dqa[i] = alpha * dqa_prev[i] + (1.0 - alpha) * raw
    if not normal_solve_into(w.pw.S, w.dqa, w.dqe, w.pw.A, w.pw.b):
        return 1
    return st


@inline_kernel
def platform_observe_into(T, obs, qa, est, w):
    """The platform observer step with the memory ``obs`` and the result ``est`` updated
    in place (as :func:`rapm.control.observer.observe_into`); returns the status (1:
    the readings do not assemble, nothing updated)."""
    alpha, dt, qa_prev, dqa_prev, qe_prev = obs
    e_qe, e_dqe, e_qa, e_dqa, e_inc = est
    st = platform_observe_core(T, qa, qa_prev, qe_prev, dqa_prev, dt, alpha, w)
    if st == 1:
        return st
    n = qa.shape[0]
    for i in range(n):
        e_qa[i] = qa[i]
        e_dqa[i] = w.dqa[i]
        e_inc[i] = w.pw.r[i]
        qa_prev[i] = qa[i]
        dqa_prev[i] = w.dqa[i]
    for j in range(3):
        e_qe[j] = w.x[j]
        e_dqe[j] = w.dqe[j]
        qe_prev[j] = w.x[j]
    return st


@kernel
def platform_observe(T, qa, qa_prev, qe_guess, dqa_prev, dt, alpha, w):
    """:func:`platform_observe_core` from Python: the status; the results in ``w``
    (:class:`PlatformObserverWork`)."""
    return platform_observe_core(T, qa, qa_prev, qe_guess, dqa_prev, dt, alpha, w)


# ------------------------------------------------------------ the step template
def platform_controller_step(ctl, k, qa, tau, sig):
    """Template of one compiled controller step on a platform (the platform observer,
    then the law ``LAW``): :func:`rapm.control.law.controller_step` with ``m = 3``."""
    model, obs, est, table, params, state, work = ctl
    n = qa.shape[0]
    e_qe, e_dqe, _, e_dqa, e_inc = est
    m = e_qe.shape[0]
    if platform_observe_into(model.T, obs, qa, est, work) == 1:
        for i in range(n):
            tau[i] = np.nan
        return 1
    row = table[k]
    ref = _RefRow(
        row[0:m], row[m : 2 * m], row[2 * m : 3 * m], row[3 * m : 3 * m + n], row[3 * m + n :]
    )
    LAW(model, params, state, est, ref, tau, sig[2 * m + 2 * n :])  # noqa: F821
    for j in range(m):
        sig[j] = e_qe[j]
        sig[m + j] = e_dqe[j]
    for i in range(n):
        sig[2 * m + i] = e_dqa[i]
        sig[2 * m + n + i] = e_inc[i]
    return 0


class _RefRow(NamedTuple):  # the fields of rapm.control.law.RefRow (no import cycle)
    qe: np.ndarray
    dqe: np.ndarray
    ddqe: np.ndarray
    qa: np.ndarray
    dqa: np.ndarray


# --------------------------------------------------------------- shared pieces
@inline_kernel
def model_terms(model, est):
    """``Me, Ce, g`` at the estimate into ``model.pw`` and ``S`` into ``model.S``;
    returns False when the estimate does not assemble (then ``tau`` must be NaN)."""
    bad, _ = kinematics_into(model.T, est.qe, model.pw)
    if bad >= 0:
        return False
    task_terms_into(model.T, model.pl, est.qe, est.dqe, model.pw)
    n = model.T.shape[0]
    for i in range(n):
        for j in range(3):
            model.S[i, j] = model.pw.S[i, j]
    return True


@inline_kernel
def distribute_into(S, te, tau, A, y):
    """``tau = S (S^T S)^-1 te`` (n,): the minimum-norm efforts with ``S^T tau = te``
    (``A`` (3, 3), ``y`` (3,) scratch); False (tau NaN) when ``S`` has rank < 3."""
    n = S.shape[0]
    for j in range(3):
        for k in range(3):
            acc = 0.0
            for i in range(n):
                acc += S[i, j] * S[i, k]
            A[j, k] = acc
    if not solve3_into(A, te, y):
        for i in range(n):
            tau[i] = np.nan
        return False
    for i in range(n):
        tau[i] = S[i, 0] * y[0] + S[i, 1] * y[1] + S[i, 2] * y[2]
    return True


@inline_kernel
def _nan(tau):
    for i in range(tau.shape[0]):
        tau[i] = np.nan


@inline_kernel
def _matvec_add(out, G, x):
    """``out += G x`` (3,)."""
    for j in range(3):
        out[j] += G[j, 0] * x[0] + G[j, 1] * x[1] + G[j, 2] * x[2]


# ------------------------------------------------------------------ the laws
@inline_kernel
def apd_platform_step(model, g, state, est, ref, tau, sig):
    """APD on a platform: ``tau = (S^T)^+ (Me qe_d'' + Ce qe_d' + g + Kp e + Kv e') +
    f_a``, ``e = qe_d - qe_hat`` with its angle wrapped."""
    if not model_terms(model, est):
        _nan(tau)
        return
    pw = model.pw
    e = model.v[0]
    de = model.v[1]
    te = model.v[2]
    for j in range(3):
        e[j] = wrap_task_error(ref.qe, est.qe, j)
        de[j] = ref.dqe[j] - est.dqe[j]
        te[j] = pw.g[j]
    _matvec_add(te, pw.Me, ref.ddqe)
    _matvec_add(te, pw.Ce, ref.dqe)
    _matvec_add(te, g.Kp, e)
    _matvec_add(te, g.Kv, de)
    if distribute_into(model.S, te, tau, pw.A, model.v[3]):
        add_compensation(model.T, tau, est.dqa, ref.dqa, g.friction_mode)


@inline_kernel
def computed_torque_platform_step(model, g, state, est, ref, tau, sig):
    """Computed torque on a platform: ``tau = (S^T)^+ (Me (qe_d'' + Kv e' + Kp e) + Ce
    qe_hat' + g) + f_a``."""
    if not model_terms(model, est):
        _nan(tau)
        return
    pw = model.pw
    e = model.v[0]
    de = model.v[1]
    v = model.v[2]
    te = model.v[3]
    for j in range(3):
        e[j] = wrap_task_error(ref.qe, est.qe, j)
        de[j] = ref.dqe[j] - est.dqe[j]
        v[j] = ref.ddqe[j]
    _matvec_add(v, g.Kv, de)
    _matvec_add(v, g.Kp, e)
    for j in range(3):
        te[j] = pw.g[j]
    _matvec_add(te, pw.Me, v)
    _matvec_add(te, pw.Ce, est.dqe)
    if distribute_into(model.S, te, tau, pw.A, e):
        add_compensation(model.T, tau, est.dqa, ref.dqa, g.friction_mode)


@inline_kernel
def joint_pd_platform_step(model, g, state, est, ref, tau, sig):
    """Joint PD on a platform: ``tau_i = Kp (qa_d - qa)_i + Kd (dqa_d - dqa)_i [+ f_a]``
    (RRR angle errors wrapped; the gains in N m/rad or N/m per the chain's kind)."""
    n = est.qa.shape[0]
    for i in range(n):
        tau[i] = g.kp * joint_error(model.T, i, ref.qa[i], est.qa[i]) + g.kd * (
            ref.dqa[i] - est.dqa[i]
        )
    add_compensation(model.T, tau, est.dqa, ref.dqa, g.friction_mode)


@inline_kernel
def _map_to_task(S, v, use_pinv, out, A, b):
    """``S^T v`` or ``S^+ v`` (3,) into ``out``."""
    if use_pinv:
        if not normal_solve_into(S, v, out, A, b):
            for j in range(3):
                out[j] = np.nan
        return
    for j in range(3):
        acc = 0.0
        for i in range(S.shape[0]):
            acc += S[i, j] * v[i]
        out[j] = acc


@inline_kernel
def coordination_platform_step(model, g, state, est, ref, tau, sig):
    """The coordination controller (eqs. 2-16) on a platform; signals ``eps_e`` (3),
    ``s`` (3). See the module docstring for what changes with m = 3."""
    if not model_terms(model, est):
        _nan(tau)
        return
    T = model.T
    pw = model.pw
    S = model.S
    n = T.shape[0]
    R, Pg, Kd, dt = g.R, g.P, g.Kd, g.dt
    eps_a = model.work[0]
    deps_a = model.work[1]
    for i in range(n):
        eps_a[i] = joint_error(T, i, ref.qa[i], est.qa[i])
        deps_a[i] = ref.dqa[i] - est.dqa[i]
    neighbour_differences_inplace(eps_a)
    neighbour_differences_inplace(deps_a)
    ee = np.empty(3)
    de = np.empty(3)
    _map_to_task(S, eps_a, g.use_pinv, ee, pw.A, pw.b)
    if g.rate_mode == 0:
        _map_to_task(S, deps_a, g.use_pinv, de, pw.A, pw.b)
    elif state.first[0] != 0.0:
        for j in range(3):
            de[j] = 0.0
    else:
        for j in range(3):
            de[j] = (ee[j] - state.eps_e_prev[j]) / dt
    integ = np.empty(3)
    for j in range(3):
        integ[j] = state.integ[j] + dt * ee[j]
    rx = np.zeros(3)
    _matvec_add(rx, R, ee)
    cc = np.empty(3)
    dc = np.empty(3)
    for j in range(3):
        cc[j] = wrap_task_error(ref.qe, est.qe, j)
        dc[j] = (ref.dqe[j] - est.dqe[j]) + rx[j]
    _matvec_add(cc, R, integ)
    pc = np.zeros(3)
    _matvec_add(pc, Pg, cc)
    s = np.empty(3)
    vr = np.empty(3)
    ar = np.empty(3)
    for j in range(3):
        s[j] = dc[j] + pc[j]
        vr[j] = ref.dqe[j] + rx[j] + pc[j]
        ar[j] = ref.ddqe[j]
    _matvec_add(ar, R, de)
    _matvec_add(ar, Pg, dc)
    te = model.v[0]
    for j in range(3):
        te[j] = pw.g[j]
    _matvec_add(te, pw.Me, ar)
    _matvec_add(te, pw.Ce, vr)
    _matvec_add(te, Kd, s)
    fric_mode = g.friction_mode
    if g.friction_place == 0:
        if fric_mode < 2:
            for i in range(n):
                v = est.dqa[i] if fric_mode == 0 else ref.dqa[i]
                f = friction_one(T, i, v, 0.0)
                for j in range(3):
                    te[j] += S[i, j] * f
        distribute_into(S, te, tau, pw.A, model.v[1])
    else:
        distribute_into(S, te, tau, pw.A, model.v[1])
        if fric_mode < 2:
            for i in range(n):
                v = est.dqa[i] if fric_mode == 0 else ref.dqa[i]
                tau[i] = tau[i] + friction_one(T, i, v, 0.0)
    for j in range(3):
        state.integ[j] = integ[j]
        state.eps_e_prev[j] = ee[j]
        sig[j] = ee[j]
        sig[3 + j] = s[j]
    state.first[0] = 0.0


# ----------------------------------------------------------------- the gains
def _isotropic(a: np.ndarray) -> bool:
    return a.shape == (2, 2) and a[0, 1] == 0.0 and a[1, 0] == 0.0 and a[0, 0] == a[1, 1]


def platform_gain(value, field: str, rot_scale: float) -> np.ndarray:
    """A stored gain (2x2 from one number, or 3x3 given) as the platform's (3, 3): one
    number ``k`` -> ``diag(k, k, rot_scale k)``; a 3x3 as given; anything else refused
    naming ``field`` (as the parameter record's own checks do)."""
    a = np.asarray(value, dtype=float)
    if a.shape == (3, 3):
        return np.ascontiguousarray(a)
    if _isotropic(a):
        k = float(a[0, 0])
        return np.diag([k, k, k * rot_scale])
    raise ParameterError(
        field,
        a.tolist(),
        "on a platform machine give one number (the rotation scaled by the characteristic "
        "length, docs/controllers.md), 3 numbers [x, y, phi] (a diagonal) or a 3x3 matrix",
    )


def check_point_gains(law) -> None:
    """Refuse a 3x3 gain on a point machine (naming the field)."""
    import dataclasses

    for fld in dataclasses.fields(law.params):
        f = fld.name
        v = getattr(law.params, f, None)
        if isinstance(v, tuple) and np.shape(v) == (3, 3):
            raise ParameterError(
                f,
                [list(r) for r in v],
                "a 3x3 gain is for a platform machine; a point machine takes one number, "
                "2 numbers or a 2x2 matrix",
            )


#: The registered platform variants: a law's point kernel -> ``(platform kernel,
#: params)`` (:func:`register_platform_kernel`).
_VARIANTS: dict = {}


def register_platform_kernel(point_kernel, platform_kernel, params) -> None:
    """Run the compiled law whose kernel is ``point_kernel`` on platform machines with
    ``platform_kernel`` (same signature ``kernel(model, params, state, est, ref, tau,
    sig)``, ``model`` a :class:`PlatformKernelModel`, 3-vector ``est.qe`` and
    ``ref.qe``), whose parameters ``params(law)`` makes from the law object (e.g. with
    :func:`platform_gain`). The built-in laws' are registered by
    :mod:`rapm.control.platform_builtins` (imported with :mod:`rapm.control`); a user's
    compiled law registers its own the same way. This module imports no law: the laws
    sit above it, so a law's platform variant is known to it by registration."""
    if point_kernel is None or platform_kernel is None or not callable(params):
        raise ParameterError(
            "platform kernel",
            (point_kernel, platform_kernel, params),
            "must be (a law's point kernel, its platform kernel, a function law -> params)",
        )
    _VARIANTS[point_kernel] = (platform_kernel, params)


def platform_entry(law_cls):
    """``(platform kernel, params function)`` of a compiled law class on a platform
    (:func:`register_platform_kernel`), or None if the law has no platform kernel."""
    return _VARIANTS.get(getattr(law_cls, "kernel", None))


def platform_compiled_step(law_cls):
    """The compiled platform controller step of ``law_cls`` (memoised), or None."""
    entry = platform_entry(law_cls)
    if entry is None:
        return None
    return specialize(platform_controller_step, inline=True, LAW=entry[0])
