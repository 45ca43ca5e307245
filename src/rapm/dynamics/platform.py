"""Task-space dynamics of a platform machine by projection of the cut open chains
(pure NumPy functions).

Cut at the attachments ``C_i``, chain ``i`` is an open chain with coordinates
``theta_i`` (:mod:`rapm.kinematics.platform`) and dynamics

    M_i theta_i'' + C_i theta_i' + g_i(theta_i) = [tau_i - f_i, 0],

``C_i`` from the Christoffel symbols of ``M_i`` (:func:`christoffel`), ``g_i = dV_i /
dtheta_i``. The platform (mass ``m``, inertia ``I`` about its COM, COM ``c`` in its
frame) has, with ``r = R(phi) c``,

    M_p = [[m I_2, m E r], [m (E r)^T, I + m |c|^2]],   dM_p/dphi: the E r entries -> -r,

and ``C_p`` from its Christoffel symbols, ``g_p = -m [g, g^T E r]``. The closure
``theta_i' = H_i qe'`` (the kinematics module) and virtual work give

    Me qe'' + Ce qe' + g(qe) + S^T f_a = S^T tau,
    Me = M_p + sum_i H_i^T M_i H_i,
    Ce = C_p + sum_i H_i^T (M_i H_i' + C_i H_i),
    g  = g_p + sum_i H_i^T g_i,

and ``Me' - 2 Ce = (M_p' - 2 C_p) + sum_i [H_i'^T M_i H_i - H_i^T M_i H_i' + H_i^T (M_i'
- 2 C_i) H_i]`` is skew-symmetric because every ``M' - 2C`` of a Christoffel ``C`` is.

Open-chain inertia per kind (``u, n`` as in the kinematics module):

* RRR ``theta = (t, psi)``: ``M = [[J1, h cos(psi - t)], [h cos(psi - t), J2]]`` with the
  point machine's ``J1 = I1 + m1 c1^2 + Jr + m2 l1^2``, ``J2 = I2 + m2 c2^2``,
  ``h = m2 l1 c2``; ``V = -g . (m1 c1 + m2 l1) u(t) - g . m2 c2 u(psi)`` (+ const);
* PRR ``theta = (s, psi)``: ``M = [[m_s + m_l, m_l c sin(alpha - psi)], [., I_l + m_l
  c^2]]``; ``V = -(m_s + m_l) s g . u(alpha) - m_l c g . u(psi)``;
* RPR ``theta = (rho, beta)``: ``M = diag(m_r, I_c + m_c c_c^2 + I_r + m_r (rho -
  c_r)^2)``; ``V = -(m_c c_c + m_r (rho - c_r)) g . u(beta)``.
"""

from __future__ import annotations

import math

import numpy as np

from ..kinematics import platform as _kin
from ..model.layout import FC, FS, FV, NCOL, VS

E = _kin.E


def christoffel(dM: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
    """The Coriolis matrix ``C`` (k, k) of the Christoffel symbols of the first kind:
    ``C_ij = 1/2 sum_l (dM_ij/dq_l + dM_il/dq_j - dM_jl/dq_i) dq_l``, from ``dM[i, j, l] =
    dM_ij / dq_l`` (k, k, k) and the rates ``dtheta`` (k,)."""
    return 0.5 * (
        np.einsum("ijl,l->ij", dM, dtheta)
        + np.einsum("ilj,l->ij", dM, dtheta)
        - np.einsum("jli,l->ij", dM, dtheta)
    )


def _u(a):
    return np.array([math.cos(a), math.sin(a)])


def _n(a):
    return np.array([-math.sin(a), math.cos(a)])


def chain_inertia(c, theta) -> tuple[np.ndarray, np.ndarray]:
    """``(M (2, 2), dM (2, 2, 2))`` of chain ``c`` at ``theta``; ``dM[:, :, k] =
    dM/dtheta_k``."""
    a, b = theta
    dM = np.zeros((2, 2, 2))
    if c.kind == "RRR":
        J1 = (
            c.active_inertia
            + c.active_mass * c.active_com**2
            + c.rotor_inertia
            + c.passive_mass * c.active_length**2
        )
        J2 = c.passive_inertia + c.passive_mass * c.passive_com**2
        h = c.passive_mass * c.active_length * c.passive_com
        m01 = h * math.cos(b - a)
        M = np.array([[J1, m01], [m01, J2]])
        s = h * math.sin(b - a)
        dM[0, 1, 0] = dM[1, 0, 0] = s
        dM[0, 1, 1] = dM[1, 0, 1] = -s
        return M, dM
    if c.kind == "PRR":
        hl = c.passive_mass * c.passive_com
        m01 = hl * math.sin(c.axis_angle - b)
        M = np.array(
            [
                [c.slider_mass + c.passive_mass, m01],
                [m01, c.passive_inertia + c.passive_mass * c.passive_com**2],
            ]
        )
        dM[0, 1, 1] = dM[1, 0, 1] = -hl * math.cos(c.axis_angle - b)
        return M, dM
    lever = a - c.rod_com
    J = c.cylinder_inertia + c.cylinder_mass * c.cylinder_com**2 + c.rod_inertia
    M = np.array([[c.rod_mass, 0.0], [0.0, J + c.rod_mass * lever * lever]])
    dM[1, 1, 0] = 2.0 * c.rod_mass * lever
    return M, dM


def chain_potential(c, theta, g) -> float:
    """Gravitational potential energy [J] of chain ``c`` (base point's level = 0)."""
    a, b = theta
    g = np.asarray(g, dtype=float)
    if c.kind == "RRR":
        k1 = c.active_mass * c.active_com + c.passive_mass * c.active_length
        return float(-k1 * g @ _u(a) - c.passive_mass * c.passive_com * g @ _u(b))
    if c.kind == "PRR":
        ms = c.slider_mass + c.passive_mass
        return float(-ms * a * g @ _u(c.axis_angle) - c.passive_mass * c.passive_com * g @ _u(b))
    k = c.cylinder_mass * c.cylinder_com + c.rod_mass * (a - c.rod_com)
    return float(-k * g @ _u(b))


def chain_gravity(c, theta, g) -> np.ndarray:
    """``g_i = dV/dtheta`` (2,) of chain ``c``."""
    a, b = theta
    g = np.asarray(g, dtype=float)
    if c.kind == "RRR":
        k1 = c.active_mass * c.active_com + c.passive_mass * c.active_length
        return np.array([-k1 * g @ _n(a), -c.passive_mass * c.passive_com * g @ _n(b)])
    if c.kind == "PRR":
        ms = c.slider_mass + c.passive_mass
        return np.array([-ms * g @ _u(c.axis_angle), -c.passive_mass * c.passive_com * g @ _n(b)])
    k = c.cylinder_mass * c.cylinder_com + c.rod_mass * (a - c.rod_com)
    return np.array([-c.rod_mass * g @ _u(b), -k * g @ _n(b)])


def chain_bodies(c, theta) -> list[tuple[float, float, np.ndarray, float]]:
    """The chain's rigid bodies at ``theta`` as ``(mass, inertia about the COM, COM (2,),
    angle)``: the data of an independent kinetic-energy sum (and of the MJCF export)."""
    a, b = theta
    A = np.asarray(c.base, dtype=float)
    if c.kind == "RRR":
        B = A + c.active_length * _u(a)
        return [
            (c.active_mass, c.active_inertia, A + c.active_com * _u(a), a),
            (0.0, c.rotor_inertia, A, a),
            (c.passive_mass, c.passive_inertia, B + c.passive_com * _u(b), b),
        ]
    if c.kind == "PRR":
        B = A + a * _u(c.axis_angle)
        return [
            (c.slider_mass, 0.0, B, c.axis_angle),
            (c.passive_mass, c.passive_inertia, B + c.passive_com * _u(b), b),
        ]
    return [
        (c.cylinder_mass, c.cylinder_inertia, A + c.cylinder_com * _u(b), b),
        (c.rod_mass, c.rod_inertia, A + (a - c.rod_com) * _u(b), b),
    ]


def platform_inertia(p, phi: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(M_p (3, 3), dM_p (3, 3, 3), r = R(phi) c)`` of the platform record ``p``."""
    r = _kin.rotation(phi) @ np.asarray(p.com)
    Er = E @ r
    M = np.zeros((3, 3))
    M[0, 0] = M[1, 1] = p.mass
    M[:2, 2] = M[2, :2] = p.mass * Er
    M[2, 2] = p.inertia + p.mass * float(np.dot(p.com, p.com))
    dM = np.zeros((3, 3, 3))
    dM[:2, 2, 2] = dM[2, :2, 2] = -p.mass * r
    return M, dM, r


def task_terms(params, qe, kin, dqe):
    """``(Me (3, 3), Ce (3, 3), g (3,))`` at the pose ``qe`` (3,) with its kinematics
    ``kin`` (:func:`rapm.kinematics.platform.kinematics`) and the velocity ``dqe`` (3,)."""
    dqe = np.asarray(dqe, dtype=float)
    Mp, dMp, r = platform_inertia(params.platform, float(qe[2]))
    Me = Mp.copy()
    Ce = christoffel(dMp, dqe)
    grav = np.asarray(params.gravity, dtype=float)
    g = -params.platform.mass * np.array([grav[0], grav[1], grav @ (E @ r)])
    Hd = _kin.h_dot(params, kin, dqe)
    dth = _kin.chain_rates(kin, dqe)
    for i, c in enumerate(params.chains):
        H = kin.H[i]
        M, dM = chain_inertia(c, kin.theta[i])
        C = christoffel(dM, dth[i])
        Me += H.T @ M @ H
        Ce += H.T @ (M @ Hd[i] + C @ H)
        g += H.T @ chain_gravity(c, kin.theta[i], grav)
    return Me, Ce, g


def potential_energy(params, qe, kin) -> float:
    """Total gravitational potential energy [J] at the pose ``qe``."""
    grav = np.asarray(params.gravity, dtype=float)
    p = params.platform
    r = _kin.rotation(qe[2]) @ np.asarray(p.com)
    V = float(-p.mass * grav @ (np.asarray(qe[:2]) + r))
    for i, c in enumerate(params.chains):
        V += chain_potential(c, kin.theta[i], grav)
    return V


def friction_table(params) -> np.ndarray:
    """The friction columns (``FC, FV, FS, VS``) of the point layout (n, NCOL), for
    :func:`rapm.dynamics.friction.friction` on the actuated coordinates."""
    P = np.zeros((params.n, NCOL))
    for i, c in enumerate(params.chains):
        P[i, FC] = c.coulomb_friction
        P[i, FV] = c.viscous_friction
        P[i, FS] = c.static_friction
        P[i, VS] = c.stribeck_velocity
    P.setflags(write=False)
    return P
