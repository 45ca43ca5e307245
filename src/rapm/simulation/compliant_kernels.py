"""Kernels of the compliant-transmission plant (pure functions on arrays).

State ``x = [qe (2), dqe (2), theta_m (n), dtheta_m (n)]`` (4 + 2n,) [m, m/s, rad,
rad/s]: the link side is the task-space model of eq. (1) with the rotor inertia taken
off the compliant chains (``KL``, the derived constants of the link-side parameters),
driven by the transmitted torques ``tau_t``; each compliant chain's motor side is

    J_m ddtheta_m = tau - tau_t - f(dtheta_m),      tau_t = T(z(delta)) + D z'(delta) d(delta)/dt

with ``delta = theta_m - theta`` (``theta`` the link's absolute angle) and ``f`` the
chain's friction (:func:`rapm.dynamics.friction.friction_core`, moved to the motor
side). A chain without a transmission (``G[i, GON] = 0``) keeps its rotor inertia and
friction on the link side and takes ``tau`` directly; its ``theta_m, dtheta_m`` stay 0.
The transmission model (curve ``T``, dead zone ``z``) is :mod:`rapm.model.transmission`.

Integrators: classical RK4 with fixed substeps and Bogacki-Shampine 3(2) with error
control (the tableau and tolerance of :mod:`.integrators`), written once on the state
array (the rigid plant's kernels are unrolled on its 4 scalars and do not fit 4 + 2n).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import inline_kernel, kernel
from ..mechanism.kernels.actuators import friction_core
from ..mechanism.kernels.point import chain_directions_k, chain_task_core
from ..model.derived import KDFS, KFC, KFV, KH, KIVS, KJ1, KJ2, KL1, KL2
from ..model.transmission import GCOL, GD, GH, GJM, GK1, GK2, GK3, GON, GP1, GP2, GT1, GT2, GW
from .integrators import BS3_A, BS3_E, BS3_TOL, ERK_MAX_STEPS

__all__ = ["GCOL", "compliant_advance", "compliant_rhs", "curve_core", "transmitted_torque"]


@inline_kernel
def curve_core(G, i, z):
    """The torque-twist curve ``T(z)`` [N m] of chain ``i`` (odd, piecewise linear)."""
    a = abs(z)
    if a <= G[i, GP1]:
        v = G[i, GK1] * a
    elif a <= G[i, GP2]:
        v = G[i, GT1] + G[i, GK2] * (a - G[i, GP1])
    else:
        v = G[i, GT2] + G[i, GK3] * (a - G[i, GP2])
    return v if z >= 0.0 else -v


@inline_kernel
def dead_zone_core(G, i, delta):
    """``(z, dz/d delta)`` of chain ``i``'s smoothed dead zone (no play: ``delta, 1``)."""
    h = G[i, GH]
    if h == 0.0:
        return delta, 1.0
    w = G[i, GW]
    s = abs(delta) - h
    if s <= -0.5 * w:
        return 0.0, 0.0
    if s < 0.5 * w:
        r = s + 0.5 * w
        z = r * r / (2.0 * w)
        return (z if delta >= 0.0 else -z), r / w
    return (s if delta >= 0.0 else -s), 1.0


@inline_kernel
def transmitted_torque(G, i, delta, ddelta):
    """``tau_t`` [N m] of chain ``i`` at the twist ``delta`` [rad] and its rate
    ``ddelta`` [rad/s]: spring through the dead zone plus damper through it."""
    z, dz = dead_zone_core(G, i, delta)
    return curve_core(G, i, z) + G[i, GD] * dz * ddelta


@inline_kernel
def _friction(KL, i, v, smoothing):
    """Chain ``i``'s friction [N m] at the rate ``v`` [rad/s] (its constants in ``KL``)."""
    return friction_core(KL[i, KFC], KL[i, KFV], KL[i, KDFS], KL[i, KIVS], v, smoothing)


@inline_kernel
def wrap_angle(a):
    """``a`` wrapped to (-pi, pi] (the twist: link and motor angles may lie on
    different turns)."""
    if a > math.pi or a <= -math.pi:
        return math.atan2(math.sin(a), math.cos(a))
    return a


@kernel
def compliant_rhs(KL, G, me, x, tau, use_friction, smoothing, dx):
    """``dx = f(x)`` (4 + 2n,) under the held torques ``tau`` (n,) [N m]; returns -1, or
    the index of a chain that cannot reach ``qe`` (``dx`` then partly written)."""
    n = KL.shape[0]
    q0 = x[0]
    q1 = x[1]
    v0 = x[2]
    v1 = x[3]
    a00 = me
    a01 = 0.0
    a10 = 0.0
    a11 = me
    c00 = 0.0
    c01 = 0.0
    c10 = 0.0
    c11 = 0.0
    r0 = 0.0
    r1 = 0.0
    for i in range(n):
        ok, ca, sa, cp, sp, sd, cd = chain_directions_k(KL, i, q0, q1)
        if not ok:
            return i
        l1 = KL[i, KL1]
        l2 = KL[i, KL2]
        g00, g01, w_a, _, e00, e01, e10, e11, f00, f01, f10, f11 = chain_task_core(
            l1, l2, KL[i, KJ1], KL[i, KJ2], KL[i, KH], ca, sa, cp, sp, sd, cd, v0, v1
        )
        a00 += e00
        a01 += e01
        a10 += e10
        a11 += e11
        c00 += f00
        c01 += f01
        c10 += f10
        c11 += f11
        if G[i, GON] > 0.0:
            wm = x[4 + n + i]
            delta = wrap_angle(x[4 + i] - math.atan2(sa, ca))
            u = transmitted_torque(G, i, delta, wm - w_a)
            fm = 0.0
            if use_friction:
                fm = _friction(KL, i, wm, smoothing)
            dx[4 + i] = wm
            dx[4 + n + i] = (tau[i] - u - fm) / G[i, GJM]
        else:
            u = tau[i]
            if use_friction:
                u = u - _friction(KL, i, w_a, smoothing)
            dx[4 + i] = 0.0
            dx[4 + n + i] = 0.0
        r0 += g00 * u
        r1 += g01 * u
    b0 = r0 - (c00 * v0 + c01 * v1)
    b1 = r1 - (c10 * v0 + c11 * v1)
    idet = 1.0 / (a00 * a11 - a01 * a10)
    dx[0] = v0
    dx[1] = v1
    dx[2] = (a11 * b0 - a01 * b1) * idet
    dx[3] = (a00 * b1 - a10 * b0) * idet
    return -1


@kernel
def rk4_compliant(KL, G, me, x, tau, dt, substeps, use_friction, smoothing, out, work):
    """``substeps`` classical RK4 steps of ``dt / substeps`` from ``x`` into ``out``;
    ``work`` (6, 4 + 2n) scratch. Returns -1 or the chain a stage left the reach of
    (``out`` then NaN)."""
    D = x.shape[0]
    h = dt / substeps
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    s = work[4]
    for j in range(D):
        out[j] = x[j]
    for _ in range(substeps):
        bad = compliant_rhs(KL, G, me, out, tau, use_friction, smoothing, k1)
        if bad < 0:
            for j in range(D):
                s[j] = out[j] + 0.5 * h * k1[j]
            bad = compliant_rhs(KL, G, me, s, tau, use_friction, smoothing, k2)
        if bad < 0:
            for j in range(D):
                s[j] = out[j] + 0.5 * h * k2[j]
            bad = compliant_rhs(KL, G, me, s, tau, use_friction, smoothing, k3)
        if bad < 0:
            for j in range(D):
                s[j] = out[j] + h * k3[j]
            bad = compliant_rhs(KL, G, me, s, tau, use_friction, smoothing, k4)
        if bad >= 0:
            for j in range(D):
                out[j] = np.nan
            return bad
        for j in range(D):
            out[j] += (h / 6.0) * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    return -1


@kernel
def bs3_compliant(KL, G, me, x, tau, dt, substeps, use_friction, smoothing, tol, out, work):
    """Bogacki-Shampine 3(2) over ``dt`` with error control (first trial step ``dt /
    substeps``) from ``x`` into ``out``; ``work`` (6, 4 + 2n) scratch. The error is
    measured as in :func:`rapm.simulation.integrators.bs3_into`: positions (``qe`` [m],
    ``theta_m`` [rad]) against ``tol``, rates weighted by ``dt``. Returns ``(status,
    evaluations)``; status -1, a chain index, or -1 with ``out`` NaN after
    :data:`~.integrators.ERK_MAX_STEPS` steps."""
    D = x.shape[0]
    n = (D - 4) // 2
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    s = work[4]
    for j in range(D):
        out[j] = x[j]
    nev = 1
    bad = compliant_rhs(KL, G, me, out, tau, use_friction, smoothing, k1)
    if bad >= 0:
        for j in range(D):
            out[j] = np.nan
        return bad, nev
    a21 = BS3_A[1, 0]
    a32 = BS3_A[2, 1]
    a41 = BS3_A[3, 0]
    a42 = BS3_A[3, 1]
    a43 = BS3_A[3, 2]
    e1 = BS3_E[0]
    e2 = BS3_E[1]
    e3 = BS3_E[2]
    e4 = BS3_E[3]
    t = 0.0
    h = dt / substeps
    steps = 0
    while t < dt:
        last = t + h >= dt * (1.0 - 1e-12)
        if last:
            h = dt - t
        steps += 1
        if steps > ERK_MAX_STEPS:
            for j in range(D):
                out[j] = np.nan
            return -1, nev
        for j in range(D):
            s[j] = out[j] + h * (a21 * k1[j])
        bad = compliant_rhs(KL, G, me, s, tau, use_friction, smoothing, k2)
        nev += 1
        if bad < 0:
            for j in range(D):
                s[j] = out[j] + h * (a32 * k2[j])
            bad = compliant_rhs(KL, G, me, s, tau, use_friction, smoothing, k3)
            nev += 1
        if bad < 0:
            for j in range(D):
                s[j] = out[j] + h * ((a41 * k1[j] + a42 * k2[j]) + a43 * k3[j])
            bad = compliant_rhs(KL, G, me, s, tau, use_friction, smoothing, k4)
            nev += 1
        if bad >= 0:  # a stage left the workspace: retry shorter, or give up
            if h < dt * 1e-9:
                for j in range(D):
                    out[j] = np.nan
                return bad, nev
            h *= 0.25
            continue
        err = 0.0
        for j in range(D):
            e = abs(h * (((e1 * k1[j] + e2 * k2[j]) + e3 * k3[j]) + e4 * k4[j])) / tol
            if (2 <= j < 4) or j >= 4 + n:  # a rate: weighted by the sample time
                e *= dt
            if not e <= err:
                err = e
        if not err <= 1.0:  # reject (also when NaN)
            h *= max(0.1, 0.9 * err ** (-1.0 / 3.0)) if np.isfinite(err) else 0.1
            continue
        t = dt if last else t + h
        for j in range(D):
            out[j] = s[j]  # FSAL: the last stage point is the new state
            k1[j] = k4[j]
        h *= 5.0 if err == 0.0 else min(5.0, 0.9 * err ** (-1.0 / 3.0))
    return -1, nev


@kernel
def compliant_advance(KL, G, me, x, tau, dt, substeps, use_friction, smoothing, method, out, work):
    """Advance ``x`` by ``dt`` [s] under ``tau`` into ``out``: ``method`` 0 = RK4 with
    ``substeps`` fixed steps, 1 = BS3 with error control (:data:`BS3_TOL`). Returns the
    status (-1 fine, a chain index, or -2 non-finite state with ``out`` unusable)."""
    if method == 0:
        st = rk4_compliant(KL, G, me, x, tau, dt, substeps, use_friction, smoothing, out, work)
    else:
        st, _ = bs3_compliant(
            KL, G, me, x, tau, dt, substeps, use_friction, smoothing, BS3_TOL, out, work
        )
    if st >= 0:
        return st
    for j in range(out.shape[0]):
        if not np.isfinite(out[j]):
            return -2
    return -1
