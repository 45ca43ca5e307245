"""Kinematic calibration: closed-form derivatives, the gauge freedoms, recovery of a
known geometry, external points, and the refusal of bad data (one line, exit 2)."""

import math

import numpy as np
import pytest

import rapm
from rapm.calibration import geometry as geo
from rapm.calibration.data import (
    CalibrationDataError,
    EncoderLog,
    check_poses,
    read_encoder_log,
    read_points,
    select_poses,
)
from rapm.calibration.design import information
from rapm.calibration.estimate import (
    CalibrationError,
    Points,
    calibrate,
    combination_errors,
    principal_angles_deg,
)
from rapm.calibration.pipeline import calibrate_log, min_poses
from rapm.calibration.residuals import derivatives, solve_poses
from rapm.check import sample_configurations
from rapm.cli.main import main
from rapm.mechanism import Mechanism

RES = 2 * math.pi / 2**17


def _perturbed(m, seed=0, base=0.3e-3, length=0.2e-3, offset=0.5e-3):
    rng = np.random.default_rng(seed)
    th = geo.vector(m.params)
    d = np.tile([base, base, length, length, offset], m.n) * rng.standard_normal(th.size)
    return Mechanism(geo.with_vector(m.params, th + d))


def _readings(true, qe, quantize=True):
    qa = np.array([true.inverse_kinematics(q) for q in qe])
    return np.round(qa / RES) * RES if quantize else qa


@pytest.fixture(scope="module")
def poses():
    m = rapm.load_mechanism("shang2009")
    return sample_configurations(m, 150, np.random.default_rng(4), 0.2, 20.0)


def test_ik_derivatives_by_finite_differences(shang, poses):
    """dIK/dtheta of geometry.py's closed form against central differences of the kernel."""
    qe = poses[:5]
    S, d = derivatives(np.asarray(shang.P), qe)
    th0 = geo.vector(shang.params)
    h = 1e-7
    for j in range(th0.size):
        tp, tm = th0.copy(), th0.copy()
        tp[j] += h
        tm[j] -= h
        mp = Mechanism(geo.with_vector(shang.params, tp))
        mm = Mechanism(geo.with_vector(shang.params, tm))
        for k, q in enumerate(qe):
            fd = (mp.inverse_kinematics(q) - mm.inverse_kinematics(q)) / (2 * h)
            i = j // geo.NPAR
            expect = np.zeros(shang.n)
            expect[i] = d[k, i, j % geo.NPAR]
            np.testing.assert_allclose(fd, expect, atol=2e-6 * max(1, abs(expect).max()))
    for k, q in enumerate(qe):
        np.testing.assert_allclose(S[k], shang.jacobian(q), rtol=1e-10)


@pytest.mark.parametrize("g", [(1e-3, -2e-3, 0.0, 0.0), (0, 0, 0.01, 0), (0, 0, 0, 0.02)])
def test_finite_gauge_transforms_leave_every_reading_unchanged(shang, poses, g):
    """The derived gauge, exactly: translated, scaled or rotated-with-common-offset."""
    moved = Mechanism(geo.with_vector(shang.params, geo.apply_gauge(geo.vector(shang.params), g)))
    tx, ty, ls, a = g
    s = math.exp(ls)
    R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    for q in poses[:10]:
        q2 = s * R @ q + np.array([tx, ty])
        d = moved.inverse_kinematics(q2) - shang.inverse_kinematics(q)
        np.testing.assert_allclose(np.arctan2(np.sin(d), np.cos(d)), 0, atol=1e-12)


@pytest.mark.parametrize("name", ["shang2009", "fourchain"])
def test_svd_null_space_is_exactly_the_derived_gauge(name):
    m = rapm.load_mechanism(name)
    qe = sample_configurations(m, 60, np.random.default_rng(1), 0.2, 20.0)
    sv, rank = information(m, qe)
    assert rank == 5 * m.n - 4
    assert sv[rank - 1] / sv[0] > 1e-4  # the rest is well above the rank tolerance
    S, d = derivatives(np.asarray(m.P), qe)
    from rapm.calibration.residuals import block_diagonal, inconsistency_jacobian

    w = geo.metric(m.params)
    J = inconsistency_jacobian(S, block_diagonal(d)).reshape(-1, 5 * m.n) / w
    null = np.linalg.svd(J)[2][rank:].T
    gauge = geo.gauge_directions(geo.vector(m.params)) * w[:, None]
    assert max(principal_angles_deg(gauge, null)) < 1e-4


def test_the_papers_circle_barely_identifies_the_geometry(shang):
    """The pose design matters: the designed excitation against the paper's circle."""
    from rapm.calibration.design import calibration_quality
    from rapm.trajectories import paper_circle

    q = calibration_quality(shang, paper_circle())
    assert q["rank"] == 11 and q["condition_number"] > 1e4


def test_self_calibration_recovers_the_truth_up_to_the_gauge(shang, poses):
    true = _perturbed(shang)
    cal = calibrate(shang.params, _readings(true, poses, quantize=False), encoder_sigma=1e-6)
    assert cal.identifiable.shape[1] == 11
    assert cal.rms_inconsistency_before > 1e-4 and cal.rms_inconsistency_after < 1e-11
    ce = combination_errors(cal, true.params)
    assert np.max(np.abs(ce["errors_m"])) < 1e-9
    # ... but not the gauge: the individual parameters stay off by the truth's gauge part
    assert np.max(np.abs(ce["parameter_errors"])) > 1e-5


def test_quantized_self_calibration_standard_errors_are_plausible(shang, poses):
    true = _perturbed(shang, seed=2)
    cal = calibrate(shang.params, _readings(true, poses))
    assert 0.5 < cal.encoder_sigma / (RES / math.sqrt(12)) < 1.5
    ce = combination_errors(cal, true.params)
    assert np.max(np.abs(ce["z"])) < 4.5
    assert cal.rms_inconsistency_after < cal.rms_inconsistency_before / 10


@pytest.mark.parametrize("count, rank", [(0, 11), (1, 13), (2, 15), (5, 15)])
def test_points_make_the_gauge_identifiable(shang, poses, count, rank):
    true = _perturbed(shang, seed=3)
    qa = _readings(true, poses, quantize=False)
    idx = np.linspace(0, len(poses) - 1, count).astype(int) if count else np.zeros(0, int)
    pts = Points(idx, poses[idx], np.full(count, 1e-6)) if count else None
    cal = calibrate(shang.params, qa, pts, encoder_sigma=1e-6)
    assert cal.identifiable.shape[1] == rank
    if rank == 15:
        np.testing.assert_allclose(cal.theta, geo.vector(true.params), atol=1e-8)


def test_calibrated_mechanism_round_trips_through_its_file(shang, poses, tmp_path):
    import tomllib

    from rapm.model.loading import dumps, parameters_from_dict

    true = _perturbed(shang, seed=5)
    cal = calibrate(shang.params, _readings(true, poses, quantize=False), encoder_sigma=1e-6)
    p = tmp_path / "cal.toml"
    p.write_text(dumps(cal.calibrated))
    back = rapm.load_mechanism(str(p))
    assert back.params == parameters_from_dict(tomllib.loads(p.read_text()))
    _, r, st = solve_poses(np.asarray(back.P), _readings(true, poses[:20], quantize=False))
    assert np.all(st == 0) and np.max(np.abs(r)) < 1e-10


# ------------------------------------------------------------------ data and CLI
def _write_log(path, t, qa, tau=True):
    n = qa.shape[1]
    cols = [t, *qa.T] + ([np.zeros_like(t)] * n if tau else [])
    names = (
        ["t"]
        + [f"qa{i + 1}" for i in range(n)]
        + ([f"tau{i + 1}" for i in range(n)] if tau else [])
    )
    np.savetxt(
        path, np.column_stack(cols), delimiter=",", header=",".join(names), comments="", fmt="%.17g"
    )
    return path


@pytest.fixture
def good_log(shang, poses, tmp_path):
    true = _perturbed(shang, seed=6)
    t = 0.002 * np.arange(len(poses))
    qa = _readings(true, poses)
    return _write_log(tmp_path / "log.csv", t, qa, tau=False), true, t


def test_cli_log_mode_writes_a_calibrated_model(good_log, tmp_path, poses, capsys):
    path, _, t = good_log
    pts = tmp_path / "points.csv"
    idx = [3, 70, 140]
    np.savetxt(
        pts,
        np.column_stack([t[idx], poses[idx], np.full(3, 1e-5)]),
        delimiter=",",
        header="t,x,y,sigma",
        comments="",
    )
    out = tmp_path / "out"
    code = main(
        [
            "calibrate",
            "--log",
            str(path),
            "--points",
            str(pts),
            "--mechanism",
            "shang2009",
            "--out",
            str(out),
        ]
    )
    assert code == 0, capsys.readouterr().err
    import json

    doc = json.loads((out / "calibration.json").read_text())
    assert doc["rank"] == 15 and doc["points"] == 3
    assert doc["rms_inconsistency_rad"]["after"] < doc["rms_inconsistency_rad"]["before"] / 10
    assert (out / "inconsistency.png").is_file()
    cal = rapm.load_mechanism(str(out / "calibrated.toml"))
    assert any(c.encoder_offset != 0 for c in cal.params.chains)


def _one_line_error(argv, capsys, match):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and match in err, err


def test_bad_logs_get_one_line(shang, poses, tmp_path, capsys):
    true = _perturbed(shang)
    n = len(poses)
    t = 0.002 * np.arange(n)
    qa = _readings(true, poses)
    base = ["calibrate", "--mechanism", "shang2009", "--out", str(tmp_path / "o"), "--log"]
    # too few poses
    p = _write_log(tmp_path / "few.csv", t[:8], qa[:8])
    _one_line_error([*base, str(p)], capsys, "too few poses")
    # no motion
    p = _write_log(tmp_path / "still.csv", t, np.tile(qa[0], (n, 1)))
    _one_line_error([*base, str(p)], capsys, "no motion")
    # NaN
    bad = qa.copy()
    bad[17, 1] = np.nan
    p = _write_log(tmp_path / "nan.csv", t, bad)
    _one_line_error([*base, str(p)], capsys, "row 18, column 'qa2'")
    # a pose outside the workspace
    bad = qa.copy()
    bad[40] += np.array([0.9, -0.9, 0.6])
    p = _write_log(tmp_path / "out.csv", t, bad)
    _one_line_error([*base, str(p)], capsys, "row 41")
    # time going backwards
    tt = t.copy()
    tt[9] = tt[8]
    p = _write_log(tmp_path / "time.csv", tt, qa)
    _one_line_error([*base, str(p)], capsys, "does not increase")
    # missing column
    p = tmp_path / "cols.csv"
    p.write_text("t,qa1,qa2\n0,0,0\n")
    _one_line_error([*base, str(p)], capsys, "missing column 'qa3'")


def test_bad_point_files_get_one_line(good_log, tmp_path, capsys, poses):
    path, _, t = good_log
    base = [
        "calibrate",
        "--log",
        str(path),
        "--mechanism",
        "shang2009",
        "--out",
        str(tmp_path / "o"),
        "--points",
    ]
    p = tmp_path / "pts.csv"
    np.savetxt(
        p, [[t[5] + 0.0007, *poses[5], 1e-5]], delimiter=",", header="t,x,y,sigma", comments=""
    )
    _one_line_error([*base, str(p)], capsys, "mismatched time stamps")
    np.savetxt(p, [[t[5], np.nan, 0.2, 1e-5]], delimiter=",", header="t,x,y,sigma", comments="")
    _one_line_error([*base, str(p)], capsys, "column 'x'")
    np.savetxt(p, [[t[5], 0.3, 0.2, 0.0]], delimiter=",", header="t,x,y,sigma", comments="")
    _one_line_error([*base, str(p)], capsys, "'sigma'")
    np.savetxt(p, [[t[5], 0.3, 0.2]], delimiter=",", header="t,x,y", comments="")
    _one_line_error([*base, str(p)], capsys, "t,x,y,sigma")


def test_two_chain_machine_needs_points(tmp_path):
    m = rapm.load_mechanism("fivebar")
    qe = sample_configurations(m, 40, np.random.default_rng(0), 0.2, 20.0)
    log = EncoderLog(np.arange(40) * 0.002, np.array([m.inverse_kinematics(q) for q in qe]))
    with pytest.raises(CalibrationDataError, match="no inconsistency"):
        calibrate_log(m, log)
    with pytest.raises(CalibrationError, match="no inconsistency"):
        calibrate(m.params, log.qa)


def test_pose_selection_and_minimum(shang, poses):
    qa = np.repeat(_readings(shang, poses[:30]), 5, axis=0)
    idx = select_poses(qa, 2e-3)
    assert idx.size == 30
    assert min_poses(3) == 33 and min_poses(3, points=2) == 45
    log = EncoderLog(np.arange(qa.shape[0]) * 0.002, qa)
    with pytest.raises(CalibrationDataError, match="too few poses: 30"):
        check_poses(shang, log, idx, 33)


def test_npz_logs_and_unknown_columns(shang, poses, tmp_path):
    qa = _readings(shang, poses)
    t = 0.002 * np.arange(len(poses))
    p = tmp_path / "log.npz"
    np.savez(p, t=t, qa1=qa[:, 0], qa2=qa[:, 1], qa3=qa[:, 2])
    log = read_encoder_log(p, 3)
    np.testing.assert_array_equal(log.qa, qa)
    np.savez(p, t=t, qa1=qa[:, 0], qa2=qa[:, 1], qa3=qa[:, 2], x=t)
    with pytest.raises(CalibrationDataError, match="column 'x'"):
        read_encoder_log(p, 3)
    with pytest.raises(CalibrationDataError, match="file not found"):
        read_points(tmp_path / "nope.csv", log)


def test_coincident_points_count_as_one(shang, poses):
    """Two measurements of the same pose fix no rotation or scale: still rank 13."""
    true = _perturbed(shang, seed=3)
    qa = _readings(true, poses, quantize=False)
    qa = np.vstack([qa, qa[7]])
    pts = Points(np.array([7, len(poses)]), np.vstack([poses[7], poses[7]]), np.full(2, 1e-6))
    cal = calibrate(shang.params, qa, pts, encoder_sigma=1e-6)
    assert cal.identifiable.shape[1] == 13


# ------------------------------------------------ issue 25: points' frame, options, numbers
def _points_file(path, t, xy, sigma=1e-5):
    np.savetxt(
        path,
        np.column_stack([t, xy, np.full(len(t), sigma)]),
        delimiter=",",
        header="t,x,y,sigma",
        comments="",
    )
    return path


def _calibrate_log(log, pts, out):
    return [
        "calibrate",
        "--log",
        str(log),
        "--points",
        str(pts),
        "--mechanism",
        "shang2009",
        "--out",
        str(out),
    ]


@pytest.mark.parametrize(
    "how,match",
    [
        ("offset_1m", "another frame or unit"),
        ("offset_5cm", "another frame or unit"),
        ("millimetres", "another unit or scale"),
        ("mirrored", "another unit or scale"),
        ("one", "at least 2 external points"),
    ],
)
def test_points_in_another_frame_or_unit_are_refused_before_the_fit(
    good_log, tmp_path, poses, capsys, how, match
):
    """A frame or unit mistake is not "explained" by moving the whole machine: the points
    are compared with the nominal forward kinematics at their samples first."""
    path, _, t = good_log
    idx = [3, 40, 70, 110, 140]
    xy = poses[idx].copy()
    if how == "offset_1m":
        xy += [1.0, 0.0]
    elif how == "offset_5cm":
        xy += [0.03, -0.04]
    elif how == "millimetres":
        xy *= 1e3
    elif how == "mirrored":
        xy[:, 0] = 2 * xy[:, 0].mean() - xy[:, 0]
    else:
        idx, xy = idx[:1], xy[:1]
    pts = _points_file(tmp_path / "pts.csv", t[idx], xy)
    out = tmp_path / "o"
    _one_line_error(_calibrate_log(path, pts, out), capsys, match)
    assert not out.exists()


def test_points_at_the_true_positions_pass_the_frame_check(good_log, shang, poses):
    from rapm.calibration.data import check_point_frame

    path, _, _ = good_log
    log = read_encoder_log(path, 3)
    idx = np.array([3, 40, 70, 110, 140])
    got = check_point_frame(shang, log, Points(idx, poses[idx], np.full(5, 1e-5)))
    # the nominal model misplaces the end effector by the geometry error alone (< 2 mm)
    assert got["rms_offset_m"] < 2e-3 and abs(got["scale"] - 1) < 0.05


def _no_work(*a, **k):
    raise AssertionError("the calibration started before the refusal")


@pytest.mark.parametrize(
    "extra,field",
    [
        (["--seeds", "3"], "--seeds"),
        (["--seed", "2"], "--seed"),
        (["--scenario", "ideal"], "--scenario"),
        (["--periods", "1"], "--periods"),
        (["--loop-models", "nominal"], "--loop-models"),
        (["--workers", "2"], "--workers"),
        (["--point-count", "3"], "--point-count"),
    ],
)
def test_plant_options_with_a_log_are_refused(
    good_log, tmp_path, capsys, monkeypatch, extra, field
):
    import rapm.calibration.pipeline as pipeline

    monkeypatch.setattr(pipeline, "calibrate_log", _no_work)
    path, _, _ = good_log
    out = tmp_path / "o"
    argv = ["calibrate", "--log", str(path), "--mechanism", "shang2009", "--out", str(out)]
    _one_line_error([*argv, *extra], capsys, f"{field} = ")
    assert not out.exists()


@pytest.mark.parametrize(
    "extra,field",
    [
        (["--loop-models", "nominal"], "applies with --close-loop only"),
        (["--workers", "2"], "applies with --close-loop only"),
        (["--close-loop", "--workers", "0"], "--workers = 0"),
        (["--close-loop", "--workers", "100000"], "--workers = 100000"),
        (["--point-count", "1"], "--point-count = 1"),
        (["--point-sigma", "nan"], "--point-sigma"),
    ],
)
def test_plant_options_are_checked_before_any_machine_is_simulated(
    tmp_path, capsys, monkeypatch, extra, field
):
    import rapm.calibration.study as study

    monkeypatch.setattr(study, "calibrate_machine", _no_work)
    monkeypatch.setattr(study, "plant_refusal", _no_work)
    out = tmp_path / "o"
    _one_line_error(["calibrate", "--plant", "rigid", "--out", str(out), *extra], capsys, field)
    assert not out.exists()


def test_calibration_messages_print_plain_numbers(good_log, tmp_path, poses, capsys):
    path, _, t = good_log
    pts = _points_file(tmp_path / "pts.csv", [t[5] + 0.0007], poses[5:6])
    _one_line_error(_calibrate_log(path, pts, tmp_path / "o"), capsys, "mismatched time stamps")
    tt = t.copy()
    tt[9] = tt[8]
    qa = np.loadtxt(path, delimiter=",", skiprows=1)[:, 1:]
    bad = _write_log(tmp_path / "time.csv", tt, qa, tau=False)
    argv = ["calibrate", "--log", str(bad), "--mechanism", "shang2009", "--out", str(tmp_path)]
    assert main([*argv[:-1], str(tmp_path / "o2")]) == 2
    err = capsys.readouterr().err
    assert "does not increase" in err and "np.float64" not in err, err


def test_the_log_mode_result_set_matches_its_manifest(good_log, tmp_path, capsys):
    """The files were renamed after the commit (calibrated.json -> calibration.json), so
    the folder no longer matched its own MANIFEST.json."""
    from rapm.results.output import verify_result_set

    path, _, _ = good_log
    out = tmp_path / "o"
    argv = ["calibrate", "--log", str(path), "--mechanism", "shang2009", "--out", str(out)]
    assert main(argv) == 0, capsys.readouterr().err
    files = set(verify_result_set(out)["files"])
    assert {"calibration.json", "calibrated.toml", "inconsistency.png"} <= files


def test_a_bad_out_is_refused_before_the_fit(good_log, tmp_path, capsys, monkeypatch):
    import rapm.calibration.pipeline as pipeline

    monkeypatch.setattr(pipeline, "calibrate_log", _no_work)
    path, _, _ = good_log
    (tmp_path / "file.txt").write_text("x")
    argv = ["calibrate", "--log", str(path), "--mechanism", "shang2009", "--out"]
    _one_line_error([*argv, str(tmp_path / "file.txt")], capsys, "--out")
