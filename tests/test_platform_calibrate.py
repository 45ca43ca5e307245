"""Kinematic calibration of platform machines: the closed-form reading derivatives,
the derived gauge found as the zero singular values of the identification Jacobian,
the fit on a perturbed machine, and ``rapm calibrate --log`` on a 4-RRR log."""

import json

import numpy as np
import pytest

from rapm.calibration import platform as cp
from rapm.mechanism import load_mechanism
from rapm.mechanism.platform import PlatformMechanism


def _perturbed(name, size, seed):
    """The preset's geometry with seeded errors of ``size`` [m] (angles: ``size`` of arc
    at the metric's length)."""
    p = load_mechanism(name, task="any").params
    rng = np.random.default_rng(seed)
    th = cp.vector(p)
    return cp.with_vector(p, th + rng.normal(size=th.size) * size / cp.metric(p))


def _poses(mechs, N, seed, span=(0.06, 0.06, 0.3)):
    rng = np.random.default_rng(seed)
    home = mechs[0].home
    out = []
    while len(out) < N:
        x = home + rng.uniform(-1, 1, 3) * np.array(span)
        if all(m.in_workspace(x, 0.2, 20.0) for m in mechs):
            out.append(x)
    return np.array(out)


def _jacobian(params, poses):
    J = []
    for q in poses:
        S, D, _ = cp.reading_derivatives(params, q)
        J.append(-(D - S @ np.linalg.solve(S.T @ S, S.T @ D)))
    return np.vstack(J) / cp.metric(params)


def _null(J, tol=1e-9):
    sv = np.linalg.svd(J, compute_uv=False)
    return J.shape[1] - int(np.sum(sv > tol * sv[0]))


@pytest.mark.parametrize("name", ["4rrr", "3prr", "4rpr"])
def test_reading_derivatives_by_finite_differences(name):
    p = _perturbed(name, 0.005, 1)
    m = PlatformMechanism(p)
    qe = _poses([m], 3, 2)
    th = cp.vector(p)
    h = 1e-6
    for q in qe:
        S, D, qa = cp.reading_derivatives(p, q)
        np.testing.assert_allclose(S, m.jacobian(q), atol=1e-12)
        np.testing.assert_allclose(qa, m.inverse_kinematics(q), atol=1e-12)
        for j in range(th.size):
            e = np.zeros(th.size)
            e[j] = h
            up = PlatformMechanism(cp.with_vector(p, th + e)).inverse_kinematics(q)
            dn = PlatformMechanism(cp.with_vector(p, th - e)).inverse_kinematics(q)
            np.testing.assert_allclose(D[:, j], (up - dn) / (2 * h), atol=1e-6)


@pytest.mark.parametrize(
    ("name", "size", "derived"),
    [("4rrr", 0.0, 7), ("4rrr", 0.02, 7), ("4rpr", 0.02, 6)],
)
def test_null_space_of_the_encoder_jacobian_is_the_derived_gauge(name, size, derived):
    """docs/calibration.md, "Platform machines": world translation (2) and rotation (1),
    the platform frame (3), and on an all-RRR machine the scale (1); the SVD's null space
    has exactly that dimension and is spanned by the derived directions."""
    p = _perturbed(name, size, 3) if size else load_mechanism(name, task="any").params
    assert cp.gauge_count(p) == derived
    J = _jacobian(p, _poses([PlatformMechanism(p)], 40, 4))
    assert _null(J) == derived
    G = cp.gauge_directions(p) * cp.metric(p)[:, None]
    assert G.shape[1] == derived
    assert np.max(np.abs(J @ G)) < 1e-9 * np.abs(J).max()


def test_symmetric_4rpr_preset_has_more_than_the_gauge():
    """Measured, not derived: on the 4-RPR preset's symmetric layout (bases on a square,
    attachments on a square turned 45 degrees) the encoders leave more than the gauge
    undetermined; the gauge is still in the null space (a generic 4-RPR has exactly the
    gauge, test above)."""
    p = load_mechanism("4rpr", task="any").params
    J = _jacobian(p, _poses([PlatformMechanism(p)], 40, 4))
    assert _null(J) > cp.gauge_count(p)
    G = cp.gauge_directions(p) * cp.metric(p)[:, None]
    assert np.max(np.abs(J @ G)) < 1e-9 * np.abs(J).max()


@pytest.mark.parametrize(("name", "count"), [("4rrr", 40), ("3prr", 30)])
def test_calibration_reduces_the_forward_kinematics_error(name, count):
    """A machine 1 mm off its nominal geometry: the SVD's null space is the derived
    gauge for every kind of data (encoders only, measured positions, measured poses);
    with measured poses the held-out FK position error falls by more than 100 x
    (measured 600 x on the 4-RRR) and the angle's by more than 30 x; with positions only
    the platform angle's zero stays the nominal one (the one direction left)."""
    nom = load_mechanism(name, task="any")
    true = PlatformMechanism(_perturbed(name, 0.001, 0))
    rng = np.random.default_rng(7)
    Q = _poses([nom, true], count, 1)
    H = _poses([nom, true], 20, 2)
    qa = np.array([true.inverse_kinematics(q) for q in Q]) + rng.normal(size=(count, nom.n)) * 1e-7
    qaH = np.array([true.inverse_kinematics(q) for q in H])
    if nom.n > 3:
        cal = cp.calibrate_platform(nom.params, qa)
        assert cal.unidentifiable.shape[1] == cal.gauge_derived == 7
        assert max(cal.gauge_angles_deg) < 1e-3
        _, r0 = cp.solve_poses(nom.params, qaH)
        _, r1 = cp.solve_poses(cal.calibrated, qaH)
        assert np.sqrt(np.mean(r1**2)) < 1e-2 * np.sqrt(np.mean(r0**2))
    else:
        with pytest.raises(cp.CalibrationError, match="encoders alone calibrate nothing"):
            cp.calibrate_platform(nom.params, qa)
    idx = np.arange(0, count, 2)
    pose = Q[idx] + rng.normal(size=(idx.size, 3)) * np.array([1e-6, 1e-6, 1e-5])
    for measured, sphi, left in (("pose", 1e-5, 0), ("position", np.inf, 1)):
        sig = np.tile([1e-6, 1e-6, sphi], (idx.size, 1))
        cal = cp.calibrate_platform(nom.params, qa, cp.PosePoints(idx, pose, sig))
        assert cal.measured == measured
        assert cal.unidentifiable.shape[1] == cal.gauge_derived == left
        e0 = cp.solve_poses(nom.params, qaH)[0] - H
        e1 = cp.solve_poses(cal.calibrated, qaH)[0] - H
        pos0 = np.sqrt(np.mean(np.sum(e0[:, :2] ** 2, axis=1)))
        pos1 = np.sqrt(np.mean(np.sum(e1[:, :2] ** 2, axis=1)))
        assert pos1 < 1e-2 * pos0
        if measured == "pose":
            # the angle is as good as its measurement (10 urad noise): 75 x on the 4-RRR
            assert np.sqrt(np.mean(e1[:, 2] ** 2)) < np.sqrt(np.mean(e0[:, 2] ** 2)) / 30


def _log(tmp_path, name="4rrr"):
    """Encoder readings (17-bit quantisation of the angles) of a 4-RRR 1 mm off its
    nominal geometry along a sum of sines in x, y and phi, as a log file."""
    from rapm.identify.logs import write_log
    from rapm.identify.platform import PoseSumOfSines, check_pose_excitation

    nom = load_mechanism(name, task="any")
    true = PlatformMechanism(_perturbed(name, 0.001, 0))
    # 2.5 x the identification excitation's position amplitudes (its own are too small
    # to determine every combination above the rank tolerance in 3.5 s)
    traj = PoseSumOfSines(
        center=tuple(nom.home),
        amplitude_x=(0.075, 0.03, 0.02),
        amplitude_y=(0.075, 0.025, 0.025),
        amplitude_phi=(0.3, 0.12, 0.08),
        duration=3.5,
    )
    check_pose_excitation(true, traj)
    t = np.arange(0.0, 3.5, 0.01)
    qe = traj.evaluate(t)[0]
    qa = np.array([true.inverse_kinematics(q) for q in qe])
    step = 2 * np.pi / 2**17
    qa = np.round(qa / step) * step
    path = tmp_path / "enc.csv"
    write_log(path, t, qa, np.zeros_like(qa))
    return nom, true, path, (t, qe)


def _points(tmp_path, t, qe, every, angle, seed=0):
    """Measured platform poses (1 um, 10 urad) at every ``every``-th log sample."""
    rng = np.random.default_rng(seed)
    k = np.arange(5, t.size, every)
    pose = qe[k] + rng.normal(size=(k.size, 3)) * np.array([1e-6, 1e-6, 1e-5])
    cols = [t[k], pose[:, 0], pose[:, 1], np.full(k.size, 1e-6)]
    head = "t,x,y,sigma"
    if angle:
        cols += [pose[:, 2], np.full(k.size, 1e-5)]
        head += ",phi,sigma_phi"
    path = tmp_path / ("poses.csv" if angle else "positions.csv")
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=head, comments="", fmt="%.17g")
    return path


def test_cli_calibrates_a_4rrr_log(tmp_path):
    from rapm.cli.main import main

    nom, true, path, _ = _log(tmp_path)
    out = tmp_path / "out"
    assert main(["calibrate", "--log", str(path), "--mechanism", "4rrr", "--out", str(out)]) == 0
    doc = json.loads((out / "calibration.json").read_text())
    assert doc["task"] == "platform"
    assert doc["null_space_dimension"] == doc["gauge_derived"] == 7
    assert len(doc["singular_values"]) == 28
    il = doc["rms_inconsistency_along_log"]
    assert il["after"] < 0.05 * il["before"]
    cal = load_mechanism(out / "calibrated.toml", task="any")
    assert cal.task == "platform" and cal.n == 4
    # the written geometry is the fitted one, and is consistent with the true readings
    q = nom.home + np.array([0.02, -0.01, 0.1])
    qa = true.inverse_kinematics(q)
    r_nom = nom.forward_kinematics_lsq(qa).inconsistency
    r_cal = cal.forward_kinematics_lsq(qa).inconsistency
    assert np.linalg.norm(r_cal) < 0.05 * np.linalg.norm(r_nom)
    assert (out / "inconsistency.png").stat().st_size > 5_000


def test_cli_calibrate_refuses_bad_platform_input(tmp_path, capsys):
    """A 3-joint (point machine) log for the 4-RRR, and the non-redundant 3-RRR from
    encoders alone: one line each, exit 2, nothing written."""
    from rapm.cli.main import main
    from rapm.identify.logs import write_log

    t = np.arange(300) * 0.01
    qa = np.column_stack([np.sin(t), np.cos(t), t * 0.1])
    path = tmp_path / "three.csv"
    write_log(path, t, qa, np.zeros_like(qa))
    for mech in ("4rrr", "3rrr"):
        out = tmp_path / f"out_{mech}"
        argv = ["calibrate", "--log", str(path), "--mechanism", mech, "--out", str(out)]
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("rapm calibrate: error:"), err
        assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize(("angle", "left"), [(True, 0), (False, 1)])
def test_cli_calibrates_with_measured_poses(tmp_path, angle, left):
    """``--points`` with the platform's measured poses leaves no gauge, with positions only
    one (the platform frame's angle); with poses the written model puts the platform
    within a few um and tens of urad where the true machine is, from its readings."""
    from rapm.cli.main import main

    nom, true, path, (t, qe) = _log(tmp_path)
    pts = _points(tmp_path, t, qe, 25, angle)
    out = tmp_path / "out"
    argv = ["calibrate", "--log", str(path), "--points", str(pts), "--mechanism", "4rrr"]
    assert main([*argv, "--out", str(out)]) == 0
    doc = json.loads((out / "calibration.json").read_text())
    assert doc["null_space_dimension"] == doc["gauge_derived"] == left
    assert doc["measured"] == ("pose" if angle else "position")
    cal = load_mechanism(out / "calibrated.toml", task="any")
    H = _poses([nom, PlatformMechanism(true.params)], 10, 9)
    e0, e1 = [], []
    for q in H:
        qa = true.inverse_kinematics(q)
        e0.append(nom.forward_kinematics(qa, q) - q)
        e1.append(cal.forward_kinematics(qa, q) - q)
    e0, e1 = np.array(e0), np.array(e1)
    assert np.max(np.linalg.norm(e1[:, :2], axis=1)) < 0.02 * np.max(
        np.linalg.norm(e0[:, :2], axis=1)
    )
    if angle:
        assert np.max(np.abs(e1[:, 2])) < 0.05 * np.max(np.abs(e0[:, 2]))


def test_cli_calibrate_refuses_points_in_another_frame(tmp_path, capsys):
    from rapm.cli.main import main

    _, _, path, (t, qe) = _log(tmp_path)
    bad = qe.copy()
    bad[:, 2] = np.degrees(bad[:, 2]) + 5.0  # degrees, not radians
    pts = _points(tmp_path, t, bad, 25, True)
    out = tmp_path / "out"
    argv = ["calibrate", "--log", str(path), "--points", str(pts), "--mechanism", "4rrr"]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "phi" in err[0] and "radians" in err[0], err
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize(
    ("extra", "field"), [(["--plant", "mujoco"], "--plant"), (["--close-loop"], "--close-loop")]
)
def test_cli_calibrate_plant_refuses_what_platforms_lack(tmp_path, capsys, extra, field):
    from rapm.cli.main import main

    argv = ["calibrate", "--plant", "rigid", *extra, "--mechanism", "4rrr", "--out"]
    out = tmp_path / "o"
    assert main([*argv, str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"rapm calibrate: error: {field} = "), err
    assert not out.exists() or not any(out.iterdir())


def test_cli_calibrates_a_simulated_4rrr(tmp_path):
    """``rapm calibrate --plant rigid --mechanism 4rrr``: the realistic scenario's machine
    (bases, attachments, lengths and offsets drawn off the nominal, quantised encoders)
    under APD; from the encoders alone the null space is the derived gauge and the
    held-out inconsistency falls (measured 82 x); with 10 simulated poses (20 um,
    0.28 mrad) no gauge is left and the held-out pose error falls (measured 37 x in
    position, 33 x in angle)."""
    from rapm.cli.main import main

    out = tmp_path / "out"
    argv = ["calibrate", "--plant", "rigid", "--mechanism", "4rrr", "--periods", "1"]
    assert main([*argv, "--out", str(out)]) == 0
    doc = json.loads((out / "study.json").read_text())
    (m,) = doc["machines"]
    assert m["self"]["null_space_dimension"] == m["self"]["gauge_derived"] == 7
    assert m["with_points"]["null_space_dimension"] == m["with_points"]["gauge_derived"] == 0
    si = m["self_inconsistency_rms"]
    assert si["calibrated"] < 0.05 * si["nominal"]
    for key in ("position_rms_m", "angle_rms_rad"):
        assert m["points_calibrated"][key] < 0.1 * m["nominal"][key]
    assert m["truth_model"]["position_rms_m"] < 1e-12
    cal = load_mechanism(out / "calibrated_seed0_points.toml", task="any")
    assert cal.task == "platform"
