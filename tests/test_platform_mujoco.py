"""An independent engine on platform machines: MuJoCo, from rapm's MJCF export.

Two checks per platform preset, at seeded random states (poses near home, velocities,
efforts; no friction -- MuJoCo's file carries none, the model's friction is checked by
its work-energy identity):

* exact: MuJoCo's own joint-space mass matrix, bias forces (Coriolis, centrifugal,
  gravity) and constraint Jacobians, with the closures imposed exactly by a KKT solve,
  give rapm's ``forward_dynamics`` to round-off -- the generated model (bodies,
  inertias, armature, joint frames, gravity) and rapm's projected model agree;
* MuJoCo's own soft solver with the stiff closure: within 5e-4 relative. Why not
  closer: MuJoCo caps a constraint's impedance at d = 0.9999, leaving the regulariser
  R = (1 - d)/d A ~ 1e-4 A, so the internal part of a random effort (absorbed entirely
  by a rigid loop) leaks ~1e-4 of its unconstrained acceleration into the motion
  (the point machine's tests/test_mujoco.py states the same bound's reason; measured
  here <= 5e-5).
"""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from rapm.mechanism import load_mechanism  # noqa: E402
from rapm.model.loading import platform_preset_names  # noqa: E402
from rapm.mujoco.mjcf import compile_mechanism, mechanism_to_mjcf  # noqa: E402
from rapm.mujoco.mjcf_platform import closure_gap, joint_values  # noqa: E402


def _states(m, count, seed):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        qe = m.home + rng.uniform(-0.02, 0.02, 3) * np.array([1.0, 1.0, 5.0])
        if m.in_workspace(qe, 0.2, 10.0):
            out.append((qe, rng.normal(0.0, 0.2, 3), rng.normal(0.0, 1.0, m.n)))
    return out


@pytest.fixture(params=platform_preset_names())
def compiled(request):
    m = load_mechanism(request.param, task="any")
    model, xml = compile_mechanism(m)
    return m, model, xml


def test_export_loads_closed_at_its_keyframe(compiled):
    m, model, xml = compiled
    assert xml == mechanism_to_mjcf(m)  # deterministic text
    again = mujoco.MjModel.from_xml_string(xml)
    assert again.nq == model.nq == 3 + 2 * m.n and model.nu == m.n
    assert model.neq == m.n
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_kinematics(model, data)
    assert closure_gap(model, data, m.n) < 1e-12
    np.testing.assert_allclose(data.qpos[:3], m.home, atol=0)
    # at another pose, the joint values of joint_values() close every loop too
    qe = m.home + np.array([0.01, -0.008, 0.05])
    data.qpos[:], _ = joint_values(m, qe)
    mujoco.mj_kinematics(model, data)
    assert closure_gap(model, data, m.n) < 1e-12
    np.testing.assert_allclose(
        [data.site(f"platform_att{i}").xpos[:2] for i in range(1, m.n + 1)],
        m.attachment_points(qe),
        atol=1e-12,
    )


def test_mujoco_matrices_with_exact_closures_give_rapms_accelerations(compiled):
    m, model, _ = compiled
    data = mujoco.MjData(model)
    jd = np.zeros((3, model.nv))
    for qe, dqe, tau in _states(m, 5, 17):
        data.qpos[:], data.qvel[:] = joint_values(m, qe, dqe)
        data.ctrl[:] = tau
        mujoco.mj_forward(model, data)
        M = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, M)
        J = data.efc_J.reshape(data.nefc, model.nv)
        J = J[np.abs(J).sum(axis=1) > 0]  # the planar connects' z rows are empty
        assert J.shape[0] == 2 * m.n
        Jdv = []
        for i in range(1, m.n + 1):
            rows = []
            for s in (f"chain{i}_tip", f"platform_att{i}"):
                sid = model.site(s).id
                mujoco.mj_jacDot(model, data, jd, None, data.site_xpos[sid], model.site_bodyid[sid])
                rows.append(jd @ data.qvel)
            Jdv.append((rows[0] - rows[1])[:2])
        K = np.block([[M, J.T], [J, np.zeros((len(J), len(J)))]])
        rhs = np.concatenate([data.qfrc_actuator - data.qfrc_bias, -np.concatenate(Jdv)])
        qacc = np.linalg.solve(K, rhs)[: model.nv]
        want = m.forward_dynamics(qe, dqe, tau, friction=False)
        np.testing.assert_allclose(qacc[:3], want, rtol=1e-9, atol=1e-10 * np.abs(want).max())


def test_mujoco_soft_solver_agrees_with_the_stiff_closure(compiled):
    m, model, _ = compiled
    data = mujoco.MjData(model)
    for qe, dqe, tau in _states(m, 8, 2024):
        data.qpos[:], data.qvel[:] = joint_values(m, qe, dqe)
        data.ctrl[:] = tau
        mujoco.mj_forward(model, data)
        want = m.forward_dynamics(qe, dqe, tau, friction=False)
        assert np.linalg.norm(data.qacc[:3] - want) <= 5e-4 * np.linalg.norm(want)
