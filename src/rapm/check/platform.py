"""The physics identities on a :class:`~rapm.mechanism.PlatformMechanism` (called by
:func:`rapm.check.check_mechanism`).

The same identities as the point machine's, on 3-vectors, each independent of the
numbers it checks: the IK/FK round trip and the normal equations of the
least-squares FK from perturbed encoders, ``S`` and ``S' dqe`` by finite differences,
``Me`` symmetric positive definite, ``Me' - 2 Ce`` skew (``Me'`` by finite
differences), the Coriolis vector against the Lagrange equations
(``Ce dqe = Me' dqe - 1/2 d(dqe^T Me dqe)/dqe``, finite differences of ``Me``), ``Me``
against an independent kinetic-energy sum body by body (each body's velocity from
finite differences of its position through the IK), the gravity force against finite
differences of the potential energy, the work-energy balance with torques and friction
(``d(T + V)/dt = (tau - f_a)^T dqa``), the forward/inverse dynamics round trip, the
torque distribution, a null-space preload that moves nothing, and ``T + V`` conserved
in free motion (integrated by SciPy's DOP853 at tight tolerances).
"""

from __future__ import annotations

import numpy as np

from ..errors import MechanismCheckError, RapmError
from ..mechanism.kernels import platform as _dyn
from .report import CheckReport, _fail

IDENTITIES = (
    "ik_fk_roundtrip",
    "fk_lsq_normal_equations",
    "jacobian_fd",
    "jacobian_rate_fd",
    "mass_spd",
    "skew_symmetry",
    "coriolis_lagrange",
    "body_inertia",
    "gravity_fd",
    "energy_balance",
    "dynamics_roundtrip",
    "distribution",
    "preload_no_motion",
    "energy_conservation",
)

TOLERANCES = {
    "ik_fk_roundtrip": 1e-10,  # m and rad
    "fk_lsq_normal_equations": 1e-9,  # |S^T r| / |r|
    "jacobian_fd": 1e-6,  # relative (central differences, h = 1e-6)
    "jacobian_rate_fd": 1e-6,  # relative
    "mass_spd": 1e-12,  # relative asymmetry; eigenvalues must be > 0
    "skew_symmetry": 1e-6,  # relative
    "coriolis_lagrange": 1e-6,  # relative
    "body_inertia": 1e-6,  # relative
    "gravity_fd": 1e-6,  # relative
    "energy_balance": 1e-6,  # relative
    "dynamics_roundtrip": 1e-10,  # relative
    "distribution": 1e-10,  # relative
    "preload_no_motion": 1e-10,  # relative
    "energy_conservation": 1e-8,  # relative drift of T + V over the run
}


def _span(c) -> float:
    if c.kind == "RRR":
        return 0.5 * (c.active_length + c.passive_length)
    return 0.5 * (c.stroke[1] - c.stroke[0])


def sample_poses(
    m,
    count: int,
    rng: np.random.Generator,
    min_transmission: float = 0.3,
    max_condition: float = 10.0,
    max_rotation: float = 0.6,
) -> np.ndarray:
    """``count`` poses (count, 3) drawn uniformly around ``home`` (position within half a
    chain's span, angle within ``max_rotation`` rad) inside the well-conditioned
    workspace: transmission >= ``min_transmission`` and the scale-aware condition
    number <= ``max_condition`` (rejection sampling, seeded by ``rng``)."""
    r = float(min(_span(c) for c in m.params.chains))
    lo = np.array([-r, -r, -max_rotation])
    out = []
    for _ in range(200 * count):
        p = m.home + rng.uniform(lo, -lo)
        if m.in_workspace(p, min_transmission, max_condition):
            out.append(p)
            if len(out) == count:
                return np.array(out)
    raise MechanismCheckError(
        "sampling", f"found only {len(out)} of {count} well-conditioned poses"
    )


def body_inertia(m, qe, h: float = 1e-6) -> np.ndarray:
    """``Me`` (3, 3) as ``sum_b m_b J_b^T J_b + I_b j_b^T j_b`` over every rigid body
    (platform and chain links), with each body's COM Jacobian ``J_b`` and angular
    Jacobian ``j_b`` by central differences of its position and angle through the IK:
    independent of the projection in :mod:`rapm.dynamics.platform`."""
    p = m.params.platform

    def bodies(x):
        theta = m.chain_coordinates(x)
        c, s = np.cos(x[2]), np.sin(x[2])
        com = x[:2] + np.array([c * p.com[0] - s * p.com[1], s * p.com[0] + c * p.com[1]])
        out = [(p.mass, p.inertia, com, x[2])]
        for i, ch in enumerate(m.params.chains):
            out += _dyn.chain_bodies(ch, theta[i])
        return out

    Me = np.zeros((3, 3))
    plus = [bodies(qe + h * d) for d in np.eye(3)]
    minus = [bodies(qe - h * d) for d in np.eye(3)]
    for b, (mass, inertia, _, _) in enumerate(bodies(qe)):
        Jp = np.column_stack([(plus[k][b][2] - minus[k][b][2]) / (2 * h) for k in range(3)])
        da = [plus[k][b][3] - minus[k][b][3] for k in range(3)]
        ja = np.array([np.arctan2(np.sin(a), np.cos(a)) / (2 * h) for a in da])
        Me += mass * Jp.T @ Jp + inertia * np.outer(ja, ja)
    return Me


def _rel(a, b, floor: float = 1e-12) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), floor))


def _free_motion(m, x0, duration):
    from scipy.integrate import solve_ivp

    def rhs(_, x):
        return np.concatenate([x[3:], m.forward_dynamics(x[:3], x[3:], np.zeros(m.n), False)])

    sol = solve_ivp(rhs, (0.0, duration), x0, method="DOP853", rtol=1e-12, atol=1e-14)
    if not sol.success:
        raise RapmError(sol.message)
    return sol.y[:, -1]


def check_platform(m, samples: int = 8, seed: int = 0, energy_duration: float = 1.0):
    """The identities of the module docstring on ``m``; raises
    :class:`MechanismCheckError` naming the first that fails, else returns a
    :class:`~rapm.check.CheckReport` of the largest errors seen."""
    rng = np.random.default_rng(seed)
    pts = sample_poses(m, samples, rng)
    tol = TOLERANCES
    err = dict.fromkeys(IDENTITIES, 0.0)
    n = m.n
    h = 1e-6

    def record(name, e, qe):
        err[name] = max(err[name], e)
        if e > tol[name]:
            _fail(name, e, tol[name], qe)

    for qe in pts:
        dqe = rng.normal(0.0, 0.2, 3) * np.array([1.0, 1.0, 3.0])
        ddqe = rng.normal(0.0, 2.0, 3) * np.array([1.0, 1.0, 3.0])
        # kinematics
        qa = m.inverse_kinematics(qe)
        guess = qe + rng.normal(0.0, 1e-3, 3)
        record("ik_fk_roundtrip", float(np.max(np.abs(m.forward_kinematics(qa, guess) - qe))), qe)
        S = m.jacobian(qe)
        if n > 3:  # inconsistent encoders: the residual is orthogonal to S's columns
            noisy = qa + rng.normal(0.0, 1e-4, n)
            sol = m.forward_kinematics_lsq(noisy, qe)
            r = sol.inconsistency
            Sx = m.jacobian(sol.qe)
            e = float(np.max(np.abs(Sx.T @ r)) / (np.max(np.abs(Sx)) * np.max(np.abs(r))))
            record("fk_lsq_normal_equations", e, qe)
        S_fd = np.column_stack(
            [_ik_difference(m, qe + h * d, qe - h * d) / (2 * h) for d in np.eye(3)]
        )
        record("jacobian_fd", _rel(S, S_fd), qe)
        Sd = m.jacobian_rate(qe, dqe)
        Sd_fd = (m.jacobian(qe + h * dqe) - m.jacobian(qe - h * dqe)) @ dqe / (2 * h)
        record("jacobian_rate_fd", _rel(Sd, Sd_fd), qe)
        # inertia
        Me, Ce = m.task_dynamics(qe, dqe)
        e = float(np.max(np.abs(Me - Me.T)) / np.max(np.abs(Me)))
        if np.min(np.linalg.eigvalsh(0.5 * (Me + Me.T))) <= 0:
            e = np.inf
        record("mass_spd", e, qe)
        Md = (m.task_dynamics(qe + h * dqe, dqe)[0] - m.task_dynamics(qe - h * dqe, dqe)[0]) / (
            2 * h
        )
        N = Md - 2 * Ce
        record("skew_symmetry", float(np.max(np.abs(N + N.T)) / max(np.max(np.abs(Ce)), 1e-12)), qe)
        grad = np.array(
            [
                dqe @ m.task_dynamics(qe + h * d, dqe)[0] @ dqe
                - dqe @ m.task_dynamics(qe - h * d, dqe)[0] @ dqe
                for d in np.eye(3)
            ]
        ) / (2 * h)
        record("coriolis_lagrange", _rel(Ce @ dqe, Md @ dqe - 0.5 * grad), qe)
        record("body_inertia", _rel(Me, body_inertia(m, qe)), qe)
        g = m.task_gravity(qe)
        g_fd = np.array(
            [
                (m.potential_energy(qe + h * d) - m.potential_energy(qe - h * d)) / (2 * h)
                for d in np.eye(3)
            ]
        )
        scale = max(np.max(np.abs(g_fd)), m.params.platform.mass * 1e-3)
        record("gravity_fd", float(np.max(np.abs(g - g_fd)) / scale), qe)
        # work-energy: d(T + V)/dt = dqe^T Me ddqe + 1/2 dqe^T Me' dqe + g^T dqe
        tau = rng.normal(0.0, 1.0, n)
        acc = m.forward_dynamics(qe, dqe, tau, friction=True)
        dE = dqe @ Me @ acc + 0.5 * dqe @ Md @ dqe + g @ dqe
        dqa = S @ dqe
        p_in = (tau - m.friction(dqa)) @ dqa
        e = float(abs(dE - p_in) / max(abs(p_in), np.abs(tau) @ np.abs(dqa), 1e-12))
        record("energy_balance", e, qe)
        # inverse / forward dynamics
        tau = m.inverse_dynamics(qe, dqe, ddqe, friction=True)
        back = m.forward_dynamics(qe, dqe, tau, friction=True)
        record("dynamics_roundtrip", _rel(back, ddqe), qe)
        # distribution
        tau_e = rng.normal(0.0, 5.0, 3)
        w = rng.uniform(0.5, 2.0, n)
        e2 = np.max(np.abs(S.T @ m.distribute(S, tau_e) - tau_e))
        e3 = np.max(np.abs(S.T @ m.distribute(S, tau_e, weights=w) - tau_e))
        record("distribution", float(max(e2, e3) / np.max(np.abs(tau_e))), qe)
        # a preload in the null space of S^T moves nothing (and is zero for n = 3)
        tau0 = m.inverse_dynamics(qe, dqe, ddqe)
        tau1 = m.inverse_dynamics(qe, dqe, ddqe, preload=rng.normal(0.0, 10.0, n))
        acc0 = m.forward_dynamics(qe, dqe, tau0)
        acc1 = m.forward_dynamics(qe, dqe, tau1)
        record("preload_no_motion", _rel(acc1, acc0), qe)

    # free motion conserves T + V (no torque, no friction)
    qe0 = pts[0]
    for duration in (energy_duration, 0.3 * energy_duration, 0.1 * energy_duration):
        dqe0 = 0.05 * np.array([np.cos(1.0), np.sin(1.0), 2.0])
        x0 = np.concatenate([qe0, dqe0])
        try:
            x1 = _free_motion(m, x0, duration)
        except RapmError:
            continue
        if m.in_workspace(x1[:3], 0.1, 50.0):
            break
    else:
        raise MechanismCheckError("energy_conservation", "free motion left the workspace")
    T0, V0 = m.kinetic_energy(x0[:3], x0[3:]), m.potential_energy(x0[:3])
    T1, V1 = m.kinetic_energy(x1[:3], x1[3:]), m.potential_energy(x1[:3])
    # relative to the energy in play: the initial kinetic energy plus what gravity exchanged
    record("energy_conservation", abs((T1 + V1) - (T0 + V0)) / (T0 + abs(V1 - V0)), qe0)
    return CheckReport(m.name, samples, err, dict(tol))


def _ik_difference(m, a, b) -> np.ndarray:
    """``IK(a) - IK(b)`` (n,), RRR angle differences wrapped."""
    d = m.inverse_kinematics(a) - m.inverse_kinematics(b)
    for i, c in enumerate(m.params.chains):
        if c.kind == "RRR":
            d[i] = np.arctan2(np.sin(d[i]), np.cos(d[i]))
    return d
