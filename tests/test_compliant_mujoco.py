"""The compliant transmission in MuJoCo (issue 23 item 3): the MJCF export writes each
compliant chain's motor side and its gear spring, and MuJoCo's integration of the
exported file agrees with rapm's compliant plant."""

from __future__ import annotations

import numpy as np
import pytest

from rapm.errors import ParameterError
from rapm.mechanism import load_mechanism
from rapm.model.transmission import Transmission
from rapm.simulation.compliant import CompliantPlant

mujoco = pytest.importorskip("mujoco")

from rapm.mujoco.mjcf import mechanism_to_mjcf  # noqa: E402
from rapm.mujoco.mjcf_base import MjcfOptions  # noqa: E402


def _machine(**tr):
    m = load_mechanism("shang2009")
    return m.with_params(m.params.replace_chains(transmission=Transmission(**tr)))


def _gap(mech, timestep, seed=3, samples=100, Ts=0.002):
    """Both plants from home at rest under the same seeded held torques (std 0.5 N m
    per 2 ms sample), both RK4 at ``timestep``: the largest differences of the
    end-effector position [m], of the motor angles and of the link angles [rad]."""
    model = mujoco.MjModel.from_xml_string(mechanism_to_mjcf(mech, MjcfOptions(timestep=timestep)))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    n = mech.n
    adr = lambda name: model.jnt_qposadr[model.joint(name).id]  # noqa: E731
    motor = [adr(f"chain{i}_motor") for i in range(1, n + 1)]
    link = [adr(f"chain{i}_active") for i in range(1, n + 1)]
    eff = model.site("effector").id
    steps = round(Ts / timestep)
    plant = CompliantPlant(mech, friction=False, integrator="rk4", substeps=steps)
    plant.reset(mech.home, np.zeros(2))
    taus = np.random.default_rng(seed).normal(0.0, 0.5, (samples, n))
    g = np.zeros(3)
    for k in range(samples):
        data.ctrl[:] = taus[k]
        for _ in range(steps):
            mujoco.mj_step(model, data)
        plant.advance(taus[k], Ts)
        g = np.maximum(
            g,
            [
                np.abs(data.site_xpos[eff, :2] - plant.state()[0]).max(),
                np.abs(data.qpos[motor] - plant.x[4 : 4 + n]).max(),
                np.abs(data.qpos[link] - plant.link_angles(plant.state()[0])).max(),
            ],
        )
    return g


def test_export_writes_the_motor_side_and_the_gear_spring():
    mech = _machine(stiffness=1.2e4, damping=0.7)
    model = mujoco.MjModel.from_xml_string(mechanism_to_mjcf(mech))
    assert model.ntendon == 3 and model.nq == 9
    for i in range(1, 4):
        t = model.tendon(f"chain{i}_gear")
        assert model.tendon_stiffness[t.id] == 1.2e4 and model.tendon_damping[t.id] == 0.7
        assert model.actuator(f"motor{i}").trnid[0] == model.joint(f"chain{i}_motor").id
        assert model.dof_armature[model.joint(f"chain{i}_motor").dofadr[0]] == 0.03
        assert model.dof_armature[model.joint(f"chain{i}_active").dofadr[0]] == 0.0
    rigid = mechanism_to_mjcf(load_mechanism("shang2009"))
    assert "tendon" not in rigid and "_motor" not in rigid


def test_mujoco_agrees_with_the_compliant_plant():
    """0.2 s under seeded torques that make the springs ring (k = 1e4 N m/rad, the
    joint mode near 130 Hz), both RK4 at 50 us (h omega = 0.04).

    MuJoCo integrates the joint coordinates with the loops closed by stiff soft
    constraints (time constant 2 h), rapm the task coordinates with the loops closed
    exactly; the differences left are those two discretisations and the closure's
    compliance. Measured: 9e-11 m, 7e-10 rad (motor) at 50 us, 4-7x less at 25 us
    (discretisation, not a modelling difference); the paper's tracking errors are
    ~1e-4 m, six orders above."""
    mech = _machine(stiffness=1.0e4, damping=0.5)
    g1 = _gap(mech, 5e-5)
    g2 = _gap(mech, 2.5e-5)
    assert np.all(g1 < 1e-8)
    assert g2[0] < g1[0]


def test_export_refuses_what_a_linear_tendon_cannot_be():
    with pytest.raises(ParameterError, match="gear_torque_breaks"):
        mechanism_to_mjcf(_machine(stiffness=(1e4, 2e4), torque_breaks=(3.0,)))
    with pytest.raises(ParameterError, match="backlash"):
        mechanism_to_mjcf(_machine(stiffness=1e4, backlash=1e-4))
