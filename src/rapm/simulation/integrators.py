"""Integration of the rigid task-space model (pure kernels): fixed-step RK4 (the
default), semi-implicit Euler with the friction linearised implicitly, and
Dormand-Prince 5(4) with step-size control. Each has a module-level kernel with the
signature and return of :func:`rk4_advance` (:data:`INTEGRATORS`); their accuracy and
cost on the paper run are measured in docs/performance.md.

State ``x = [qe, dqe]`` (4,) [m, m/s]. The right-hand side is
:func:`rapm.dynamics.task.forward_dynamics_k`; the actuator torques are held constant
over a step (zero-order hold).

**The contract of an integrator** (what the plant and the compiled loop rely on; a new
method implements exactly this):

* ``advance(P, me, x, tau, dt, substeps, use_friction, smoothing) -> (x_next, status)``
  (:data:`INTEGRATORS`): ``P`` (n, k) chain data, ``me`` [kg], ``x`` (4,), ``tau`` (n,)
  [N m] held over ``dt`` [s]; ``substeps`` fixed steps per call for a fixed-step method
  (a step budget hint for an adaptive one); ``x`` is not modified. ``status`` is -1 on
  success, else the 0-based index of a chain a stage left the reach of, with
  ``x_next`` all NaN; an adaptive method that cannot meet its tolerance within
  :data:`ERK_MAX_STEPS` steps returns NaN too.
* ``advance_into(K, me, x, tau, dt, substeps, use_friction, smoothing, out, work) ->
  status`` (:data:`INTEGRATORS_INTO`): the same numbers, on the derived constants ``K``
  (:func:`rapm.model.derived.chain_constants`), written into ``out`` (4,), with ``work``
  (8, 4) as its only scratch: it allocates nothing (the compiled loop's plant).
* Deterministic: the same inputs give the same bits (the engine baselines of
  tests/test_engine.py are kept bit for bit).

An explicit Runge-Kutta method is its Butcher tableau (``A`` whose last row is ``b``,
``E = b - b_hat``) run by the one generic kernel :func:`erk_advance`/:func:`erk_into`
(Dormand-Prince 5(4): :data:`DP5_A`). Bogacki-Shampine 3(2), the default, is kept
written out on scalars as well (:func:`bs3_into`), behind the same contract: the
paper run spends a quarter of its time in the plant, and the unrolled form performs the
tableau's operations in the same order without arrays: measured over the paper run's
reference states (``scripts/integrator_accuracy.py --bs3-tableau``; median thread CPU of
9 on the shared 2-core VM under a load of 4, so an estimate) the generic kernel took
7-11 % longer for the same evaluations in 7 of 8 measurements (APD 0.91-0.93 against
0.98-1.02 ms per run, coordination 1.05-1.07 against 1.12-1.15 ms; one, under a load
spike, went the other way). tests/test_integrators.py checks that both give the same
numbers.
"""

from __future__ import annotations

import numpy as np

from .._jit import inline_kernel, kernel
from ..mechanism.kernels.actuators import friction_core_slope
from ..mechanism.kernels.point import chain_directions_k, chain_task_core, forward_dynamics_k
from ..model.derived import KDFS, KFC, KFV, KH, KIVS, KJ1, KJ2, KL1, KL2, chain_constants


@inline_kernel
def rk4_step_terms(K, me, x0, x1, x2, x3, tau, dt, use_friction, smoothing):
    """One classical RK4 step on scalars (no arrays): ``(y0, y1, y2, y3, status)``, the
    state NaN and ``status`` the chain index when a stage left some chain's reach.
    ``K`` the derived constants (:func:`rapm.model.derived.chain_constants`)."""
    nan = np.nan
    # stage s at x + c_s k_{s-1} (c = 0, dt/2, dt/2, dt); sum = k1 + 2 k2 + 2 k3 + k4
    # accumulated in that order (one forward-dynamics site: a quarter of the code)
    s0, s1, s2, s3 = x0, x1, x2, x3
    m0 = 0.0
    m1 = 0.0
    m2 = 0.0
    m3 = 0.0
    for stage in range(4):
        a0, a1, bad, _ = forward_dynamics_k(K, me, s0, s1, s2, s3, tau, use_friction, smoothing)
        if bad >= 0:
            return nan, nan, nan, nan, bad
        k0, k1, k2, k3 = s2, s3, a0, a1
        if stage == 0 or stage == 3:
            m0 += k0
            m1 += k1
            m2 += k2
            m3 += k3
        else:
            m0 += 2.0 * k0
            m1 += 2.0 * k1
            m2 += 2.0 * k2
            m3 += 2.0 * k3
        c = 0.5 * dt if stage < 2 else dt
        s0 = x0 + c * k0
        s1 = x1 + c * k1
        s2 = x2 + c * k2
        s3 = x3 + c * k3
    w = dt / 6.0
    return x0 + w * m0, x1 + w * m1, x2 + w * m2, x3 + w * m3, -1


@kernel
def rk4_step(P, me, x, tau, dt, use_friction, smoothing):
    """One classical RK4 step of length ``dt`` [s] from ``x`` (4,) under torques ``tau`` (n,).

    Returns ``(x_next (4,), status)``; ``status`` is -1 when every stage was inside the
    workspace, else the index of a chain that could not reach a stage point.
    """
    out = np.empty(4)
    out[0], out[1], out[2], out[3], status = rk4_step_terms(
        chain_constants(P), me, x[0], x[1], x[2], x[3], tau, dt, use_friction, smoothing
    )
    return out, status


@kernel
def rk4_advance(P, me, x, tau, dt, substeps, use_friction, smoothing):
    """``substeps`` RK4 steps of ``dt / substeps`` each under the held torques ``tau``.

    Returns ``(x_next (4,), status)`` as :func:`rk4_step`. The state stays in
    registers between substeps (:func:`rk4_step_terms`): no allocation but the result
    (and ``chain_constants``; :func:`rk4_advance_into` makes neither).
    """
    out = np.empty(4)
    status = rk4_advance_into(
        chain_constants(P), me, x, tau, dt, substeps, use_friction, smoothing, out, out
    )
    return out, status


@inline_kernel
def rk4_advance_into(K, me, x, tau, dt, substeps, use_friction, smoothing, out, work):
    """:func:`rk4_advance` from the derived constants ``K``
    (:func:`rapm.model.derived.chain_constants`), the result into ``out`` (4,); returns
    the status. ``work`` is unused (the signature of :data:`INTEGRATORS_INTO`).
    Allocates nothing."""
    h = dt / substeps
    y0 = x[0]
    y1 = x[1]
    y2 = x[2]
    y3 = x[3]
    status = -1
    for _ in range(substeps):
        y0, y1, y2, y3, status = rk4_step_terms(
            K, me, y0, y1, y2, y3, tau, h, use_friction, smoothing
        )
        if status >= 0:
            break
    out[0] = y0
    out[1] = y1
    out[2] = y2
    out[3] = y3
    return status


# --------------------------------------------------------------------------------------
# Semi-implicit (linearised implicit) friction: first order, stable for any tanh slope
# --------------------------------------------------------------------------------------


@inline_kernel
def semi_implicit_step_terms(K, me, q0, q1, v0, v1, tau, h, use_friction, smoothing):
    """One step of semi-implicit Euler with the friction linearised implicitly.

    With ``f(dqa)`` the active-joint friction, ``F' = diag(df_i/d dqa_i) >= 0`` and
    ``dqa = S dqe``, the velocity update solves

        (Me + h S^T F' S) d = h (S^T (tau - f(S dqe)) - Ce dqe),   dqe+ = dqe + d,

    i.e. ``f`` evaluated at the *new* rates to first order (MuJoCo's treatment of joint
    damping), then ``qe+ = qe + h dqe+``. Order 1; the friction's stiffness does not
    limit ``h``. Returns ``(q0, q1, v0, v1, status)`` as :func:`rk4_step_terms`.
    """
    nan = np.nan
    n = K.shape[0]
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
    w00 = 0.0
    w01 = 0.0
    w11 = 0.0
    for i in range(n):
        ok, ca, sa, cp, sp, sd, cd = chain_directions_k(K, i, q0, q1)
        if not ok:
            return nan, nan, nan, nan, i
        g00, g01, w_a, _, e00, e01, e10, e11, f00, f01, f10, f11 = chain_task_core(
            K[i, KL1], K[i, KL2], K[i, KJ1], K[i, KJ2], K[i, KH], ca, sa, cp, sp, sd, cd, v0, v1
        )
        a00 += e00
        a01 += e01
        a10 += e10
        a11 += e11
        c00 += f00
        c01 += f01
        c10 += f10
        c11 += f11
        u = tau[i]
        if use_friction:
            fr, fs = friction_core_slope(
                K[i, KFC], K[i, KFV], K[i, KDFS], K[i, KIVS], w_a, smoothing
            )
            u = u - fr
            w00 += g00 * fs * g00
            w01 += g00 * fs * g01
            w11 += g01 * fs * g01
        r0 += g00 * u
        r1 += g01 * u
    b0 = h * (r0 - (c00 * v0 + c01 * v1))
    b1 = h * (r1 - (c10 * v0 + c11 * v1))
    m00 = a00 + h * w00
    m01 = a01 + h * w01
    m10 = a10 + h * w01
    m11 = a11 + h * w11
    idet = 1.0 / (m00 * m11 - m01 * m10)
    v0n = v0 + (m11 * b0 - m01 * b1) * idet
    v1n = v1 + (m00 * b1 - m10 * b0) * idet
    return q0 + h * v0n, q1 + h * v1n, v0n, v1n, -1


@kernel
def semi_implicit_advance(P, me, x, tau, dt, substeps, use_friction, smoothing):
    """``substeps`` steps of :func:`semi_implicit_step_terms` of ``dt / substeps`` each;
    same arguments and return as :func:`rk4_advance`."""
    out = np.empty(4)
    status = semi_implicit_advance_into(
        chain_constants(P), me, x, tau, dt, substeps, use_friction, smoothing, out, out
    )
    return out, status


@inline_kernel
def semi_implicit_advance_into(K, me, x, tau, dt, substeps, use_friction, smoothing, out, work):
    """:func:`semi_implicit_advance` on ``K``, into ``out`` (as :func:`rk4_advance_into`)."""
    h = dt / substeps
    y0 = x[0]
    y1 = x[1]
    y2 = x[2]
    y3 = x[3]
    status = -1
    for _ in range(substeps):
        y0, y1, y2, y3, status = semi_implicit_step_terms(
            K, me, y0, y1, y2, y3, tau, h, use_friction, smoothing
        )
        if status >= 0:
            break
    out[0] = y0
    out[1] = y1
    out[2] = y2
    out[3] = y3
    return status


# --------------------------------------------------------------------------------------
# Embedded explicit Runge-Kutta pairs with error control inside each sample
# --------------------------------------------------------------------------------------

#: Error tolerances [m] of :func:`dopri5_advance` and :func:`bs3_advance` on the position;
#: the velocity error is weighted by the sample time (``|e_v| dt``). Chosen by the
#: accuracy-cost measurement of docs/performance.md (the accuracy contract:
#: tests/test_integrators.py).
DOPRI5_TOL = 1e-10
BS3_TOL = 1e-9

#: Step budget of one call before it gives up (state NaN).
ERK_MAX_STEPS = 100000

#: Dormand & Prince (1980) 5(4), FSAL: rows of A (the last row is b, the 5th-order
#: weights), and E = b - b_hat (the embedded 4th-order weights' difference).
DP5_A = np.array(
    [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [1 / 5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3 / 40, 9 / 40, 0.0, 0.0, 0.0, 0.0, 0.0],
        [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0, 0.0, 0.0],
        [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0, 0.0, 0.0],
        [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0.0, 0.0],
        [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0],
    ]
)
DP5_E = np.array([71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40])

#: Bogacki & Shampine (1989) 3(2), FSAL (the pair of MATLAB's ode23).
BS3_A = np.array(
    [
        [0.0, 0.0, 0.0, 0.0],
        [1 / 2, 0.0, 0.0, 0.0],
        [0.0, 3 / 4, 0.0, 0.0],
        [2 / 9, 1 / 3, 4 / 9, 0.0],
    ]
)
BS3_E = np.array([2 / 9 - 7 / 24, 1 / 3 - 1 / 4, 4 / 9 - 1 / 3, -1 / 8])


@inline_kernel
def _rhs(K, me, y, out, tau, use_friction, smoothing):
    """``out = dx/dt`` at ``y`` (4,): ``(dqe, ddqe)``; returns the reach status."""
    a0, a1, bad, _ = forward_dynamics_k(K, me, y[0], y[1], y[2], y[3], tau, use_friction, smoothing)
    out[0] = y[2]
    out[1] = y[3]
    out[2] = a0
    out[3] = a1
    return bad


@kernel
def erk_advance(P, me, x, tau, dt, substeps, use_friction, smoothing, A, E, order, tol):
    """An embedded FSAL Runge-Kutta pair (``A`` (s, s) with the last row the weights of
    the propagated solution, ``E`` (s,) the error weights, ``order`` the lower order)
    over ``dt`` [s] with step-size control: the first trial step ``dt / substeps``, the
    error ``max(|e_q|, |e_v| dt) <= tol`` [m] per step, steps clipped to end on ``dt``.

    Returns ``(x_next (4,), status, evaluations)`` (status as :func:`rk4_advance`;
    state NaN with status -1 after :data:`ERK_MAX_STEPS` steps).
    """
    y = np.empty(4)
    work = np.empty((A.shape[0] + 1, 4))
    status, nev = erk_into(
        chain_constants(P),
        me,
        x,
        tau,
        dt,
        substeps,
        use_friction,
        smoothing,
        A,
        E,
        order,
        tol,
        y,
        work,
    )
    return y, status, nev


@kernel
def erk_into(K, me, x, tau, dt, substeps, use_friction, smoothing, A, E, order, tol, y, work):
    """:func:`erk_advance` on ``K``, the result into ``y`` (4,), the stages in ``work``
    (at least (s + 1, 4)); returns ``(status, evaluations)``. Allocates nothing."""
    s_n = A.shape[0]
    s = work[s_n]
    for j in range(4):
        y[j] = x[j]
    t = 0.0
    h = dt / substeps
    expo = -1.0 / (order + 1.0)
    nev = 1
    status = _rhs(K, me, y, work[0], tau, use_friction, smoothing)
    if status >= 0:
        _fill_nan(y)
        return status, nev
    steps = 0
    while t < dt:
        last = t + h >= dt * (1.0 - 1e-12)
        if last:
            h = dt - t
        steps += 1
        if steps > ERK_MAX_STEPS:
            _fill_nan(y)
            return -1, nev
        bad = -1
        for st in range(1, s_n):
            for j in range(4):
                acc = 0.0
                for m in range(st):
                    acc += A[st, m] * work[m, j]
                s[j] = y[j] + h * acc
            bad = _rhs(K, me, s, work[st], tau, use_friction, smoothing)
            nev += 1
            if bad >= 0:
                break
        if bad >= 0:  # a stage left the workspace: retry shorter, or give up
            if h < dt * 1e-9:
                _fill_nan(y)
                return bad, nev
            h *= 0.25
            continue
        err = 0.0
        for j in range(4):
            e = 0.0
            for m in range(s_n):
                e += E[m] * work[m, j]
            e = abs(h * e)
            if j >= 2:
                e *= dt
            e /= tol
            if e > err:
                err = e
        if not err <= 1.0:  # reject (also when NaN)
            h *= max(0.1, 0.9 * err**expo) if np.isfinite(err) else 0.1
            continue
        t = dt if last else t + h
        for j in range(4):
            y[j] = s[j]  # the last stage point is the new state (FSAL)
            work[0, j] = work[s_n - 1, j]
        h *= 5.0 if err == 0.0 else min(5.0, 0.9 * err**expo)
    return -1, nev


@inline_kernel
def _fill_nan(y):
    for j in range(y.shape[0]):
        y[j] = np.nan


@kernel
def dopri5_advance(P, me, x, tau, dt, substeps, use_friction, smoothing):
    """Dormand-Prince 5(4) over ``dt`` [s] with step-size control (:func:`erk_advance`,
    tolerance :data:`DOPRI5_TOL`); same arguments and return as :func:`rk4_advance`.
    Steps shrink only where the friction is stiff (joint rates within a few smoothing
    scales of zero) or the forces change fast."""
    y, status, _ = erk_advance(
        P, me, x, tau, dt, substeps, use_friction, smoothing, DP5_A, DP5_E, 4, DOPRI5_TOL
    )
    return y, status


@inline_kernel
def dopri5_advance_into(K, me, x, tau, dt, substeps, use_friction, smoothing, out, work):
    """:func:`dopri5_advance` on ``K``, into ``out`` (4,) with the stages in ``work``
    (8, 4); returns the status. Allocates nothing."""
    status, _ = erk_into(
        K,
        me,
        x,
        tau,
        dt,
        substeps,
        use_friction,
        smoothing,
        DP5_A,
        DP5_E,
        4,
        DOPRI5_TOL,
        out,
        work,
    )
    return status


@kernel
def bs3_advance_tol(P, me, x, tau, dt, substeps, use_friction, smoothing, tol):
    """:func:`erk_advance` with the Bogacki-Shampine pair written out on scalars (no
    arrays but the result; the same operations in the same order, so the same numbers):
    ``(x_next (4,), status, evaluations)``."""
    out = np.empty(4)
    status, nev = bs3_into(
        chain_constants(P), me, x, tau, dt, substeps, use_friction, smoothing, tol, out
    )
    return out, status, nev


@inline_kernel
def bs3_into(K, me, x, tau, dt, substeps, use_friction, smoothing, tol, out):
    """:func:`bs3_advance_tol` on ``K``, the result into ``out`` (4,); returns
    ``(status, evaluations)``. Allocates nothing."""
    y0 = x[0]
    y1 = x[1]
    y2 = x[2]
    y3 = x[3]
    # k1 = f(y): (y2, y3, a0, a1)
    p0, p1, bad, _ = forward_dynamics_k(K, me, y0, y1, y2, y3, tau, use_friction, smoothing)
    nev = 1
    if bad >= 0:
        _fill_nan(out)
        return bad, nev
    k10, k11, k12, k13 = y2, y3, p0, p1
    t = 0.0
    h = dt / substeps
    steps = 0
    a21 = BS3_A[1, 0]
    a32 = BS3_A[2, 1]
    a41 = BS3_A[3, 0]
    a42 = BS3_A[3, 1]
    a43 = BS3_A[3, 2]
    e1 = BS3_E[0]
    e2 = BS3_E[1]
    e3 = BS3_E[2]
    e4 = BS3_E[3]
    while t < dt:
        last = t + h >= dt * (1.0 - 1e-12)
        if last:
            h = dt - t
        steps += 1
        if steps > ERK_MAX_STEPS:
            _fill_nan(out)
            return -1, nev
        s0 = y0 + h * (a21 * k10)
        s1 = y1 + h * (a21 * k11)
        s2 = y2 + h * (a21 * k12)
        s3 = y3 + h * (a21 * k13)
        p0, p1, bad, _ = forward_dynamics_k(K, me, s0, s1, s2, s3, tau, use_friction, smoothing)
        nev += 1
        k20, k21, k22, k23 = s2, s3, p0, p1
        if bad < 0:
            s0 = y0 + h * (a32 * k20)
            s1 = y1 + h * (a32 * k21)
            s2 = y2 + h * (a32 * k22)
            s3 = y3 + h * (a32 * k23)
            p0, p1, bad, _ = forward_dynamics_k(K, me, s0, s1, s2, s3, tau, use_friction, smoothing)
            nev += 1
        k30, k31, k32, k33 = s2, s3, p0, p1
        if bad < 0:
            s0 = y0 + h * ((a41 * k10 + a42 * k20) + a43 * k30)
            s1 = y1 + h * ((a41 * k11 + a42 * k21) + a43 * k31)
            s2 = y2 + h * ((a41 * k12 + a42 * k22) + a43 * k32)
            s3 = y3 + h * ((a41 * k13 + a42 * k23) + a43 * k33)
            p0, p1, bad, _ = forward_dynamics_k(K, me, s0, s1, s2, s3, tau, use_friction, smoothing)
            nev += 1
        if bad >= 0:  # a stage left the workspace: retry shorter, or give up
            if h < dt * 1e-9:
                _fill_nan(out)
                return bad, nev
            h *= 0.25
            continue
        k40, k41, k42, k43 = s2, s3, p0, p1
        err = 0.0
        e = abs(h * (((e1 * k10 + e2 * k20) + e3 * k30) + e4 * k40)) / tol
        err = max(err, e)
        e = abs(h * (((e1 * k11 + e2 * k21) + e3 * k31) + e4 * k41)) / tol
        err = max(err, e)
        e = abs(h * (((e1 * k12 + e2 * k22) + e3 * k32) + e4 * k42)) * dt / tol
        err = max(err, e)
        e = abs(h * (((e1 * k13 + e2 * k23) + e3 * k33) + e4 * k43)) * dt / tol
        err = max(err, e)
        if not err <= 1.0:  # reject (also when NaN)
            h *= max(0.1, 0.9 * err ** (-1.0 / 3.0)) if np.isfinite(err) else 0.1
            continue
        t = dt if last else t + h
        y0, y1, y2, y3 = s0, s1, s2, s3
        k10, k11, k12, k13 = k40, k41, k42, k43
        h *= 5.0 if err == 0.0 else min(5.0, 0.9 * err ** (-1.0 / 3.0))
    out[0] = y0
    out[1] = y1
    out[2] = y2
    out[3] = y3
    return -1, nev


@kernel
def bs3_advance(P, me, x, tau, dt, substeps, use_friction, smoothing):
    """Bogacki-Shampine 3(2) over ``dt`` [s] with step-size control (tolerance
    :data:`BS3_TOL`; :func:`bs3_advance_tol`); same arguments and return as
    :func:`rk4_advance`. Third order, four force evaluations per step (the last one is
    the next step's first), one step per 2 ms sample where the dynamics is smooth."""
    y, status, _ = bs3_advance_tol(P, me, x, tau, dt, substeps, use_friction, smoothing, BS3_TOL)
    return y, status


@inline_kernel
def bs3_advance_into(K, me, x, tau, dt, substeps, use_friction, smoothing, out, work):
    """:func:`bs3_advance` on ``K``, into ``out`` (4,) (as :func:`rk4_advance_into`)."""
    status, _ = bs3_into(K, me, x, tau, dt, substeps, use_friction, smoothing, BS3_TOL, out)
    return status


#: The plant integrators by name: kernel with the signature and return of
#: :func:`rk4_advance`.
INTEGRATORS = {
    "rk4": rk4_advance,
    "semi_implicit": semi_implicit_advance,
    "dopri5": dopri5_advance,
    "bs3": bs3_advance,
}

#: The same integrators on the derived constants, allocating nothing (the compiled
#: plant's): ``f(K, me, x, tau, dt, substeps, use_friction, smoothing, out, work) ->
#: status``, ``out`` (4,) the new state, ``work`` (8, 4) scratch.
INTEGRATORS_INTO = {
    "rk4": rk4_advance_into,
    "semi_implicit": semi_implicit_advance_into,
    "dopri5": dopri5_advance_into,
    "bs3": bs3_advance_into,
}
