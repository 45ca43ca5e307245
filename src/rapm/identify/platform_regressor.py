"""The regressor of a platform machine's task-space balance, linear in its inertial
parameters and in each chain's friction (pure NumPy functions on arrays).

The model (:mod:`rapm.dynamics.platform`, docs/model.md) is, for the pose
``qe = [px, py, phi]`` (m, m, rad),

    Me qe'' + Ce qe' + g(qe) + S^T f_a = S^T tau,                      (3 equations)

``Me = M_p + sum_i H_i^T M_i H_i``, ``Ce qe' = C_p qe' + sum_i H_i^T (M_i H_i' + C_i
H_i) qe'``, ``g = g_p + sum_i H_i^T g_i`` with the cut open chains ``theta_i' = H_i qe'``.
With ``theta_i'' = H_i qe'' + H_i' qe'`` chain ``i`` contributes ``H_i^T (M_i
theta_i'' + C_i theta_i' + g_i)``, and every open-chain term is linear in a few
constants, so

    Yi(qe, qe', qe'') pi = Me qe'' + Ce qe' + g(qe),
    Yf(qe, qe') theta_f  = S^T f_a,      theta_f = [F_c1..F_cn, F_v1..F_vn].

``Yf`` has the columns ``S_i^T sgn(qa_i')`` and ``S_i^T qa_i'`` (N m or N per chain: RRR
chains' friction in N m and N m s/rad, PRR and RPR chains' on the slider or leg in N
and N s/m), the point machine's convention (:mod:`.regressor`).

The inertial constants ``pi`` (:func:`inertial_names`, :func:`inertial_vector`):

* platform (mass ``m``, COM ``c`` in its frame, inertia ``I`` about the COM):
  ``m``, the first moments ``m c_x, m c_y`` (platform frame) and ``I_O = I + m |c|^2``
  about the frame's origin. With ``a = [px'', py'']``, ``g`` the gravity vector and
  ``rho_k = R(phi) e_k`` the platform's own axes in the world, the platform's force is
  ``m [a - g; 0] + sum_k (m c_k) [E rho_k phi'' - rho_k phi'^2; (E rho_k) . (a - g)]
  + I_O [0; 0; phi'']`` (from ``M_p``, its Christoffel ``C_p qe' = [-m R c phi'^2; 0]``
  and ``g_p = -m [g; g . E R c]``);
* RRR chain ``theta = (t, psi)``: the point machine's ``J1, J2, h``
  (:mod:`rapm.dynamics.open_chain`), ``M = J1 e_1 e_1^T + J2 e_2 e_2^T + h cos(psi - t)
  (e_1 e_2^T + e_2 e_1^T)``; with gravity also ``k1 = m1 c1 + m2 l1`` and ``k2 = m2 c2``
  (``g_i = -[k1 g . n(t), k2 g . n(psi)]``);
* PRR chain ``theta = (s, psi)``: ``ms = m_slider + m_link`` (the mass that translates
  with the slider), ``hl = m_link c`` and ``J2 = I_link + m_link c^2``: ``M = [[ms, hl
  sin(alpha - psi)], [., J2]]``, ``g_i = -[ms g . u(alpha), hl g . n(psi)]``;
* RPR chain ``theta = (rho, beta)``: ``mr`` (rod), ``hr = mr c_r`` (``c_r`` from ``C``
  back along the leg) and ``J0 = I_c + m_c c_c^2 + I_r + mr c_r^2``: ``M = diag(mr, J0
  + mr rho^2 - 2 hr rho)``; with gravity also ``kc = m_c c_c`` (``g_i = -[mr g . u(beta),
  (kc + mr rho - hr) g . n(beta)]``).

Each column is the model's own expression with one constant set to 1 and the others
to 0: ``Mb theta'' + C(Mb) theta' + gb`` (``C(Mb)`` the Christoffel matrix of the
basis matrix ``Mb``), projected by ``H_i^T``. The gravity constants appear only when
the machine has ``gravity`` (without it their columns are zero).
"""

from __future__ import annotations

import math

import numpy as np

from ..kinematics import platform as _kin

E = np.array([[0.0, -1.0], [1.0, 0.0]])

#: The inertial constants of one chain, per kind: (always, with gravity only).
CHAIN_CONSTANTS = {
    "RRR": (("J1", "J2", "h"), ("k1", "k2")),
    "PRR": (("ms", "hl", "J2"), ()),
    "RPR": (("mr", "hr", "J0"), ("kc",)),
}
#: The platform's constants.
PLATFORM_CONSTANTS = ("mp", "mpcx", "mpcy", "Ip")
#: Units of every constant, for the reports.
UNITS = {
    "mp": "kg",
    "mpcx": "kg m",
    "mpcy": "kg m",
    "Ip": "kg m^2",
    "J1": "kg m^2",
    "J2": "kg m^2",
    "h": "kg m^2",
    "k1": "kg m",
    "k2": "kg m",
    "ms": "kg",
    "hl": "kg m",
    "mr": "kg",
    "hr": "kg m",
    "J0": "kg m^2",
    "kc": "kg m",
}


def has_gravity(params) -> bool:
    """Whether the machine's file sets a gravity in the plane."""
    return bool(np.any(np.asarray(params.gravity, dtype=float) != 0.0))


def chain_constant_names(c, gravity: bool) -> tuple[str, ...]:
    """The constants of chain record ``c`` in regressor order."""
    always, grav = CHAIN_CONSTANTS[c.kind]
    return always + (grav if gravity else ())


def inertial_names(params) -> list[str]:
    """Names of ``pi`` in regressor order: the platform's, then ``{name}_{i}`` per
    chain (1-based)."""
    g = has_gravity(params)
    out = list(PLATFORM_CONSTANTS)
    for i, c in enumerate(params.chains):
        out += [f"{k}_{i + 1}" for k in chain_constant_names(c, g)]
    return out


def friction_names(n: int) -> list[str]:
    """Names of the friction unknowns, in regressor order (as the point machine's)."""
    return [f"coulomb{i + 1}" for i in range(n)] + [f"viscous{i + 1}" for i in range(n)]


def chain_constants(c, gravity: bool) -> list[float]:
    """The values of chain ``c``'s constants (:func:`chain_constant_names`)."""
    if c.kind == "RRR":
        J1 = (
            c.active_inertia
            + c.active_mass * c.active_com**2
            + c.rotor_inertia
            + c.passive_mass * c.active_length**2
        )
        J2 = c.passive_inertia + c.passive_mass * c.passive_com**2
        h = c.passive_mass * c.active_length * c.passive_com
        out = [J1, J2, h]
        if gravity:
            out += [c.active_mass * c.active_com + c.passive_mass * c.active_length]
            out += [c.passive_mass * c.passive_com]
        return out
    if c.kind == "PRR":
        return [
            c.slider_mass + c.passive_mass,
            c.passive_mass * c.passive_com,
            c.passive_inertia + c.passive_mass * c.passive_com**2,
        ]
    J0 = (
        c.cylinder_inertia
        + c.cylinder_mass * c.cylinder_com**2
        + c.rod_inertia
        + c.rod_mass * c.rod_com**2
    )
    out = [c.rod_mass, c.rod_mass * c.rod_com, J0]
    if gravity:
        out += [c.cylinder_mass * c.cylinder_com]
    return out


def inertial_vector(params) -> np.ndarray:
    """``pi`` of a :class:`~rapm.model.platform.PlatformMechanismParameters`."""
    p = params.platform
    cx, cy = p.com
    out = [p.mass, p.mass * cx, p.mass * cy, p.inertia + p.mass * (cx * cx + cy * cy)]
    g = has_gravity(params)
    for c in params.chains:
        out += chain_constants(c, g)
    return np.array(out, dtype=float)


def _christoffel_vector(dM: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``C(M) w`` for ``dM[i, j, l] = dM_ij/dq_l`` and the rates ``w``: the Coriolis and
    centrifugal vector ``sum_jl (dM_ij/dq_l - 1/2 dM_jl/dq_i) w_j w_l``."""
    return np.einsum("ijl,j,l->i", dM, w, w) - 0.5 * np.einsum("jli,j,l->i", dM, w, w)


def _u(a: float) -> np.ndarray:
    return np.array([math.cos(a), math.sin(a)])


def _n(a: float) -> np.ndarray:
    return np.array([-math.sin(a), math.cos(a)])


def chain_columns(c, theta, dth, ddth, grav: np.ndarray, gravity: bool) -> np.ndarray:
    """``(2, p_i)``: open-chain efforts ``Mb theta'' + C(Mb) theta' + gb`` of each of
    chain ``c``'s constants at ``theta, theta', theta''`` (2,) each."""
    a, b = float(theta[0]), float(theta[1])
    cols = []

    def col(Mb, dMb, gb):
        cols.append(Mb @ ddth + _christoffel_vector(dMb, dth) + gb)

    z2 = np.zeros(2)
    zM = np.zeros((2, 2, 2))
    e11 = np.array([[1.0, 0.0], [0.0, 0.0]])
    e22 = np.array([[0.0, 0.0], [0.0, 1.0]])
    off = np.array([[0.0, 1.0], [1.0, 0.0]])
    if c.kind == "RRR":
        col(e11, zM, z2)
        col(e22, zM, z2)
        dM = np.zeros((2, 2, 2))
        s = math.sin(b - a)
        dM[0, 1, 0] = dM[1, 0, 0] = s
        dM[0, 1, 1] = dM[1, 0, 1] = -s
        col(math.cos(b - a) * off, dM, z2)
        if gravity:
            col(np.zeros((2, 2)), zM, np.array([-grav @ _n(a), 0.0]))
            col(np.zeros((2, 2)), zM, np.array([0.0, -grav @ _n(b)]))
    elif c.kind == "PRR":
        al = c.axis_angle
        col(e11, zM, np.array([-grav @ _u(al), 0.0]))
        dM = np.zeros((2, 2, 2))
        dM[0, 1, 1] = dM[1, 0, 1] = -math.cos(al - b)
        col(math.sin(al - b) * off, dM, np.array([0.0, -grav @ _n(b)]))
        col(e22, zM, z2)
    else:  # RPR
        dM = np.zeros((2, 2, 2))
        dM[1, 1, 0] = 2.0 * a
        col(np.diag([1.0, a * a]), dM, np.array([-grav @ _u(b), -a * (grav @ _n(b))]))
        dM = np.zeros((2, 2, 2))
        dM[1, 1, 0] = -2.0
        col(np.diag([0.0, -2.0 * a]), dM, np.array([0.0, grav @ _n(b)]))
        col(e22, zM, z2)
        if gravity:
            col(np.zeros((2, 2)), zM, np.array([0.0, -grav @ _n(b)]))
    return np.column_stack(cols)


def platform_columns(qe, dqe, ddqe, grav: np.ndarray) -> np.ndarray:
    """``(3, 4)``: the platform's efforts per constant ``mp, mp c_x, mp c_y, I_O``."""
    phi = float(qe[2])
    w, dw = float(dqe[2]), float(ddqe[2])
    acc = np.asarray(ddqe[:2], dtype=float) - grav
    R = _kin.rotation(phi)
    Y = np.zeros((3, 4))
    Y[:2, 0] = acc
    for k in range(2):
        rho = R[:, k]
        Erho = E @ rho
        Y[:2, 1 + k] = Erho * dw - rho * w * w
        Y[2, 1 + k] = Erho @ acc
    Y[2, 3] = dw
    return Y


def regressor_rows(params, qe, dqe, ddqe):
    """Regressors of every sample of a platform motion.

    ``params`` a :class:`~rapm.model.platform.PlatformMechanismParameters`; ``qe, dqe,
    ddqe`` (N, 3) [m, m, rad and their rates]. Returns ``(Yi, Yf, S, dqa, bad)``:
    ``Yi`` (N, 3, p) with ``Yi @ pi = Me ddqe + Ce dqe + g`` [N, N, N m]; ``Yf`` (N, 3,
    2n) with ``Yf @ theta_f = S^T f_a`` for Coulomb + viscous friction; ``S`` (N, n, 3);
    ``dqa`` (N, n) [rad/s or m/s]; ``bad`` the first sample at which some chain does not
    reach the pose (-1 if none; the rows from there on are zero).
    """
    qe, dqe, ddqe = (np.asarray(a, dtype=float) for a in (qe, dqe, ddqe))
    N = qe.shape[0]
    n = params.n
    gravity = has_gravity(params)
    grav = np.asarray(params.gravity, dtype=float)
    p = len(inertial_names(params))
    Yi = np.zeros((N, 3, p))
    Yf = np.zeros((N, 3, 2 * n))
    S = np.zeros((N, n, 3))
    dqa = np.zeros((N, n))
    for k in range(N):
        try:
            kin = _kin.kinematics(params, qe[k])
        except _kin.PlatformReachError:
            return Yi, Yf, S, dqa, k
        Hd = _kin.h_dot(params, kin, dqe[k])
        Yi[k, :, :4] = platform_columns(qe[k], dqe[k], ddqe[k], grav)
        j = 4
        for i, c in enumerate(params.chains):
            H = kin.H[i]
            dth = H @ dqe[k]
            ddth = H @ ddqe[k] + Hd[i] @ dqe[k]
            cols = chain_columns(c, kin.theta[i], dth, ddth, grav, gravity)
            Yi[k, :, j : j + cols.shape[1]] = H.T @ cols
            j += cols.shape[1]
        S[k] = kin.S
        v = kin.S @ dqe[k]
        dqa[k] = v
        Yf[k, :, :n] = kin.S.T * np.sign(v)
        Yf[k, :, n:] = kin.S.T * v
    return Yi, Yf, S, dqa, -1
