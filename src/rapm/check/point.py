"""The point machine's identities (:func:`check_point`), with the relative-coordinates
second derivation; :mod:`rapm.check` runs them on a point machine."""

from __future__ import annotations

import numpy as np

from ..errors import MechanismCheckError
from ..mechanism import Mechanism
from ..mechanism.kernels import point as _task
from ..mechanism.kernels.point import assembly_side
from ..simulation.integrators import rk4_advance
from .report import CheckReport, _fail

IDENTITIES = (
    "ik_fk_roundtrip",
    "jacobian_fd",
    "jacobian_rate_fd",
    "mass_spd",
    "skew_symmetry",
    "energy_conservation",
    "energy_balance",
    "dynamics_roundtrip",
    "distribution",
    "preload_no_motion",
    "relative_coordinates",
)


def sample_configurations(
    m: Mechanism,
    count: int,
    rng: np.random.Generator,
    min_transmission: float = 0.3,
    max_condition: float = 10.0,
) -> np.ndarray:
    """``count`` task points (count, 2) [m] drawn uniformly around ``home`` inside the
    well-conditioned workspace (rejection sampling, seeded by ``rng``). A machine with
    two chains keeps ``home``'s assembly mode (:func:`~rapm.kinematics.parallel.
    assembly_side`): the points of the other mode have the same encoder angles as their
    mirror images and the machine reaches them only through a singularity."""
    reach = float(min(c.active_length + c.passive_length for c in m.params.chains))
    side = assembly_side(m.P, m.home) if m.n == 2 else None
    out = []
    for _ in range(200 * count):
        p = m.home + rng.uniform(-reach, reach, 2)
        if side is not None and assembly_side(m.P, p) != side:
            continue
        if m.in_workspace(p, min_transmission, max_condition):
            out.append(p)
            if len(out) == count:
                return np.array(out)
    raise MechanismCheckError(
        "sampling", f"found only {len(out)} of {count} well-conditioned configurations"
    )


def check_point(
    m: Mechanism,
    samples: int = 8,
    seed: int = 0,
    energy_duration: float = 1.0,
    energy_dt: float = 1e-4,
) -> CheckReport:
    """Check the model's identities; raise :class:`MechanismCheckError` naming the first
    that fails, else return a :class:`CheckReport` of the largest errors seen (a point
    machine; :func:`rapm.check.check_mechanism` takes any)."""
    rng = np.random.default_rng(seed)
    pts = sample_configurations(m, samples, rng)
    tol = {
        "ik_fk_roundtrip": 1e-10,  # m
        "jacobian_fd": 1e-6,  # relative
        "jacobian_rate_fd": 1e-6,  # relative
        "mass_spd": 1e-12,  # relative asymmetry; eigenvalues must be > 0
        "skew_symmetry": 1e-6,  # relative
        "energy_conservation": 1e-8,  # relative drift over energy_duration
        "energy_balance": 1e-6,  # relative
        "dynamics_roundtrip": 1e-10,  # relative
        "distribution": 1e-10,  # relative
        "preload_no_motion": 1e-10,  # relative
        "relative_coordinates": 1e-12,  # relative
    }
    err = dict.fromkeys(IDENTITIES, 0.0)
    n = m.n
    for qe in pts:
        dqe = rng.normal(0.0, 0.2, 2)
        ddqe = rng.normal(0.0, 2.0, 2)
        # kinematics
        qa = m.inverse_kinematics(qe)
        e = float(np.max(np.abs(m.forward_kinematics(qa) - qe)))
        err["ik_fk_roundtrip"] = max(err["ik_fk_roundtrip"], e)
        if e > tol["ik_fk_roundtrip"]:
            _fail("ik_fk_roundtrip", e, tol["ik_fk_roundtrip"], qe)
        S = m.jacobian(qe)
        h = 1e-6
        S_fd = np.column_stack(
            [
                (m.inverse_kinematics(qe + h * d) - m.inverse_kinematics(qe - h * d)) / (2 * h)
                for d in np.eye(2)
            ]
        )
        e = float(np.max(np.abs(S - S_fd)) / np.max(np.abs(S)))
        err["jacobian_fd"] = max(err["jacobian_fd"], e)
        if e > tol["jacobian_fd"]:
            _fail("jacobian_fd", e, tol["jacobian_fd"], qe)
        Sd = m.jacobian_rate(qe, dqe)
        Sd_fd = (m.jacobian(qe + h * dqe) - m.jacobian(qe - h * dqe)) @ dqe / (2 * h)
        e = float(np.max(np.abs(Sd - Sd_fd)) / max(np.max(np.abs(Sd)), 1e-12))
        err["jacobian_rate_fd"] = max(err["jacobian_rate_fd"], e)
        if e > tol["jacobian_rate_fd"]:
            _fail("jacobian_rate_fd", e, tol["jacobian_rate_fd"], qe)
        # inertia
        Me, Ce = m.task_dynamics(qe, dqe)
        e = float(np.max(np.abs(Me - Me.T)) / np.max(np.abs(Me)))
        err["mass_spd"] = max(err["mass_spd"], e)
        if e > tol["mass_spd"] or np.min(np.linalg.eigvalsh(0.5 * (Me + Me.T))) <= 0:
            _fail("mass_spd", e, tol["mass_spd"], qe)
        hm = 1e-6
        Md = (m.task_dynamics(qe + hm * dqe, dqe)[0] - m.task_dynamics(qe - hm * dqe, dqe)[0]) / (
            2 * hm
        )
        N = Md - 2 * Ce
        e = float(np.max(np.abs(N + N.T)) / max(np.max(np.abs(Ce)), 1e-12))
        err["skew_symmetry"] = max(err["skew_symmetry"], e)
        if e > tol["skew_symmetry"]:
            _fail("skew_symmetry", e, tol["skew_symmetry"], qe)
        # energy balance: dT/dt = dqe^T Me ddqe + 1/2 dqe^T Me' dqe = (tau - f)^T dqa
        tau = rng.normal(0.0, 1.0, n)
        acc = m.forward_dynamics(qe, dqe, tau, friction=True)
        dT = dqe @ Me @ acc + 0.5 * dqe @ Md @ dqe
        dqa = S @ dqe
        p_in = (tau - m.friction(dqa)) @ dqa
        e = float(abs(dT - p_in) / max(abs(p_in), np.abs(tau) @ np.abs(dqa), 1e-12))
        err["energy_balance"] = max(err["energy_balance"], e)
        if e > tol["energy_balance"]:
            _fail("energy_balance", e, tol["energy_balance"], qe)
        # inverse / forward dynamics
        tau = m.inverse_dynamics(qe, dqe, ddqe, friction=True)
        back = m.forward_dynamics(qe, dqe, tau, friction=True)
        e = float(np.max(np.abs(back - ddqe)) / np.max(np.abs(ddqe)))
        err["dynamics_roundtrip"] = max(err["dynamics_roundtrip"], e)
        if e > tol["dynamics_roundtrip"]:
            _fail("dynamics_roundtrip", e, tol["dynamics_roundtrip"], qe)
        # distribution
        tau_e = rng.normal(0.0, 5.0, 2)
        pinv = S @ np.linalg.inv(S.T @ S)
        e1 = np.max(np.abs(S.T @ pinv - np.eye(2)))
        w = rng.uniform(0.5, 2.0, n)
        e2 = np.max(np.abs(S.T @ m.distribute(S, tau_e) - tau_e))
        e3 = np.max(np.abs(S.T @ m.distribute(S, tau_e, weights=w) - tau_e))
        e = float(max(e1, e2 / np.max(np.abs(tau_e)), e3 / np.max(np.abs(tau_e))))
        err["distribution"] = max(err["distribution"], e)
        if e > tol["distribution"]:
            _fail("distribution", e, tol["distribution"], qe)
        tau = m.inverse_dynamics(qe, dqe, ddqe)
        tau_pre = m.inverse_dynamics(qe, dqe, ddqe, preload=rng.normal(0.0, 10.0, n))
        acc0 = m.forward_dynamics(qe, dqe, tau)
        acc1 = m.forward_dynamics(qe, dqe, tau_pre)
        e = float(np.max(np.abs(acc1 - acc0)) / np.max(np.abs(acc0)))
        err["preload_no_motion"] = max(err["preload_no_motion"], e)
        if e > tol["preload_no_motion"]:
            _fail("preload_no_motion", e, tol["preload_no_motion"], qe)
        # an independent derivation: relative passive angles
        Me_r, Ce_r = m.task_dynamics_relative(qe, dqe)
        e = float(
            max(
                np.max(np.abs(Me_r - Me)) / np.max(np.abs(Me)),
                np.max(np.abs(Ce_r - Ce)) / max(np.max(np.abs(Ce)), 1e-12),
            )
        )
        err["relative_coordinates"] = max(err["relative_coordinates"], e)
        if e > tol["relative_coordinates"]:
            _fail("relative_coordinates", e, tol["relative_coordinates"], qe)

    # free motion conserves kinetic energy (no torque, no friction)
    qe0 = pts[0]
    for speed in (0.05, 0.02, 0.005):
        dqe0 = speed * np.array([np.cos(1.0), np.sin(1.0)])
        x0 = np.concatenate([qe0, dqe0])
        steps = round(energy_duration / energy_dt)
        x1, status = rk4_advance(m.P, m.me, x0, np.zeros(n), energy_duration, steps, False, 0.0)
        if status < 0 and m.in_workspace(x1[:2], 0.1, 50.0):
            break
    else:
        raise MechanismCheckError("energy_conservation", "free motion left the workspace")
    T0 = float(_task.kinetic_energy(m.P, m.me, x0[:2], x0[2:]))
    T1 = float(_task.kinetic_energy(m.P, m.me, x1[:2], x1[2:]))
    e = abs(T1 - T0) / T0
    err["energy_conservation"] = e
    if e > tol["energy_conservation"]:
        _fail("energy_conservation", e, tol["energy_conservation"], qe0)
    return CheckReport(m.name, samples, err, tol)
