"""Fixed-step Runge-Kutta 4 integration of the rigid task-space model (pure kernels).

State ``x = [qe, dqe]`` (4,) [m, m/s]. The right-hand side is
:func:`rapm.dynamics.task.forward_dynamics`; the actuator torques are held constant
over a step (zero-order hold).
"""

from __future__ import annotations

import numpy as np

from .._jit import kernel
from ..dynamics.task import forward_dynamics


@kernel
def rk4_step(P, me, x, tau, dt, use_friction, smoothing):
    """One classical RK4 step of length ``dt`` [s] from ``x`` (4,) under torques ``tau`` (n,).

    Returns ``(x_next (4,), status)``; ``status`` is -1 when every stage was inside the
    workspace, else the index of a chain that could not reach a stage point.
    """
    k = np.empty((4, 4))
    xs = x.copy()
    status = -1
    for s in range(4):
        if s == 1 or s == 2:
            h = 0.5 * dt
        else:
            h = dt
        if s > 0:
            for j in range(4):
                xs[j] = x[j] + h * k[s - 1, j]
        ddqe, bad, _ = forward_dynamics(P, me, xs[0:2], xs[2:4], tau, use_friction, smoothing)
        if bad >= 0:
            status = bad
            return np.full(4, np.nan), status
        k[s, 0] = xs[2]
        k[s, 1] = xs[3]
        k[s, 2] = ddqe[0]
        k[s, 3] = ddqe[1]
    out = np.empty(4)
    for j in range(4):
        out[j] = x[j] + dt / 6.0 * (k[0, j] + 2.0 * k[1, j] + 2.0 * k[2, j] + k[3, j])
    return out, status


@kernel
def rk4_advance(P, me, x, tau, dt, substeps, use_friction, smoothing):
    """``substeps`` RK4 steps of ``dt / substeps`` each under the held torques ``tau``.

    Returns ``(x_next (4,), status)`` as :func:`rk4_step`.
    """
    h = dt / substeps
    y = x.copy()
    for _ in range(substeps):
        y, status = rk4_step(P, me, y, tau, h, use_friction, smoothing)
        if status >= 0:
            return y, status
    return y, -1
