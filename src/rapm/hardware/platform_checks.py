"""The safety layer's per-sample reading check on a platform machine, as one compiled
kernel beside the point machine's (:func:`rapm.hardware.checks.check_reading`, which
stays as it is): the same checks in the same order, in the platform's units, plus its
orientation.

Units: a reading ``qa_i`` is an angle [rad] of an RRR chain (its differences wrapped)
or a length [m] of a PRR slider or RPR leg (not wrapped); the estimate ``qe = [px, py,
phi]`` [m, m, rad]; the workspace measure is the scale-aware ``cond(S diag(1, 1,
1/L))`` (docs/model.md, "Conditioning"), L the characteristic length. Returns
``(code, joint, value)`` with the codes of :mod:`rapm.hardware.checks` and
:data:`ORIENTATION` (the estimate's angle too far from the reference's).
"""

from __future__ import annotations

import math

from .._jit import kernel
from ..mechanism.kernels.platform import (
    ALPHA,
    AX,
    AY,
    CX,
    CY,
    HI,
    KIND,
    L1,
    L2,
    LO,
    PRR,
    RRR,
    forward_kinematics_into,
)
from .checks import (
    ABOVE_MAX,
    BELOW_MIN,
    CONDITION,
    FK_FAILED,
    FROZEN,
    FROZEN_MOTION,
    FROZEN_SAMPLES,
    INCONSISTENT,
    MAX_COND,
    MAX_INC,
    MAX_TRACK,
    MAX_VEL,
    MIN_REACH,
    MIN_TRANS,
    NONFINITE,
    OK,
    REACH,
    TRACKING,
    TRANSMISSION,
    VELOCITY,
)

#: The estimate's orientation is more than ``max_orientation_error`` [rad] from the
#: reference's.
ORIENTATION = 12
#: Indices of the platform's entries in ``lim`` after the point layout's eight.
MAX_PHI_ERR, CHAR_LENGTH = 8, 9


@kernel
def _wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


@kernel
def joint_difference(T, j, a, b):
    """``a - b`` of joint ``j``: wrapped for an RRR angle, plain for a length [m]."""
    d = a - b
    return _wrap(d) if T[j, KIND] == RRR else d


@kernel
def reach_margins(T, qe, w, out):
    """Per chain, the distance [m] from the boundary of its reach at the pose ``qe`` (the
    kinematics of ``w`` at ``qe``): an RRR chain's annulus ``|l1 - l2| < |C - A| <
    l1 + l2``; a PRR or RPR chain's stroke (and a PRR link's reach across its axis)."""
    c = math.cos(qe[2])
    s = math.sin(qe[2])
    for i in range(T.shape[0]):
        cx = qe[0] + c * T[i, CX] - s * T[i, CY]
        cy = qe[1] + s * T[i, CX] + c * T[i, CY]
        if T[i, KIND] == RRR:
            d = math.hypot(cx - T[i, AX], cy - T[i, AY])
            out[i] = min(T[i, L1] + T[i, L2] - d, d - abs(T[i, L1] - T[i, L2]))
        else:
            q = w.qa[i]
            m = min(q - T[i, LO], T[i, HI] - q)
            if T[i, KIND] == PRR:
                # the link's reach across the axis: l - |distance of C from the axis|
                sa = math.sin(T[i, ALPHA])
                ca = math.cos(T[i, ALPHA])
                across = abs(-(cx - T[i, AX]) * sa + (cy - T[i, AY]) * ca)
                m = min(m, T[i, L2] - across)
            out[i] = m


@kernel
def scaled_condition(S, L):
    """``cond(S diag(1, 1, 1/L))`` of an (n, 3) ``S``, from the eigenvalues of the 3 x 3
    normal matrix in closed form (the trigonometric solution of its cubic)."""
    a00 = 0.0
    a01 = 0.0
    a02 = 0.0
    a11 = 0.0
    a12 = 0.0
    a22 = 0.0
    for i in range(S.shape[0]):
        x = S[i, 0]
        y = S[i, 1]
        z = S[i, 2] / L
        a00 += x * x
        a01 += x * y
        a02 += x * z
        a11 += y * y
        a12 += y * z
        a22 += z * z
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    q = (a00 + a11 + a22) / 3.0
    p2 = (a00 - q) ** 2 + (a11 - q) ** 2 + (a22 - q) ** 2 + 2.0 * p1
    if p2 <= 0.0:  # a multiple of the identity
        return 1.0 if q > 0 else math.inf
    p = math.sqrt(p2 / 6.0)
    b00 = (a00 - q) / p
    b11 = (a11 - q) / p
    b22 = (a22 - q) / p
    b01 = a01 / p
    b02 = a02 / p
    b12 = a12 / p
    r = 0.5 * (
        b00 * (b11 * b22 - b12 * b12)
        - b01 * (b01 * b22 - b12 * b02)
        + b02 * (b01 * b12 - b11 * b02)
    )
    r = min(1.0, max(-1.0, r))
    phi = math.acos(r) / 3.0
    e1 = q + 2.0 * p * math.cos(phi)
    e3 = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    if not e3 > 0.0:
        return math.inf
    return math.sqrt(e1 / e3)


@kernel
def check_platform_reading(
    T, qa, prev_qa, qa_ref, qe_ref, k, since, guess, dt, lim, jmin, jmax, qe_out, inc_out, w, rm
):
    """Checks of one reading ``qa`` (n,) at sample ``k`` on a platform (see the module):
    frozen encoders (as the point check), least-squares FK from ``guess`` (3,) into
    ``qe_out`` (3,) with the absolute inconsistency into ``inc_out`` (n,), joint
    tracking against ``qa_ref`` (N, n), joint range, joint rates, the orientation
    against ``qe_ref`` (N, 3) [rad], every chain's reach margin (into ``rm`` (n,)) [m],
    transmission and the scale-aware ``cond(S)`` at the estimate. ``w`` the platform
    kernels' work record of n chains."""
    n = qa.shape[0]
    kk = min(k, qa_ref.shape[0] - 1)
    for j in range(n):
        if not math.isfinite(qa[j]):
            return NONFINITE, j, qa[j]
    for j in range(n):
        if qa[j] != prev_qa[j]:
            since[j] = k
        moved = abs(joint_difference(T, j, qa_ref[kk, j], qa_ref[min(since[j], kk), j]))
        if moved > lim[FROZEN_MOTION] and k - since[j] >= lim[FROZEN_SAMPLES]:
            return FROZEN, j, moved
    _it, status = forward_kinematics_into(T, qa, guess, 1e-14, 50, w, qe_out)
    if status != 0:
        return FK_FAILED, -1, float(status)
    worst = -1
    wv = 0.0
    for j in range(n):
        a = abs(w.r[j])
        inc_out[j] = a
        if a > wv:
            wv = a
            worst = j
    if wv > lim[MAX_INC]:
        return INCONSISTENT, worst, wv
    for j in range(n):
        e = abs(joint_difference(T, j, qa[j], qa_ref[kk, j]))
        if e > lim[MAX_TRACK]:
            return TRACKING, j, e
        if qa[j] < jmin[j]:
            return BELOW_MIN, j, qa[j]
        if qa[j] > jmax[j]:
            return ABOVE_MAX, j, qa[j]
        v = abs(joint_difference(T, j, qa[j], prev_qa[j])) / dt
        if v > lim[MAX_VEL]:
            return VELOCITY, j, v
    ephi = abs(_wrap(qe_out[2] - qe_ref[min(k, qe_ref.shape[0] - 1), 2]))
    if ephi > lim[MAX_PHI_ERR]:
        return ORIENTATION, -1, ephi
    reach_margins(T, qe_out, w, rm)
    for i in range(n):
        if rm[i] < lim[MIN_REACH]:
            return REACH, i, rm[i]
    for i in range(n):
        if w.tr[i] < lim[MIN_TRANS]:
            return TRANSMISSION, i, w.tr[i]
    cond = scaled_condition(w.S, lim[CHAR_LENGTH])
    if not cond <= lim[MAX_COND]:
        return CONDITION, -1, cond
    return OK, -1, 0.0
