"""Integration of a platform machine's rigid task-space model (pure kernels): the
point plant's schemes (:mod:`.integrators`) on the state ``x = [qe, dqe]`` (6,)
(m, m, rad and their rates) -- classical RK4 with fixed substeps, and the embedded
pairs Dormand-Prince 5(4) and Bogacki-Shampine 3(2) with the same step-size control,
tolerances and step limit. The right-hand side is
:func:`rapm.dynamics.platform_kernels.forward_dynamics_into`; the actuator efforts are
held over a step (zero-order hold).

Every kernel has the signature ``f(T, pl, x, tau, dt, substeps, use_friction,
smoothing, out, work, pw) -> status``: ``out`` (6,) the new state, ``work`` (8, 6)
the stages, ``pw`` the kernels' :class:`~rapm.kinematics.platform_kernels.PlatformWork`;
status -1 (fine), a chain index >= 0 (a stage left its reach or stroke), or -3
(``Me`` not positive definite). The state is NaN when the status is not -1.
The semi-implicit scheme is not available on platforms.
"""

from __future__ import annotations

import numpy as np

from .._jit import inline_kernel, kernel
from ..mechanism.kernels.platform import forward_dynamics_into
from .integrators import BS3_A, BS3_E, BS3_TOL, DOPRI5_TOL, DP5_A, DP5_E, ERK_MAX_STEPS

#: Status of a stage where ``Me`` was not positive definite.
NOT_SPD = -3


@inline_kernel
def _rhs(T, pl, y, out, tau, use_friction, smoothing, pw):
    """``out = dx/dt`` at ``y`` (6,); returns -1, the chain out of reach, or -3."""
    bad, st = forward_dynamics_into(T, pl, y[:3], y[3:], tau, use_friction, smoothing, pw, out[3:])
    for j in range(3):
        out[j] = y[3 + j]
    if bad >= 0:
        return bad
    if st != 0:
        return NOT_SPD
    return -1


@inline_kernel
def _fill_nan(y):
    for j in range(y.shape[0]):
        y[j] = np.nan


@kernel
def platform_rk4_into(T, pl, x, tau, dt, substeps, use_friction, smoothing, out, work, pw):
    """``substeps`` classical RK4 steps of ``dt / substeps`` (see the module docstring)."""
    h = dt / substeps
    y = out
    for j in range(6):
        y[j] = x[j]
    k = work[0]
    acc = work[1]
    s = work[2]
    for _ in range(substeps):
        for j in range(6):
            acc[j] = 0.0
            s[j] = y[j]
        for stage in range(4):
            st = _rhs(T, pl, s, k, tau, use_friction, smoothing, pw)
            if st != -1:
                _fill_nan(y)
                return st
            w = 1.0 if stage == 0 or stage == 3 else 2.0
            c = 0.5 * h if stage < 2 else h
            for j in range(6):
                acc[j] += w * k[j]
                s[j] = y[j] + c * k[j]
        for j in range(6):
            y[j] = y[j] + (h / 6.0) * acc[j]
    return -1


@kernel
def platform_erk_into(
    T, pl, x, tau, dt, substeps, use_friction, smoothing, A, E, order, tol, y, work, pw
):
    """An embedded FSAL pair (``A``, ``E``, ``order``) over ``dt`` [s] with step-size
    control as :func:`rapm.simulation.integrators.erk_into`: the error
    ``max(|e_q|, |e_v| dt) <= tol`` per step (``e_q`` in m and rad), the first trial
    step ``dt / substeps``. Returns the status (module docstring)."""
    s_n = A.shape[0]
    s = work[s_n]
    for j in range(6):
        y[j] = x[j]
    t = 0.0
    h = dt / substeps
    expo = -1.0 / (order + 1.0)
    status = _rhs(T, pl, y, work[0], tau, use_friction, smoothing, pw)
    if status != -1:
        _fill_nan(y)
        return status
    steps = 0
    while t < dt:
        last = t + h >= dt * (1.0 - 1e-12)
        if last:
            h = dt - t
        steps += 1
        if steps > ERK_MAX_STEPS:
            _fill_nan(y)
            return -1
        bad = -1
        for st in range(1, s_n):
            for j in range(6):
                acc = 0.0
                for m in range(st):
                    acc += A[st, m] * work[m, j]
                s[j] = y[j] + h * acc
            bad = _rhs(T, pl, s, work[st], tau, use_friction, smoothing, pw)
            if bad != -1:
                break
        if bad != -1:  # a stage left the workspace: retry shorter, or give up
            if h < dt * 1e-9:
                _fill_nan(y)
                return bad
            h *= 0.25
            continue
        err = 0.0
        for j in range(6):
            e = 0.0
            for m in range(s_n):
                e += E[m] * work[m, j]
            e = abs(h * e)
            if j >= 3:
                e *= dt
            e /= tol
            if e > err:
                err = e
        if not err <= 1.0:
            h *= max(0.1, 0.9 * err**expo) if np.isfinite(err) else 0.1
            continue
        t = dt if last else t + h
        for j in range(6):
            y[j] = s[j]
            work[0, j] = work[s_n - 1, j]
        h *= 5.0 if err == 0.0 else min(5.0, 0.9 * err**expo)
    return -1


@kernel
def platform_dopri5_into(T, pl, x, tau, dt, substeps, use_friction, smoothing, out, work, pw):
    """Dormand-Prince 5(4), tolerance :data:`~.integrators.DOPRI5_TOL`."""
    return platform_erk_into(
        T,
        pl,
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
        pw,
    )


@kernel
def platform_bs3_into(T, pl, x, tau, dt, substeps, use_friction, smoothing, out, work, pw):
    """Bogacki-Shampine 3(2), tolerance :data:`~.integrators.BS3_TOL`."""
    return platform_erk_into(
        T,
        pl,
        x,
        tau,
        dt,
        substeps,
        use_friction,
        smoothing,
        BS3_A,
        BS3_E,
        2,
        BS3_TOL,
        out,
        work,
        pw,
    )


#: The platform plant's integrators by name (the point plant's names; no
#: ``semi_implicit``).
PLATFORM_INTEGRATORS = {
    "rk4": platform_rk4_into,
    "dopri5": platform_dopri5_into,
    "bs3": platform_bs3_into,
}
