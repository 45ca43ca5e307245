"""The safety layer's per-sample checks as compiled kernels (no allocation beyond the
kinematics kernels' small results, no Python objects): a few microseconds per sample
where the same checks written with NumPy calls cost ~0.1-0.5 ms on a loaded machine.

Each returns ``(code, joint, value)``: ``code`` 0 when every check passed, else the
first violation (:data:`READING_CODES`, :data:`TORQUE_CODES`); ``joint`` the 0-based
joint or chain concerned; ``value`` the offending quantity. The safety layer turns a
code into its message.
"""

from __future__ import annotations

import math

from .._jit import kernel
from ..mechanism.kernels.point import (
    forward_kinematics,
    inverse_kinematics,
    jacobian_from_angles,
    reach_margin,
    singular_values,
    wrap_angle,
)

OK = 0
# reading checks
NONFINITE, FROZEN, FK_FAILED, INCONSISTENT, TRACKING = 1, 2, 3, 4, 5
BELOW_MIN, ABOVE_MAX, VELOCITY, REACH, TRANSMISSION, CONDITION = 6, 7, 8, 9, 10, 11
# torque checks
TORQUE_NONFINITE, TORQUE_LIMIT, TORQUE_RATE = 20, 21, 22

# indices into the ``lim`` array of check_reading
MAX_INC, MAX_TRACK, MAX_VEL, MIN_REACH, MIN_TRANS, MAX_COND, FROZEN_MOTION, FROZEN_SAMPLES = range(
    8
)


@kernel
def check_reading(P, qa, prev_qa, qa_ref, k, since, guess, dt, lim, jmin, jmax, qe_out, inc_out):
    """Checks of one reading ``qa`` (n,) [rad] at sample ``k`` (``prev_qa`` the last
    checked one, ``dt`` [s] before): frozen encoders (unchanged for ``FROZEN_SAMPLES``
    samples while the reference table ``qa_ref`` (N, n) moved more than
    ``FROZEN_MOTION``; ``since`` (n,) int64, updated: the sample each reading last
    changed), least-squares FK from ``guess`` (result in ``qe_out`` (2,) [m], absolute
    inconsistency in ``inc_out`` (n,) [rad]), tracking, joint range ``jmin, jmax``,
    joint rate, reach margin, transmission and ``cond(S)`` at the estimate."""
    n = qa.shape[0]
    kk = min(k, qa_ref.shape[0] - 1)
    for j in range(n):
        if not math.isfinite(qa[j]):
            return NONFINITE, j, qa[j]
    for j in range(n):
        if qa[j] != prev_qa[j]:
            since[j] = k
        moved = abs(wrap_angle(qa_ref[kk, j] - qa_ref[min(since[j], kk), j]))
        if moved > lim[FROZEN_MOTION] and k - since[j] >= lim[FROZEN_SAMPLES]:
            return FROZEN, j, moved
    qe, r, _it, status = forward_kinematics(P, qa, guess, True, 1e-14, 50)
    if status != 0:
        return FK_FAILED, -1, float(status)
    qe_out[0] = qe[0]
    qe_out[1] = qe[1]
    worst = -1
    wv = 0.0
    for j in range(n):
        a = abs(wrap_angle(r[j]))
        inc_out[j] = a
        if a > wv:
            wv = a
            worst = j
    if wv > lim[MAX_INC]:
        return INCONSISTENT, worst, wv
    for j in range(n):
        e = abs(wrap_angle(qa[j] - qa_ref[kk, j]))
        if e > lim[MAX_TRACK]:
            return TRACKING, j, e
        if qa[j] < jmin[j]:
            return BELOW_MIN, j, qa[j]
        if qa[j] > jmax[j]:
            return ABOVE_MAX, j, qa[j]
        v = abs(wrap_angle(qa[j] - prev_qa[j])) / dt
        if v > lim[MAX_VEL]:
            return VELOCITY, j, v
    rm = reach_margin(P, qe)
    for i in range(n):
        if rm[i] < lim[MIN_REACH]:
            return REACH, i, rm[i]
    qa_e, phi, bad = inverse_kinematics(P, qe)
    if bad >= 0:
        return REACH, bad, -1.0
    for i in range(n):
        t = abs(math.sin(phi[i] - qa_e[i]))
        if t < lim[MIN_TRANS]:
            return TRANSMISSION, i, t
    S, _ = jacobian_from_angles(P, qa_e, phi)
    sv = singular_values(S)
    cond = sv[0] / sv[1] if sv[1] > 0 else math.inf
    if not cond <= lim[MAX_COND]:
        return CONDITION, -1, cond
    return OK, -1, 0.0


@kernel
def check_torque(raw, tau_lim, scale, prev_tau, dt, rate_lim, tau_out):
    """The law's torques ``raw`` (n,) [N m]: finite, within ``tau_lim`` (n,); scaled
    by ``scale`` into ``tau_out``, changing from ``prev_tau`` by at most ``rate_lim``
    [N m/s] over ``dt`` [s]."""
    n = raw.shape[0]
    for j in range(n):
        if not math.isfinite(raw[j]):
            return TORQUE_NONFINITE, j, raw[j]
    for j in range(n):
        if abs(raw[j]) > tau_lim[j]:
            return TORQUE_LIMIT, j, raw[j]
    for j in range(n):
        tau_out[j] = raw[j] * scale
        rate = abs(tau_out[j] - prev_tau[j]) / dt
        if rate > rate_lim:
            return TORQUE_RATE, j, rate
    return OK, -1, 0.0
