"""An independent check of the open-chain dynamics M_i, C_i against Pinocchio.

Each chain of each preset, cut at O, is an open planar 2R arm. It is built here in
Pinocchio from the chain's geometry and inertias alone (two revolute-Z joints, the
first at the base A_i, the second at (l1, 0, 0) in link 1's frame) and its crba,
computeCoriolisMatrix and rnea are compared with rapm's closed forms. Pinocchio's
coordinates are relative, (qa, qb = phi - qa).
"""

import numpy as np
import pytest

import rapm

pin = pytest.importorskip("pinocchio", reason="pinocchio (pip package 'pin') is not installed")

T_REL = np.array([[1.0, 0.0], [1.0, 1.0]])  # theta_abs = T theta_rel
CASES = [(name, i) for name in rapm.preset_names() for i in range(rapm.load_mechanism(name).n)]


def _inertia(mass, com, izz):
    # 3x3 rotational inertia about the COM; only Izz matters for rotations about z
    return pin.Inertia(mass, np.array([com, 0.0, 0.0]), np.diag([izz, izz, izz]))


def build_chain(c):
    """Pinocchio model of one open RR chain (rapm.ChainParameters ``c``)."""
    model = pin.Model()
    model.gravity = pin.Motion.Zero()  # horizontal plane (gravity along z does no work anyway)
    base = pin.SE3(np.eye(3), np.array([c.base[0], c.base[1], 0.0]))
    j1 = model.addJoint(0, pin.JointModelRZ(), base, "active")
    model.appendBodyToJoint(
        j1, _inertia(c.active_mass, c.active_com, c.active_inertia), pin.SE3.Identity()
    )
    elbow = pin.SE3(np.eye(3), np.array([c.active_length, 0.0, 0.0]))
    j2 = model.addJoint(j1, pin.JointModelRZ(), elbow, "passive")
    model.appendBodyToJoint(
        j2, _inertia(c.passive_mass, c.passive_com, c.passive_inertia), pin.SE3.Identity()
    )
    # the actuator's reflected rotor inertia: pinocchio's crba (and rnea) add
    # model.armature to the diagonal of M in pin 4.x -- asserted in test_armature_is_in_crba
    model.armature = np.array([c.rotor_inertia, 0.0])
    return model


def test_armature_is_in_crba():
    c = rapm.load_mechanism("shang2009").params.chains[0]
    model = build_chain(c)
    bare = build_chain(c.replace(rotor_inertia=0.0))
    q = np.array([0.3, 0.7])
    M = pin.crba(model, model.createData(), q)
    M0 = pin.crba(bare, bare.createData(), q)
    np.testing.assert_allclose(M - M0, np.diag([c.rotor_inertia, 0.0]), rtol=0, atol=1e-15)


def _states(seed, count=5):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield rng.uniform(-np.pi, np.pi, 2), rng.normal(0.0, 3.0, 2), rng.normal(0.0, 10.0, 2)


@pytest.mark.parametrize(("name", "i"), CASES)
def test_open_chain_against_pinocchio(name, i):
    m = rapm.load_mechanism(name)
    c = m.params.chains[i]
    model = build_chain(c)
    data = model.createData()
    for q, v, a in _states(seed=100 + i):
        M_pin = pin.crba(model, data, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T  # crba fills the upper triangle only
        C_pin = pin.computeCoriolisMatrix(model, data, q, v)
        M_rel, C_rel = m.open_chain_dynamics(i, q, v, coordinates="relative")
        np.testing.assert_allclose(M_rel, M_pin, rtol=0, atol=1e-12)
        np.testing.assert_allclose(C_rel, C_pin, rtol=0, atol=1e-12)
        # absolute angles (qa, phi = qa + qb): M_rel = T^T M_abs T, C_rel = T^T C_abs T
        M_abs, C_abs = m.open_chain_dynamics(i, T_REL @ q, T_REL @ v, coordinates="absolute")
        np.testing.assert_allclose(T_REL.T @ M_abs @ T_REL, M_pin, rtol=0, atol=1e-12)
        np.testing.assert_allclose(T_REL.T @ C_abs @ T_REL, C_pin, rtol=0, atol=1e-12)
        # inverse dynamics: rnea = M a + C v (no gravity)
        tau = pin.rnea(model, data, q, v, a)
        np.testing.assert_allclose(tau, M_rel @ a + C_rel @ v, rtol=0, atol=1e-11)


@pytest.mark.parametrize("name", rapm.preset_names())
def test_pinocchio_tip_is_the_common_joint(name):
    """The Pinocchio chain, posed at rapm's IK angles, puts its tip (l2, 0, 0) in link 2's
    frame at qe: both sides use the same frames and angle conventions."""
    m = rapm.load_mechanism(name)
    qe = m.home + np.array([0.01, -0.005])
    qa, phi = m.inverse_kinematics(qe), m.passive_angles(qe)
    for i, c in enumerate(m.params.chains):
        model = build_chain(c)
        data = model.createData()
        pin.forwardKinematics(model, data, np.array([qa[i], phi[i] - qa[i]]))
        tip = data.oMi[2].act(np.array([c.passive_length, 0.0, 0.0]))
        np.testing.assert_allclose(tip[:2], qe, rtol=0, atol=1e-14)
        assert tip[2] == 0.0
