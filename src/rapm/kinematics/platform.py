"""Kinematics of a platform machine: per-chain closed-form inverse kinematics with its
branch, the chain Jacobians, the active-joint Jacobian ``S`` (n, 3), ``S' dqe`` and the
Gauss-Newton forward kinematics from all encoders (pure NumPy functions).

Pose ``qe = [px, py, phi]`` (m, m, rad); chain ``i`` meets the platform at
``C_i = p + R(phi) c_i``. Cut at ``C_i``, chain ``i`` is an open chain with two
coordinates ``theta_i = (a_i, b_i)`` -- the actuated one first -- and its tip
``C_i = tip_i(theta_i)``, ``dC_i = J_i dtheta_i``:

* RRR ``theta = (t, psi)`` the active and passive links' absolute angles [rad]:
  ``C = A + l1 u(t) + l2 u(psi)``, ``J = [l1 n(t), l2 n(psi)]``;
* PRR ``theta = (s, psi)`` the slider position [m] along ``u(alpha)`` and the passive
  link's angle: ``C = A + s u(alpha) + l u(psi)``, ``J = [u(alpha), l n(psi)]``;
* RPR ``theta = (rho, beta)`` the leg's length [m] and angle: ``C = A + rho u(beta)``,
  ``J = [u(beta), rho n(beta)]``;

with ``u(a) = (cos a, sin a)``, ``n(a) = E u(a) = (-sin a, cos a)``, ``E`` the 90 degree
rotation. The closure's velocity ``dC_i = K_i dqe`` with ``K_i = [I_2, E R(phi) c_i]``
(2, 3) gives ``dtheta_i = H_i dqe``, ``H_i = J_i^{-1} K_i``; row ``i`` of ``S`` is the
first row of ``H_i``. Differentiating once more, ``dK_i/dt = [0, -R c_i phi']`` and
``d(J_i^{-1})/dt = -J_i^{-1} J_i' J_i^{-1}``, so

    dH_i/dt = J_i^{-1} (dK_i/dt - J_i' H_i),
    (S' dqe)_i = [J_i^{-1} (-R c_i phi'^2 - J_i' dtheta_i)]_0.

For an RRR chain this ``S`` row is ``[d_i^T, d_i^T E R c_i] / (l1 sin(psi_i - t_i))``
with ``d_i = u(psi_i)`` (the note's ``J_q^{-1} J_x`` form), and for RPR ``[e_i^T,
e_i^T E R c_i]`` with ``e_i = u(beta_i)``.

The RRR encoder reads ``qa = wrap(t + encoder_offset)``; PRR and RPR read ``s`` and
``rho`` [m].
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

E = np.array([[0.0, -1.0], [1.0, 0.0]])


def rotation(phi: float) -> np.ndarray:
    """``R(phi)`` (2, 2)."""
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s], [s, c]])


def _u(a: float) -> np.ndarray:
    return np.array([math.cos(a), math.sin(a)])


def _n(a: float) -> np.ndarray:
    return np.array([-math.sin(a), math.cos(a)])


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def attachment_points(params, qe) -> np.ndarray:
    """Attachment points ``C_i`` (n, 2) [m] in the world at the pose ``qe`` (3,)."""
    R = rotation(qe[2])
    att = np.array([c.attachment for c in params.chains])
    return qe[:2] + att @ R.T


class ChainIK(NamedTuple):
    """One chain's inverse kinematics: ``ok``; ``reason`` when not (``"reach"`` or
    ``"stroke"``); ``qa`` the encoder reading; ``theta`` (2,) the open chain's
    coordinates."""

    ok: bool
    reason: str
    qa: float
    theta: np.ndarray


def chain_inverse_kinematics(c, C) -> ChainIK:
    """Closed-form IK of chain ``c`` with its tip at ``C`` (2,) [m], on its branch."""
    nan = np.full(2, np.nan)
    r = np.asarray(C, dtype=float) - np.asarray(c.base)
    if c.kind == "RRR":
        l1, l2 = c.active_length, c.passive_length
        d = math.hypot(r[0], r[1])
        if d > l1 + l2 or d < abs(l1 - l2) or d == 0.0:
            return ChainIK(False, "reach", math.nan, nan)
        cg = (l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d)
        t = math.atan2(r[1], r[0]) + c.working_mode * math.acos(min(1.0, max(-1.0, cg)))
        b = r - l1 * _u(t)
        psi = math.atan2(b[1], b[0])
        return ChainIK(True, "", _wrap(t + c.encoder_offset), np.array([_wrap(t), psi]))
    if c.kind == "PRR":
        ua = _u(c.axis_angle)
        along = float(r @ ua)
        across = float(r @ _n(c.axis_angle))
        disc = c.passive_length**2 - across * across
        if disc < 0.0:
            return ChainIK(False, "reach", math.nan, nan)
        s = along + c.working_mode * math.sqrt(disc)
        if not c.stroke[0] <= s <= c.stroke[1]:
            return ChainIK(False, "stroke", s, nan)
        b = r - s * ua
        return ChainIK(True, "", s, np.array([s, math.atan2(b[1], b[0])]))
    # RPR
    rho = math.hypot(r[0], r[1])
    if not c.stroke[0] <= rho <= c.stroke[1]:
        return ChainIK(False, "stroke", rho, nan)
    return ChainIK(True, "", rho, np.array([rho, math.atan2(r[1], r[0])]))


def chain_tip(c, theta) -> np.ndarray:
    """The open chain's tip ``C`` (2,) [m] at ``theta`` (2,)."""
    a, b = theta
    A = np.asarray(c.base, dtype=float)
    if c.kind == "RRR":
        return A + c.active_length * _u(a) + c.passive_length * _u(b)
    if c.kind == "PRR":
        return A + a * _u(c.axis_angle) + c.passive_length * _u(b)
    return A + a * _u(b)


def jacobian_entries(c, a: float, b: float) -> tuple[float, float, float, float]:
    """``(J00, J01, J10, J11)`` of :func:`chain_jacobian` at ``theta = (a, b)``."""
    if c.kind == "RRR":
        l1, l2 = c.active_length, c.passive_length
        return -l1 * math.sin(a), -l2 * math.sin(b), l1 * math.cos(a), l2 * math.cos(b)
    if c.kind == "PRR":
        l = c.passive_length
        return math.cos(c.axis_angle), -l * math.sin(b), math.sin(c.axis_angle), l * math.cos(b)
    cb, sb = math.cos(b), math.sin(b)
    return cb, -a * sb, sb, a * cb


def chain_jacobian(c, theta) -> np.ndarray:
    """``J`` (2, 2) with ``dC = J dtheta``."""
    j00, j01, j10, j11 = jacobian_entries(c, float(theta[0]), float(theta[1]))
    return np.array([[j00, j01], [j10, j11]])


def chain_jacobian_dot(c, theta, dtheta) -> np.ndarray:
    """``J'`` (2, 2), the time derivative of :func:`chain_jacobian` along ``dtheta``."""
    a, b = theta
    da, db = dtheta
    if c.kind == "RRR":
        return np.column_stack([-c.active_length * da * _u(a), -c.passive_length * db * _u(b)])
    if c.kind == "PRR":
        return np.column_stack([np.zeros(2), -c.passive_length * db * _u(b)])
    return np.column_stack([db * _n(b), da * _n(b) - a * db * _u(b)])


def chain_transmission(c, theta) -> float:
    """The chain's transmission in [0, 1]: ``|det J| / (product of the columns' norms)``
    -- ``|sin(psi - t)|`` (RRR), ``|cos(psi - alpha)|`` (PRR), 1 (RPR: no serial
    singularity inside a stroke with ``rho_min > 0``)."""
    j00, j01, j10, j11 = jacobian_entries(c, float(theta[0]), float(theta[1]))
    return abs(j00 * j11 - j01 * j10) / (math.hypot(j00, j10) * math.hypot(j01, j11))


class PlatformKinematics(NamedTuple):
    """Everything the dynamics needs at one pose: ``qa`` (n,), ``theta`` (n, 2),
    ``J`` and ``Jinv`` (n, 2, 2), ``K`` (n, 2, 3), ``H`` (n, 2, 3), ``S`` (n, 3), ``Rc``
    (n, 2) = ``R(phi) c_i``, ``transmission`` (n,)."""

    qa: np.ndarray
    theta: np.ndarray
    J: np.ndarray
    Jinv: np.ndarray
    K: np.ndarray
    H: np.ndarray
    S: np.ndarray
    Rc: np.ndarray
    transmission: np.ndarray


class PlatformReachError(Exception):
    """Internal: chain ``chain`` (0-based) cannot reach the pose (``reason``)."""

    def __init__(self, chain: int, reason: str, value: float):
        self.chain = chain
        self.reason = reason
        self.value = value
        super().__init__(chain, reason)


def inverse_kinematics(params, qe) -> tuple[np.ndarray, np.ndarray]:
    """``(qa (n,), theta (n, 2))`` at the pose ``qe`` (3,); raises
    :class:`PlatformReachError` naming the first chain that cannot reach it."""
    Cs = attachment_points(params, qe)
    n = params.n
    qa = np.empty(n)
    theta = np.empty((n, 2))
    for i, c in enumerate(params.chains):
        ik = chain_inverse_kinematics(c, Cs[i])
        if not ik.ok:
            raise PlatformReachError(i, ik.reason, ik.qa)
        qa[i] = ik.qa
        theta[i] = ik.theta
    return qa, theta


def kinematics(params, qe) -> PlatformKinematics:
    """:class:`PlatformKinematics` at ``qe`` (3,) (raises :class:`PlatformReachError`)."""
    qa, theta = inverse_kinematics(params, qe)
    n = params.n
    j = np.array(
        [jacobian_entries(c, theta[i, 0], theta[i, 1]) for i, c in enumerate(params.chains)]
    )
    J = j.reshape(n, 2, 2)
    det = j[:, 0] * j[:, 3] - j[:, 1] * j[:, 2]
    Jinv = np.stack([j[:, 3], -j[:, 1], -j[:, 2], j[:, 0]], axis=1).reshape(n, 2, 2)
    Jinv /= det[:, None, None]
    Rc = np.array([c.attachment for c in params.chains]) @ rotation(qe[2]).T
    K = np.zeros((n, 2, 3))
    K[:, 0, 0] = K[:, 1, 1] = 1.0
    K[:, 0, 2] = -Rc[:, 1]  # E R c
    K[:, 1, 2] = Rc[:, 0]
    H = Jinv @ K
    tr = np.abs(det) / (np.hypot(j[:, 0], j[:, 2]) * np.hypot(j[:, 1], j[:, 3]))
    return PlatformKinematics(qa, theta, J, Jinv, K, H, H[:, 0, :].copy(), Rc, tr)


def chain_rates(kin: PlatformKinematics, dqe) -> np.ndarray:
    """``dtheta`` (n, 2) = ``H_i dqe``."""
    return kin.H @ np.asarray(dqe, dtype=float)


def h_dot(params, kin: PlatformKinematics, dqe) -> np.ndarray:
    """``dH_i/dt`` (n, 2, 3) along ``dqe`` (3,)."""
    dth = chain_rates(kin, dqe)
    out = np.empty_like(kin.H)
    for i, c in enumerate(params.chains):
        Kd = np.zeros((2, 3))
        Kd[:, 2] = -kin.Rc[i] * dqe[2]
        Jd = chain_jacobian_dot(c, kin.theta[i], dth[i])
        out[i] = kin.Jinv[i] @ (Kd - Jd @ kin.H[i])
    return out


def jacobian_rate(params, kin: PlatformKinematics, dqe) -> np.ndarray:
    """``S' dqe`` (n,): the first rows of ``dH_i/dt dqe``."""
    return (h_dot(params, kin, dqe) @ np.asarray(dqe, dtype=float))[:, 0]


def scaled_singular_values(S: np.ndarray, length: float) -> np.ndarray:
    """Singular values of ``S diag(1, 1, 1/length)`` (descending)."""
    return np.linalg.svd(S * np.array([1.0, 1.0, 1.0 / length]), compute_uv=False)


def residual(params, qe, qa) -> np.ndarray:
    """``qa - IK(qe)`` (n,), the RRR chains' entries wrapped to (-pi, pi]."""
    r = np.asarray(qa, dtype=float) - inverse_kinematics(params, qe)[0]
    for i, c in enumerate(params.chains):
        if c.kind == "RRR":
            r[i] = _wrap(r[i])
    return r


def forward_kinematics(params, qa, guess, tol: float = 1e-14, max_iter: int = 50):
    """Gauss-Newton on ``|qa - IK(qe)|^2`` from ``guess`` (3,), staying on every chain's
    branch (the IK's working modes), with step halving when an iterate leaves a chain's
    reach or stroke. Returns ``(qe, residual, iterations, status)``: status 0 converged,
    1 no assembled pose along the step, 2 no convergence in ``max_iter``."""
    x = np.array(guess, dtype=float)
    qa = np.asarray(qa, dtype=float)
    rrr = np.array([c.kind == "RRR" for c in params.chains])

    def at(pose):
        kin = kinematics(params, pose)
        r = qa - kin.qa
        r[rrr] = np.arctan2(np.sin(r[rrr]), np.cos(r[rrr]))
        return kin.S, r

    try:
        S, r = at(x)
    except PlatformReachError:
        return x, np.full(params.n, np.nan), 0, 1
    step_norm = math.inf
    for it in range(1, max_iter + 1):
        dx = np.linalg.solve(S.T @ S, S.T @ r)
        lam = 1.0
        for _ in range(40):
            try:
                S_new, r_new = at(x + lam * dx)
                break
            except PlatformReachError:
                lam *= 0.5
        else:
            return x, r, it, 1
        x = x + lam * dx
        S, r = S_new, r_new
        step_norm = float(np.max(np.abs(lam * dx)))
        if step_norm <= tol * max(1.0, float(np.max(np.abs(x)))):
            return x, r, it, 0
    if step_norm < 1e-10:  # stagnated at rounding level: converged as far as floats go
        return x, r, max_iter, 0
    return x, r, max_iter, 2
