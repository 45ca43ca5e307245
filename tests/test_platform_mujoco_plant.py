"""The MuJoCo plant on platform machines (issue 21 item 5): the plant protocol on the
exported platform MJCF, rapm's friction on the actuated joints (applied, or MuJoCo's
native), the experiment key ``plant = "mujoco"``, and the cross-validation against the
rigid platform plant by the point machine's measure (the worst one-sample error from
reference states, rapm.studies.accuracy).

Physics only: every tolerance is derived below from the model (MuJoCo's closure
regulariser, the plants' shared law and integrator order, the integrators' accuracy
contract), none is a number copied from a run.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from rapm.cli.main import main  # noqa: E402
from rapm.errors import ParameterError, RapmError, WorkspaceError  # noqa: E402
from rapm.experiments.run import Experiment, run  # noqa: E402
from rapm.mechanism import load_mechanism  # noqa: E402
from rapm.model.layout import FC, FS, FV  # noqa: E402
from rapm.model.loading import platform_preset_names  # noqa: E402
from rapm.mujoco import MjcfOptions, MujocoPlant, compile_mechanism  # noqa: E402
from rapm.mujoco.crossval import (  # noqa: E402
    platform_circle,
    platform_closed_loop_gap,
    platform_closed_loop_reference,
    platform_one_sample_errors,
    platform_open_loop_reference,
)
from rapm.mujoco.plant_platform import PlatformMujocoPlant  # noqa: E402
from rapm.simulation.base import Plant, PlantFailure  # noqa: E402
from rapm.simulation.rigid import RigidPlant  # noqa: E402
from rapm.studies.accuracy import CONTRACT  # noqa: E402

PRESETS = platform_preset_names()
TS = 0.002
#: MuJoCo caps a constraint's impedance at d = 0.9999: the regulariser (1 - d)/d A lets
#: ~1e-4 of an effort's internal (null-space) part act as if the loop were open
#: (tests/test_platform_mujoco.py, docs/mujoco.md).
LEAK = 1e-4


def _m(name):
    return load_mechanism(name, task="any")


def _states(m, count, seed):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        qe = m.home + rng.uniform(-0.02, 0.02, 3) * np.array([1.0, 1.0, 5.0])
        if m.in_workspace(qe, 0.2, 10.0):
            out.append((qe, rng.normal(0.0, 0.2, 3), rng.normal(0.0, 1.0, m.n)))
    return out


def _mobility(plant):
    """``(W_tree, W_closed)``: the actuated block of MuJoCo's inverse mass matrix of the
    open tree and of the closed machine (``M^-1 - M^-1 J^T (J M^-1 J^T)^-1 J M^-1``) at
    the plant's current state [1/(kg m^2) or 1/kg]."""
    m, d = plant.model, plant.data
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    Mi = np.linalg.inv(M)
    J = d.efc_J.reshape(d.nefc, m.nv)
    J = J[np.abs(J).sum(axis=1) > 0]
    W = Mi - Mi @ J.T @ np.linalg.solve(J @ Mi @ J.T, J @ Mi)
    ix = np.ix_(plant._va_adr, plant._va_adr)
    return Mi[ix], W[ix]


# ------------------------------------------------------------------ the protocol
@pytest.mark.parametrize("name", PRESETS)
def test_the_plant_reads_the_rigid_plants_encoders_and_pose(name):
    """Reset at a seeded moving state: the pose and its rate are MuJoCo's platform
    joints exactly, the encoders what the model's inverse kinematics reads (rad, or m on
    a slider or leg), the loops closed to round-off."""
    m = _m(name)
    p = MujocoPlant(m)
    assert type(p) is PlatformMujocoPlant and isinstance(p, Plant) and p.n == m.n
    for qe, dqe, _ in _states(m, 3, 5):
        p.reset(qe, dqe)
        a, b = p.state()
        np.testing.assert_allclose(a, qe, atol=1e-15)
        np.testing.assert_allclose(b, dqe, atol=1e-15)
        np.testing.assert_allclose(p.measure(), m.inverse_kinematics(qe), atol=1e-12)
        assert p.closure_residual() < 1e-12
        # the actuated joints' rates are S dqe
        np.testing.assert_allclose(p.data.qvel[p._va_adr], m.jacobian(qe) @ dqe, atol=1e-12)
    with pytest.raises(WorkspaceError):
        p.reset(m.home + np.array([5.0, 0.0, 0.0]), np.zeros(3))


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("integrator", ["RK4", "implicitfast"])
def test_applied_friction_gives_the_models_forward_dynamics(name, integrator):
    """With rapm's friction applied at the smoothing of the rigid plant -- per stage by
    the passive callback under RK4, linearised into damping + applied force under
    implicitfast -- MuJoCo's pose acceleration is ``forward_dynamics(...,
    friction=True)`` within the regulariser's 5e-4 relative (the frictionless bound of
    tests/test_platform_mujoco.py: friction is a joint effort, it adds no closure
    error). Dropping the friction, its sign or its joint would move the acceleration by
    Fc * |W| ~ 5-100 % here."""
    m = _m(name)
    p = MujocoPlant(m, MjcfOptions(integrator=integrator), friction="applied", smoothing=0.05)
    assert p.stage_friction == (integrator == "RK4")
    for qe, dqe, tau in _states(m, 6, 11):
        p.reset(qe, dqe)
        got = p.task_acceleration(tau)
        want = m.forward_dynamics(qe, dqe, tau, friction=True, smoothing=0.05)
        free = m.forward_dynamics(qe, dqe, tau, friction=False)
        assert np.linalg.norm(want - free) > 0.02 * np.linalg.norm(want)  # friction matters
        assert np.linalg.norm(got - want) <= 5e-4 * np.linalg.norm(want)


@pytest.mark.parametrize("name", PRESETS)
def test_native_friction_is_written_on_the_actuated_joints(name):
    """``joint_friction="native"``: MuJoCo's damping = the viscous coefficient and
    frictionloss = the Coulomb level on each chain's actuated joint (the motor's), nothing
    on the passive joints or the platform; a viscous-only machine then gives the model's
    forward dynamics (MuJoCo's damping is exactly viscous friction)."""
    m = _m(name)
    model, _ = compile_mechanism(m, joint_friction="native")
    act = model.jnt_dofadr[model.actuator_trnid[:, 0]]
    chains = m.params.chains
    np.testing.assert_array_equal(model.dof_damping[act], [c.viscous_friction for c in chains])
    np.testing.assert_array_equal(model.dof_frictionloss[act], [c.coulomb_friction for c in chains])
    rest = np.setdiff1d(np.arange(model.nv), act)
    assert not np.any(model.dof_damping[rest]) and not np.any(model.dof_frictionloss[rest])
    viscous = m.with_params(
        m.params.replace(
            chains=tuple(c.replace(coulomb_friction=0.0, static_friction=0.0) for c in chains)
        )
    )
    p = MujocoPlant(viscous, friction="native")
    assert not np.any(p.model.dof_frictionloss)
    for qe, dqe, tau in _states(m, 4, 3):
        p.reset(qe, dqe)
        want = viscous.forward_dynamics(qe, dqe, tau, friction=True)
        assert np.linalg.norm(p.task_acceleration(tau) - want) <= 5e-4 * np.linalg.norm(want)


def test_a_slider_beyond_its_stroke_fails_the_plant_naming_the_chain():
    """The file has no joint limits; the plant checks the stroke as the rigid plant's
    inverse kinematics does: a 3-PRR whose chain 1 has 1 mm of stroke left, driven
    along it, fails on both plants naming chain 1."""
    m = _m("3prr")
    s1 = m.inverse_kinematics(m.home)[0]
    c = m.params.chains
    narrow = m.with_params(
        m.params.replace(chains=(c[0].replace(stroke=(s1 - 1e-3, s1 + 1e-3)), *c[1:]))
    )
    S = narrow.jacobian(narrow.home)
    dqe = np.linalg.lstsq(S, np.array([-0.2, 0.0, 0.0]), rcond=None)[0]  # chain 1 at 0.2 m/s
    for plant in (MujocoPlant(narrow, friction="none"), RigidPlant(narrow, friction=False)):
        plant.reset(narrow.home, dqe)
        with pytest.raises(PlantFailure, match="chain 1"):
            for _ in range(10):  # 1 mm at 0.2 m/s: 5 ms
                plant.advance(np.zeros(3), TS)


def test_rk4_refuses_a_smoothing_too_stiff_for_its_step():
    """Under the explicit RK4 the friction's zero-speed layer is a mode of rate
    ``slope * W`` (slope ``max(F_s, F_c) / smoothing + F_v``); RK4 is stable to
    ``h * rate`` = 2.785. At the default 1e-3 rad/s the 4-RRR's largest is below 2.5 and
    accepted; 1e-5 rad/s is ~100x that and refused naming ``smoothing``; the implicit
    integrators take it."""
    m = _m("4rrr")
    p = MujocoPlant(m)
    P = p._P
    assert np.all(P[:, FC] > 0)
    _, W = _mobility(p)
    slope = np.maximum(P[:, FS], P[:, FC]) / 1e-3 + P[:, FV]
    assert 2e-4 * np.max(slope * np.diag(W)) < 2.5
    slope = np.maximum(P[:, FS], P[:, FC]) / 1e-5 + P[:, FV]
    assert 2e-4 * np.max(slope * np.diag(W)) > 2.785
    with pytest.raises(ParameterError) as ei:
        MujocoPlant(m, smoothing=1e-5)
    assert ei.value.field == "smoothing"
    MujocoPlant(m, MjcfOptions(integrator="implicitfast"), smoothing=1e-5)


# ------------------------------------------------------------- the experiment key
def test_an_experiment_with_plant_mujoco_runs_a_platform():
    """``plant = "mujoco"`` of a 4-RRR experiment: the same loop, a MuJoCo plant, and a
    run whose encoders agree with the rigid plant's to a small part of the tracking
    error (the full bound is the cross-validation test below)."""
    traj = platform_circle(_m("4rrr"), duration=0.3)
    opts = {"friction_velocity": "desired"}
    kw = dict(mechanism="4rrr", trajectory=traj, controller="apd", controller_options=opts)
    a = run(Experiment(plant="rigid", **kw))
    b = run(Experiment(plant="mujoco", **kw))
    assert a.stable and b.stable, (a.failure, b.failure)
    assert b.settings["experiment"]["plant"] == "mujoco"
    assert np.nanmax(b.closure_residual) < 1e-8  # the stiff closure [m]
    e_a = np.max(np.abs(a.qa - a.qa_d))
    assert np.max(np.abs(a.qa - b.qa)) <= 0.01 * e_a


# ------------------------------------------------------------ cross-validation
@pytest.mark.parametrize("name", PRESETS)
def test_one_sample_errors_without_friction_are_the_closures_leak(name):
    """Open loop, frictionless, from the states of a converged reference (RK4 x 200 per
    sample) under seeded efforts: MuJoCo's one sample (RK4, 10 steps of 0.2 ms, both
    fourth order) differs from the reference by the closure's leak only -- 1e-4 of what
    the efforts would do to the open tree in one sample, ``LEAK * |tau| W_tree T^2 / 2``
    (rad or m) -- bounded here with the largest effort and mobility."""
    m = _m(name)
    ref = platform_open_loop_reference(m, duration=0.2, friction=False)
    p = MujocoPlant(m, friction="none")
    W_tree, _ = _mobility(p)
    bound = LEAK * np.max(np.abs(ref.tau)) * np.max(np.abs(W_tree).sum(axis=1)) * TS**2 / 2
    e = platform_one_sample_errors(ref, p)
    assert np.all(np.isfinite(e)) and e.max() <= bound, (e.max(), bound)


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("loop", ["open", "closed"])
def test_one_sample_errors_with_friction_meet_the_rk4_contract(name, loop):
    """With friction, open loop (seeded efforts of 2x the Coulomb level: the joints
    reverse and break away) and under APD: under RK4 the MuJoCo plant evaluates the law
    at every stage (its passive callback), as the rigid plant's RK4 does, so what is left
    is fourth-order truncation at 0.2 ms across the friction's tanh layer -- which the
    rigid plant's RK4 at that step is contracted to keep below 1e-6 rad per sample
    (rapm.studies.accuracy.CONTRACT["rk4"]; here rad or m). A friction left out costs
    ``F_c W T^2 / 2`` ~ 6e-6 and more on the samples where it acts."""
    m = _m(name)
    make = platform_open_loop_reference if loop == "open" else platform_closed_loop_reference
    kw = {"duration": 0.3} if loop == "open" else {"trajectory": platform_circle(m, 0.4)}
    ref = make(m, friction=True, **kw)
    p = MujocoPlant(m)
    assert p.stage_friction
    e = platform_one_sample_errors(ref, p)
    assert np.all(np.isfinite(e)) and e.max() <= CONTRACT["rk4"][0], e.max()
    assert mujoco.get_mjcb_passive() is None  # installed only while the plant stepped
    # and the rigid platform plant's own default (bs3) meets its contract there too
    assert platform_one_sample_errors(ref, RigidPlant(m)).max() <= CONTRACT["bs3"][0]


def test_the_friction_callback_is_not_shared_with_a_foreign_one():
    """MuJoCo has one passive callback per process: a foreign one installed when the
    plant steps is refused (not silently replaced, not silently left out)."""
    m = _m("3rrr")
    p = MujocoPlant(m)
    mujoco.set_mjcb_passive(lambda model, data: None)
    try:
        with pytest.raises(RapmError, match="mjcb_passive"):
            p.advance(np.zeros(m.n), TS)
    finally:
        mujoco.set_mjcb_passive(None)
    p.reset(m.home, np.zeros(3))
    p.advance(np.zeros(m.n), TS)  # fine again


@pytest.mark.parametrize("name", ["4rrr", "3rrr", "3prr"])
def test_closed_loop_apd_on_both_plants_agrees(name):
    """APD on the circle (friction compensated at the desired rates, a law without a
    discontinuity at rest) on the rigid platform plant and on MuJoCo: both stable, the
    encoders differ by at most 1 % of the run's own largest joint error -- the engines
    agree on what the experiment measures -- and the loops stay closed to 1e-8 m."""
    g = platform_closed_loop_gap(_m(name), friction_velocity="desired")
    assert g["stable"]
    assert g["qa"] <= 0.01 * g["e_a"], g
    assert g["closure"] < 1e-8


# ------------------------------------------------------------------- the commands
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_rapm_simulate_runs_a_4rrr_experiment_on_mujoco(tmp_path):
    """The shipped 4-RRR example with ``plant = "mujoco"`` and the realistic scenario
    (parameter errors, friction, quantized encoders, delay): the command writes the
    result set, the run is stable, the loops stay closed (the stiff closure: 1e-8 m is
    100x below a 17-bit encoder count at 0.3 m), and the settings say which plant ran."""
    text = (EXAMPLES / "4rrr_apd_circle.toml").read_text()
    text = text.replace("duration = 1.4", "duration = 0.3")
    text = text.replace('scenario = "ideal"', 'scenario = "realistic"\nplant = "mujoco"')
    exp = tmp_path / "exp.toml"
    exp.write_text(text)
    out = tmp_path / "o"
    assert main(["simulate", str(exp), "--out", str(out)]) == 0
    data = json.loads((out / "metrics.json").read_text())
    (m,) = data["controllers"].values()
    assert m["stable"] is True
    assert 0 < m["max_closure_residual_m"] < 1e-8
    assert "plant mujoco" in (out / "metrics.md").read_text()


def test_export_mjcf_writes_a_platforms_friction(tmp_path, capsys):
    """``--friction native`` (the default, as for point machines) writes MuJoCo's damping
    and frictionloss on the actuated joints; ``--friction none`` writes none."""
    m = _m("3prr")
    for flag, want in ((None, True), ("native", True), ("none", False)):
        out = tmp_path / f"{flag}.xml"
        extra = [] if flag is None else ["--friction", flag]
        args = ["export-mjcf", "3prr", "-o", str(out), *extra]
        assert main(args) == 0
        model = mujoco.MjModel.from_xml_path(str(out))
        act = model.jnt_dofadr[model.actuator_trnid[:, 0]]
        coulomb = [c.coulomb_friction for c in m.params.chains]
        np.testing.assert_array_equal(model.dof_frictionloss[act], coulomb if want else 0.0)


def test_bench_reports_the_platform_mujoco_ratio():
    """``rapm bench``'s platform row (quick: a 0.1 s run): both plants timed on the same
    experiment, the ratio their quotient (a smoke test, not a timing)."""
    from rapm.studies.bench import platform_mujoco_run, table

    r = platform_mujoco_run(quick=True)
    assert r["platform_mujoco_run_ms"] > 0 and r["platform_rigid_run_ms"] > 0
    assert r["platform_mujoco_ratio"] == pytest.approx(
        r["platform_mujoco_run_ms"] / r["platform_rigid_run_ms"]
    )
    assert "`platform_mujoco_ratio`" in table(r)


def test_plants_stepping_in_threads_share_the_friction_callback():
    """Two platform plants stepping at once in two threads (the batch runner's default
    backend) each get their own friction through the one process-wide callback: the
    threaded runs equal the sequential ones bit for bit, and the callback is removed
    after the last."""
    import threading

    def replay(name, out):
        m = _m(name)
        p = MujocoPlant(m)
        rng = np.random.default_rng(1)
        p.reset(m.home, np.array([0.02, -0.01, 0.1]))
        fc = np.array([c.coulomb_friction for c in m.params.chains])
        for _ in range(60):
            p.advance(rng.normal(0.0, 2.0, m.n) * fc, TS)
        out[name] = np.concatenate(p.state())

    alone, together = {}, {}
    for name in ("4rrr", "3prr"):
        replay(name, alone)
    threads = [threading.Thread(target=replay, args=(n, together)) for n in ("4rrr", "3prr")]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for name in ("4rrr", "3prr"):
        np.testing.assert_array_equal(together[name], alone[name])
    assert mujoco.get_mjcb_passive() is None


def test_bad_plant_options_are_refused_naming_the_field():
    """An unknown friction mode, a negative smoothing, and native friction on a machine
    with a Stribeck term (MuJoCo's frictionloss has none: refused, not simplified)."""
    m = _m("3rrr")
    for kw, field in (
        ({"friction": "dry"}, "friction"),
        ({"smoothing": -1.0}, "smoothing"),
    ):
        with pytest.raises(ParameterError) as ei:
            MujocoPlant(m, **kw)
        assert ei.value.field == field
    c = m.params.chains
    stribeck = m.with_params(
        m.params.replace(chains=(c[0].replace(stribeck_velocity=0.01), *c[1:]))
    )
    with pytest.raises(ParameterError, match="Stribeck") as ei:
        MujocoPlant(stribeck, friction="native")
    assert ei.value.field == "friction"
    MujocoPlant(stribeck)  # the applied law has it
