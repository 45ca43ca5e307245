"""The closed loop on platform machines (issue 22.1 and 22.3): the rigid platform plant
against energy and work, the built-in laws on a platform, compiled = interpreted, the
wrapped orientation error and the platform gains.

Physics and closed forms only: energy conservation and the work-energy balance of the
plant, computed torque's convergence with the sample time on the exact model, one code
path against the other. Nothing here is tuned to pass: the gains are the laws' defaults
(coordination with the ``pinv`` map, see docs/controllers.md for the ``transpose`` map
on the 4-RRR).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rapm.check.platform import sample_poses
from rapm.control.apd import APD
from rapm.control.computed_torque import ComputedTorque
from rapm.control.coordination import Coordination
from rapm.control.law import Law
from rapm.control.pd import JointPD
from rapm.errors import ParameterError
from rapm.mechanism import load_mechanism
from rapm.model.loading import platform_preset_names
from rapm.simulation.loop import simulate
from rapm.simulation.platform_plant import PlatformRigidPlant
from rapm.simulation.rigid import RigidPlant
from rapm.trajectories import Circle

TS = 0.002


def _m(name="4rrr"):
    return load_mechanism(name, task="any")


def _circle(m, center=None, **kw):
    opts = dict(radius=0.02, speed=0.1, duration=0.4, ramp=0.15, phi_amplitude=0.15)
    opts.update(kw)
    return Circle(center=tuple(m.home) if center is None else center, **opts)


def _energy(m, plant):
    qe, dqe = plant.state()
    return m.kinetic_energy(qe, dqe) + m.potential_energy(qe)


# ------------------------------------------------------------------------ the plant
def test_rigid_plant_of_a_platform_is_the_platform_plant():
    m = _m()
    p = RigidPlant(m, integrator="rk4")
    assert type(p) is PlatformRigidPlant and p.integrator == "rk4" and p.n == 4
    with pytest.raises(ParameterError) as ei:
        RigidPlant(m, integrator="semi_implicit")
    assert ei.value.field == "integrator"


@pytest.mark.parametrize("name", platform_preset_names())
def test_free_motion_conserves_energy(name):
    m = _m(name)
    rng = np.random.default_rng(11)
    qe = sample_poses(m, 1, rng, min_transmission=0.5, max_condition=5.0, max_rotation=0.2)[0]
    dqe = np.array([0.05, -0.04, 0.3])
    plant = PlatformRigidPlant(m, friction=False)
    plant.reset(qe, dqe)
    E0 = _energy(m, plant)
    energies = []
    for _ in range(20):  # 40 ms (a vertical machine falls: stay inside the strokes)
        plant.advance(np.zeros(m.n), TS)
        energies.append(_energy(m, plant))
    scale = abs(E0) + m.kinetic_energy(qe, dqe)
    assert np.max(np.abs(np.array(energies) - E0)) < 1e-7 * scale
    # and it moved: not a trivially conserved rest
    assert np.linalg.norm(plant.state()[0] - qe) > 1e-3


def test_work_energy_balance_under_held_torques_and_friction():
    """``E(t) - E(0) = int (tau - f_a)^T dqa dt``: the plant's power balance, the integral
    by the trapezoid rule on 0.1 ms steps (error O(h^2))."""
    m = _m()
    plant = PlatformRigidPlant(m, friction=True, smoothing=1e-2, integrator="dopri5")
    plant.reset(m.home, np.array([0.02, 0.01, 0.1]))
    # efforts that push the platform (a task force distributed, not an internal load)
    tau = m.distribute(m.jacobian(m.home), np.array([3.0, 2.0, 0.1]))
    h = 1e-4

    def power():
        qe, dqe = plant.state()
        dqa = m.active_velocity(qe, dqe)
        return float((tau - m.friction(dqa, 1e-2)) @ dqa)

    E0, work, p0 = _energy(m, plant), 0.0, power()
    for _ in range(1000):  # 0.1 s
        plant.advance(tau, h)
        p1 = power()
        work += 0.5 * h * (p0 + p1)
        p0 = p1
    dE = _energy(m, plant) - E0
    assert abs(dE) > 1e-3  # the torques did net work
    assert abs(dE - work) < 1e-5 * abs(dE)


# ----------------------------------------------------------------- the laws, closed
def _errors(r):
    e = r.qe - r.qe_d
    return np.max(np.hypot(e[:, 0], e[:, 1])), np.max(np.abs(np.angle(np.exp(1j * e[:, 2]))))


def test_computed_torque_on_the_exact_model_converges_with_the_sample_time():
    """On the exact model (no friction in the plant, none compensated: the plant's tanh
    smoothing against the law's sign would be a model error), encoder feedback and
    backward-difference rates, computed torque's error comes from sampling alone: it
    shrinks at least linearly with T_s."""
    m = _m()
    traj = _circle(m)
    errs = []
    for ts in (0.002, 0.001):
        ctl = ComputedTorque(m, traj, ts, friction_velocity="none")
        r = simulate(RigidPlant(m, friction=False), ctl, traj, m, sample_time=ts)
        assert r.stable, r.failure
        errs.append(_errors(r))
    (p2, a2), (p1, a1) = errs
    assert p2 < 1e-4 and a2 < 1e-3  # 0.1 mm and 1 mrad on a 2 cm circle swinging 0.15 rad
    assert p1 < 0.6 * p2 and a1 < 0.6 * a2


@pytest.mark.parametrize(
    "cls, kw",
    [(APD, {}), (Coordination, {"map": "pinv"}), (JointPD, {}), (ComputedTorque, {})],
)
def test_builtin_laws_track_on_a_platform_compiled_equal_to_interpreted(cls, kw):
    m = _m()
    traj = _circle(m)
    runs = [
        simulate(RigidPlant(m), cls(m, traj, TS, **kw), traj, m, compiled=c) for c in (True, False)
    ]
    a, b = runs
    assert a.stable and b.stable, (a.failure, b.failure)
    assert a.qe.shape == (len(a.t), 3) and a.qe_hat.shape == (len(a.t), 3)
    assert a.tau.shape == (len(a.t), 4)
    np.testing.assert_array_equal(a.qe, b.qe)
    np.testing.assert_array_equal(a.tau, b.tau)
    pos, ang = _errors(a)
    assert pos < 1e-3 and ang < 2e-2  # tracking: 1 mm, 20 mrad on the default gains
    # the encoders are consistent on a rigid plant: the estimate is the true pose
    np.testing.assert_allclose(a.qe_hat, a.qe, atol=1e-9)


def test_coordination_signals_are_three_dimensional():
    m = _m()
    traj = _circle(m, duration=0.1)
    r = simulate(RigidPlant(m), Coordination(m, traj, TS, map="pinv"), traj, m)
    assert r.signals["eps_e"].shape == (len(r.t), 3)
    assert r.signals["s"].shape == (len(r.t), 3)


def test_orientation_error_is_wrapped_in_the_laws():
    """A reference 2 pi away in phi is the same pose: the torques are those of the
    unshifted reference (without the wrap they would be ~2 pi Kp_phi larger)."""
    m = _m()
    qa = m.inverse_kinematics(m.home)
    base = _circle(m, phi_amplitude=0.0)
    shifted = _circle(m, center=(*m.home[:2], m.home[2] + 2 * math.pi), phi_amplitude=0.0)
    for cls, kw in ((APD, {}), (Coordination, {"map": "pinv"}), (ComputedTorque, {})):
        taus = []
        for traj in (base, shifted):
            c = cls(m, traj, TS, **kw)
            c.reset(qa)
            taus.append(c.step(0, 0.0, qa))
        np.testing.assert_allclose(taus[1], taus[0], rtol=1e-9, atol=1e-9)


def test_a_python_law_runs_on_a_platform_with_three_vectors():
    class InverseDynamicsPD(Law):
        name = "idpd"

        def law(self, k, est, ref):
            assert est.qe.shape == (3,) and ref.ddqe.shape == (3,)
            e = self.model.task_difference(ref.qe, est.qe)  # the angle wrapped
            a = ref.ddqe + 400.0 * e + 40.0 * (ref.dqe - est.dqe)
            return self.model.inverse_dynamics(est.qe, est.dqe, a)

    m = _m()
    traj = _circle(m, duration=0.2)
    r = simulate(RigidPlant(m), InverseDynamicsPD(m, traj, TS), traj, m)
    assert r.stable, r.failure
    pos, ang = _errors(r)
    assert pos < 1e-3 and ang < 1e-2


# ------------------------------------------------------------------------- gains
def test_platform_gains_scale_the_rotation_and_refuse_a_two_by_two():
    from rapm.control.platform_laws import platform_gain

    m = _m()
    L = m.characteristic_length()
    traj = _circle(m, duration=0.1)
    c = APD(m, traj, TS, Kp=1000.0)
    np.testing.assert_allclose(c._kparams.Kp, np.diag([1000.0, 1000.0, 1000.0 * L * L]))
    c = APD(m, traj, TS, Kp=[1000.0, 2000.0, 3.0])
    np.testing.assert_allclose(c._kparams.Kp, np.diag([1000.0, 2000.0, 3.0]))
    with pytest.raises(ParameterError) as ei:
        APD(m, traj, TS, Kp=[1000.0, 2000.0])
    assert ei.value.field == "Kp"
    with pytest.raises(ParameterError) as ei:
        APD(load_mechanism("shang2009"), Circle(), TS, Kp=[1.0, 2.0, 3.0])
    assert ei.value.field == "Kp"
    assert platform_gain(((2.0, 0.0), (0.0, 2.0)), "P", 1.0).shape == (3, 3)
