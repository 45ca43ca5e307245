"""Fixed-step Runge-Kutta 4 integration of the rigid task-space model (pure kernels).

State ``x = [qe, dqe]`` (4,) [m, m/s]. The right-hand side is
:func:`rapm.dynamics.task.forward_dynamics_k`; the actuator torques are held constant
over a step (zero-order hold).
"""

from __future__ import annotations

import numpy as np

from .._jit import inline_kernel, kernel
from ..dynamics.task import forward_dynamics_k
from ..model.derived import chain_constants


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
    registers between substeps (:func:`rk4_step_terms`): no allocation but the result.
    """
    h = dt / substeps
    K = chain_constants(P)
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
    out = np.empty(4)
    out[0] = y0
    out[1] = y1
    out[2] = y2
    out[3] = y3
    return out, status
