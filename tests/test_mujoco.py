"""The MuJoCo plant: its MJCF, its plant protocol, and its cross-validation against the
rigid model (forward dynamics, free and forced motion, internal preload, closed loop).

Tolerances are physical bounds, each with its reason in the test; where a gap is
discretisation error, the test also checks that it shrinks at the integrator's order.
"""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

import rapm
from rapm.mujoco import (
    MUJOCO_DEFAULT_CLOSURE,
    MjcfOptions,
    MujocoAssemblyError,
    MujocoPlant,
    compile_mechanism,
    mechanism_to_mjcf,
)
from rapm.mujoco.crossval import (
    null_space_preload,
    open_loop_gap,
    preload_stretch,
    random_states,
)
from rapm.simulation.base import Plant, PlantFailure
from rapm.simulation.rigid import RigidPlant

mujoco = pytest.importorskip("mujoco")

STIFF_SOLIMP = (0.95, 0.95, 0.001, 0.5, 2.0)  # constant impedance: a linear spring


# ------------------------------------------------------------------------- the MJCF
def test_mjcf_layout(mechanism):
    xml = mechanism_to_mjcf(mechanism)
    root = ET.fromstring(xml)
    n = mechanism.n
    joints = root.findall(".//body/joint")
    assert len(joints) == 2 * n
    for i, c in enumerate(mechanism.params.chains, start=1):
        ja = root.find(f".//joint[@name='chain{i}_active']")
        assert float(ja.get("armature")) == c.rotor_inertia
        body = root.find(f".//body[@name='chain{i}_active']")
        inertial = body.find("inertial")
        assert float(inertial.get("mass")) == c.active_mass
        assert float(inertial.get("pos").split()[0]) == c.active_com
        assert (
            root.find(f".//body[@name='chain{i}_passive']/site[@name='chain{i}_tip']") is not None
        )
    assert root.find("compiler").get("inertiafromgeom") == "false"
    assert root.find("option/flag").get("contact") == "disable"
    for g in root.iter("geom"):  # no geom may collide (defaults are contype 0)
        assert g.get("contype", "0") == "0" and g.get("conaffinity", "0") == "0"
    connects = root.findall("equality/connect")
    assert len(connects) == n - 1
    for c in connects:
        assert c.get("site1") and c.get("site2") and c.get("body1") is None
    motors = root.findall("actuator/motor")
    assert [m.get("joint") for m in motors] == [f"chain{i}_active" for i in range(1, n + 1)]

    model, _ = compile_mechanism(mechanism)
    assert model.nv == 2 * n and model.nu == n and model.neq == n - 1
    # the body masses MuJoCo compiled are the mechanism's (plus me on the effector)
    total = sum(c.active_mass + c.passive_mass for c in mechanism.params.chains)
    assert np.sum(model.body_mass) == pytest.approx(total + mechanism.me, rel=1e-12)
    # qpos0 is the assembled keyframe: every tip at home, hinge values = rapm's angles
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    tips = [
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"chain{i}_tip") for i in range(1, n + 1)
    ]
    np.testing.assert_allclose(
        data.site_xpos[tips, :2], np.tile(mechanism.home, (n, 1)), atol=1e-12
    )
    key = model.key("assembled")
    np.testing.assert_allclose(key.qpos, model.qpos0, atol=0)
    qa = mechanism.inverse_kinematics(mechanism.home)
    phi = mechanism.passive_angles(mechanism.home)
    np.testing.assert_allclose(model.qpos0[0::2], qa, atol=1e-12)
    np.testing.assert_allclose(np.cos(model.qpos0[1::2] - (phi - qa)), 1.0, atol=1e-12)


def test_options_reach_the_model(shang):
    o = MjcfOptions(
        timestep=1e-4,
        integrator="implicitfast",
        closure_timeconst=0.01,
        closure_dampratio=0.7,
        closure_solimp=STIFF_SOLIMP,
    )
    model, _ = compile_mechanism(shang, o)
    assert model.opt.timestep == 1e-4
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    np.testing.assert_allclose(model.eq_solref, [[0.01, 0.7]] * 2)
    np.testing.assert_allclose(model.eq_solimp[:, :5], [STIFF_SOLIMP] * 2)
    default, _ = compile_mechanism(shang)
    np.testing.assert_allclose(default.eq_solref[:, 0], 2 * MjcfOptions().timestep)


def test_timeconst_below_two_steps_is_refused():
    with pytest.raises(rapm.ParameterError, match="2 \\* timestep"):
        MjcfOptions(timestep=1e-3, closure_timeconst=1e-3)


def test_unassemblable_keyframe_is_one_clear_error(shang):
    far = rapm.Mechanism(shang.params.replace(home=(2.0, 2.0)))
    with pytest.raises(MujocoAssemblyError, match=r"cannot be assembled at its keyframe.*chain 1"):
        mechanism_to_mjcf(far)
    with pytest.raises(MujocoAssemblyError):
        MujocoPlant(far)
    with pytest.raises(MujocoAssemblyError, match="chain"):
        mechanism_to_mjcf(shang, qe=(0.29, 0.9))


def test_calibration_error_is_in_the_plant_geometry(shang):
    """The true machine's geometry differs from the model's: the plant's encoders are the
    true mechanism's IK, not the nominal one's."""
    c = shang.params.chains
    true = rapm.Mechanism(
        shang.params.replace(
            chains=(c[0].replace(base=(0.0005, 0.2497)), c[1].replace(active_length=0.2443), c[2])
        )
    )
    plant = MujocoPlant(true)
    qe = np.array([0.30, 0.26])
    plant.reset(qe, np.zeros(2))
    np.testing.assert_allclose(plant.measure(), true.inverse_kinematics(qe), atol=1e-12)
    assert np.max(np.abs(plant.measure() - shang.inverse_kinematics(qe))) > 1e-3
    assert plant.closure_residual() < 1e-12


# ------------------------------------------------------------------ the plant protocol
def test_plant_protocol(mechanism, rng):
    plant = MujocoPlant(mechanism)
    assert isinstance(plant, Plant) and plant.n == mechanism.n
    qe, dqe, _ = random_states(mechanism, 1, rng)[0]
    plant.reset(qe, dqe)
    np.testing.assert_allclose(plant.measure(), mechanism.inverse_kinematics(qe), atol=1e-12)
    q, v = plant.state()
    np.testing.assert_allclose(q, qe, atol=1e-12)
    np.testing.assert_allclose(v, dqe, atol=1e-12)
    _, _, dqa, _ = plant.joint_state()
    np.testing.assert_allclose(dqa, mechanism.active_velocity(qe, dqe), atol=1e-12)
    assert plant.closure_residual() < 1e-12
    plant.advance(np.zeros(mechanism.n), 0.002)
    assert plant.time == pytest.approx(0.002)
    assert 0 < plant.peak_closure_residual < 1e-8


def test_plant_failure_when_the_loop_opens(shang):
    plant = MujocoPlant(shang, MjcfOptions(**MUJOCO_DEFAULT_CLOSURE), max_closure_residual=1e-5)
    with pytest.raises(PlantFailure, match="loops came apart"):
        for _ in range(100):
            plant.advance(5.0 * null_space_preload(shang), 0.002)
    with pytest.raises(PlantFailure, match="finite"):
        plant.advance(np.array([np.nan, 0.0, 0.0]), 0.002)


def test_native_friction_refuses_stribeck_and_runs(shang):
    strib = rapm.Mechanism(shang.params.replace_chains(static_friction=0.5, stribeck_velocity=0.02))
    with pytest.raises(rapm.ParameterError, match="Stribeck"):
        MujocoPlant(strib, friction="native")
    plant = MujocoPlant(shang, friction="native")
    np.testing.assert_allclose(plant.model.dof_frictionloss[0::2], 0.35)
    plant.reset(shang.home, np.array([0.1, 0.0]))
    for _ in range(100):
        plant.advance(np.zeros(3), 0.002)
    # dry friction has stopped the machine within 0.2 s
    assert np.linalg.norm(plant.state()[1]) < 1e-3


def test_extra_torque_equals_motor_torque(shang):
    """``extra_torque`` enters the active joints exactly as the motors' torque does."""
    c = np.array([0.3, -0.2, 0.1])
    a = MujocoPlant(shang, extra_torque=lambda t, qa, dqa: c)
    b = MujocoPlant(shang)
    for _ in range(50):
        a.advance(np.zeros(3), 0.002)
        b.advance(c, 0.002)
    np.testing.assert_allclose(a.joint_state()[0], b.joint_state()[0], atol=1e-13)


def test_rk4_refuses_a_friction_too_stiff_for_its_step(shang):
    with pytest.raises(rapm.ParameterError, match="implicitfast"):
        MujocoPlant(shang, smoothing=1e-5)
    MujocoPlant(shang, MjcfOptions(integrator="implicitfast"), smoothing=1e-5)


# ------------------------------------------------------------------- cross-validation
@pytest.mark.parametrize("friction", [False, True])
def test_forward_dynamics_matches_the_rigid_model(mechanism, friction):
    """MuJoCo's accelerations at seeded random states (positions, velocities up to
    ~1 m/s, torques ~1 N m) match ``Mechanism.forward_dynamics`` to 5e-3 relative.

    Why not closer: MuJoCo caps a constraint's impedance at d = 0.9999, so even the
    stiffest closure keeps the regulariser R = (1 - d)/d * A_hat ~ 1e-4 A_hat; the
    internal (null-space) part of a random torque, which a rigid loop absorbs entirely,
    then produces ~1e-4 of its unconstrained acceleration (measured: <= 1.3e-3 of
    ddqe). The states are exactly assembled with consistent velocities, so the
    closure's time constant does not enter (checked below)."""
    rng = np.random.default_rng(2024)
    plant = MujocoPlant(mechanism, friction="applied" if friction else "none")
    slow = MujocoPlant(
        mechanism, MjcfOptions(closure_timeconst=0.02), friction="applied" if friction else "none"
    )
    for qe, dqe, tau in random_states(mechanism, 8, rng):
        want = mechanism.forward_dynamics(qe, dqe, tau, friction=friction, smoothing=1e-3)
        plant.reset(qe, dqe)
        got = plant.task_acceleration(tau)
        assert np.linalg.norm(got - want) <= 5e-3 * np.linalg.norm(want)
        slow.reset(qe, dqe)
        # equal up to the reference stiffness times the round-off residual (~1e-16 m)
        np.testing.assert_allclose(slow.task_acceleration(tau), got, rtol=1e-7, atol=1e-8)


def test_forward_dynamics_of_mujoco_matrices_is_exact(shang, rng):
    """MuJoCo's own mass matrix and bias forces, with the closures imposed exactly (a KKT
    solve instead of MuJoCo's soft solver), give rapm's task acceleration to round-off:
    the generated model (inertias, armature, effector mass, joint frames) is right."""
    plant = MujocoPlant(shang, friction="none")
    m, d = plant.model, plant.data
    for qe, dqe, tau in random_states(shang, 5, rng):
        plant.reset(qe, dqe)
        plant.task_acceleration(tau)  # runs mj_forward with ctrl = tau
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        J = d.efc_J.reshape(d.nefc, m.nv)
        J = J[np.abs(J).sum(axis=1) > 0]  # drop the planar connects' empty z rows
        jd = np.zeros((3, m.nv))
        Jdv = []  # Jdot v of each connect: tip-1 minus tip-i relative acceleration bias
        for i in range(2, shang.n + 1):
            rows = []
            for s in ("chain1_tip", f"chain{i}_tip"):
                sid = m.site(s).id
                mujoco.mj_jacDot(m, d, jd, None, d.site_xpos[sid], m.site_bodyid[sid])
                rows.append(jd @ d.qvel)
            Jdv.append((rows[0] - rows[1])[:2])
        K = np.block([[M, J.T], [J, np.zeros((len(J), len(J)))]])
        rhs = np.concatenate([d.qfrc_actuator - d.qfrc_bias, -np.concatenate(Jdv)])
        qacc = np.linalg.solve(K, rhs)[: m.nv]
        jp = np.zeros((3, m.nv))
        sid = m.site("effector").id
        mujoco.mj_jacSite(m, d, jp, None, sid)
        mujoco.mj_jacDot(m, d, jd, None, d.site_xpos[sid], m.site_bodyid[sid])
        got = (jp @ qacc + jd @ d.qvel)[:2]
        want = shang.forward_dynamics(qe, dqe, tau, friction=False)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-10)


def test_free_and_forced_motion_agree(shang):
    """1 s on both plants from home at 0.18 m/s, free and under a seeded 2 ms held torque
    history (std 0.5 N m), both integrated by RK4 at 0.2 ms.

    Without friction the plants agree to < 1 nm: what is left is the closure's
    compliance (its time constant is 2 dt). With the tanh friction, MuJoCo evaluates the
    friction law once per step (linearised, slope into the joint damping) where the
    rigid RK4 evaluates it at every stage; through the velocity reversals of the forced
    run this costs ~1 um — far below the 0.2 mm (1e-3 rad) scale of the paper's tracking
    errors — and it is discretisation error: halving the step divides it by > 3 (second
    order)."""
    o1, o2 = MjcfOptions(timestep=2e-4), MjcfOptions(timestep=1e-4)
    assert open_loop_gap(shang, o1, friction=False)["qe"] < 1e-9
    assert open_loop_gap(shang, o1, torque_std=0.5, seed=7, friction=False)["qe"] < 1e-9
    free = open_loop_gap(shang, o1, friction=True)
    assert free["qe"] < 1e-7 and free["closure"] < 1e-8
    g1 = open_loop_gap(shang, o1, torque_std=0.5, seed=7)["qe"]
    g2 = open_loop_gap(shang, o2, torque_std=0.5, seed=7)["qe"]
    assert g1 < 1e-5
    assert g1 / g2 > 3.0


def test_first_order_integrator_gap_halves_with_the_step(shang):
    """With MuJoCo's first-order ``implicitfast`` the gap to the rigid RK4 plant is its
    truncation error: it halves with the step."""
    g = [
        open_loop_gap(
            shang, MjcfOptions(timestep=dt, integrator="implicitfast"), duration=0.5, friction=False
        )["qe"]
        for dt in (2e-4, 1e-4)
    ]
    assert g[0] < 1e-5
    assert 1.7 < g[0] / g[1] < 2.3


def test_internal_preload(shang):
    """A null-space torque (S^T tau = 0) moves the rigid plant not at all, and stretches
    MuJoCo's compliant closure: in proportion to the preload (constant impedance), and
    by less as the closure stiffens — as the square of its time constant (MuJoCo's
    reference stiffness k = 1/(d_max tc zeta)^2)."""
    u = null_space_preload(shang)
    np.testing.assert_allclose(shang.jacobian(shang.home).T @ u, 0.0, atol=1e-12)
    o = {tc: MjcfOptions(closure_timeconst=tc, closure_solimp=STIFF_SOLIMP) for tc in (0.01, 0.005)}
    s1, rigid_motion = preload_stretch(shang, o[0.01], 1.0, settle=0.3)
    s2, _ = preload_stretch(shang, o[0.01], 2.0, settle=0.3)
    s_stiffer, _ = preload_stretch(shang, o[0.005], 1.0, settle=0.3)
    assert rigid_motion < 1e-12
    assert s1 > 1e-6
    assert s2 / s1 == pytest.approx(2.0, rel=0.02)
    assert s1 / s_stiffer == pytest.approx(4.0, rel=0.05)
    s_default, _ = preload_stretch(shang, None, 1.0, settle=0.1)  # tc = 2 dt, d = 0.9999
    assert s_default < 1e-8
    # MuJoCo's own defaults (0.02 1 / 0.9 0.95): a visibly compliant loop (paper notes §6)
    s_mj, _ = preload_stretch(shang, MjcfOptions(**MUJOCO_DEFAULT_CLOSURE), 1.0, settle=0.4)
    assert s_mj > 1e-4


def test_rigid_and_mujoco_plant_take_the_same_torques(shang):
    """One 2 ms sample with the same held torques moves both plants the same way (a
    quick, exact-physics sanity check independent of the crossval helpers)."""
    tau = np.array([0.8, -0.5, 0.3])
    r = RigidPlant(shang, friction=False, substeps=10)
    m = MujocoPlant(shang, friction="none")
    r.advance(tau, 0.002)
    m.advance(tau, 0.002)
    dq = m.state()[0] - shang.home
    assert np.linalg.norm(dq) > 1e-6
    np.testing.assert_allclose(m.state()[0], r.state()[0], atol=1e-11)
    np.testing.assert_allclose(m.measure(), r.measure(), atol=1e-10)
