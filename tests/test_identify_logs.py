"""Bad measurement logs are refused with the column, row or joint named; CLI exit 2."""

import json

import numpy as np
import pytest

import rapm
from rapm.cli.main import main
from rapm.identify import LogError, SumOfSines, default_excitation, read_log, synthetic_log
from rapm.identify.logs import column_names, write_log


@pytest.fixture(scope="module")
def clean():
    m = rapm.load_mechanism("shang2009")
    t, qa, tau, _ = synthetic_log(m, default_excitation(m), duration=8.0, seed=0)
    return t, qa, tau


def _csv(path, t, qa, tau, names=None, edit=None):
    names = names or column_names(qa.shape[1])
    rows = np.column_stack([t, qa, tau])
    lines = [",".join(names)] + [",".join(f"{v:.17g}" for v in r) for r in rows]
    if edit:
        edit(lines)
    path.write_text("\n".join(lines) + "\n")
    return path


def _cli(capsys, *args):
    code = main(["identify", *map(str, args)])
    err = capsys.readouterr().err
    return code, err


def test_good_csv_and_npz_logs_round_trip(tmp_path, clean, capsys):
    t, qa, tau = clean
    for ext in ("csv", "npz"):
        path = write_log(tmp_path / f"log.{ext}", t, qa, tau)
        out = tmp_path / f"out_{ext}"
        code, err = _cli(capsys, "--log", path, "--mechanism", "shang2009", "--out", out)
        assert code == 0, err
        doc = json.loads((out / "identified.json").read_text())
        for key in (
            "coulomb",
            "viscous",
            "coulomb_stderr",
            "viscous_stderr",
            "condition_number",
            "residual_rms",
        ):
            assert key in doc
        np.testing.assert_allclose(doc["coulomb"], 0.35, rtol=1e-3)
        np.testing.assert_allclose(doc["viscous"], 0.25, rtol=1e-3)
        m = rapm.load_mechanism(out / "identified.toml")
        assert [c.coulomb_friction for c in m.params.chains] == doc["coulomb"]
        assert (out / "torques.png").is_file()
        if ext == "csv":  # rapm plot re-draws it from torques.npz, no re-identification
            from rapm.cli.main import main

            assert main(["plot", str(out), "--format", "svg", "--dpi", "50"]) == 0
            assert (out / "torques.svg").is_file()


@pytest.mark.parametrize(
    "case, needle",
    [
        ("missing", "missing column 'tau3'"),
        ("misnamed", "unknown column 'qa_2'"),
        ("nan", "row 17, column 'qa2' is nan"),
        ("text", "row 5 (line 6), column 'tau1': 'abc' is not a number"),
        ("decreasing", "column 't' does not increase at row 40"),
        ("irregular", "irregular time stamps in column 't': the interval before row 300"),
        ("few", "too few samples: 60 rows"),
        ("short_row", "row 3 (line 4) has 6 fields"),
    ],
)
def test_bad_csv_is_refused_with_a_precise_message(tmp_path, clean, capsys, case, needle):
    t, qa, tau = (a.copy() for a in clean)
    names = None
    edit = None
    if case == "missing":
        names = column_names(3)[:-1]
        tau = tau[:, :2]
    elif case == "misnamed":
        names = column_names(3)
        names[2] = "qa_2"
    elif case == "nan":
        qa[16, 1] = np.nan
    elif case == "text":

        def edit(lines):
            f = lines[5].split(",")
            f[4] = "abc"
            lines[5] = ",".join(f)
    elif case == "decreasing":
        t[39] = t[38]
    elif case == "irregular":
        t[299:] += 0.0005
    elif case == "few":
        t, qa, tau = t[:60], qa[:60], tau[:60]
    elif case == "short_row":

        def edit(lines):
            lines[3] = ",".join(lines[3].split(",")[:-1])

    path = _csv(tmp_path / "bad.csv", t, qa, tau, names, edit)
    with pytest.raises(LogError) as exc:
        read_log(path, n=3)
    assert needle in str(exc.value)
    code, err = _cli(capsys, "--log", path, "--mechanism", "shang2009", "--out", tmp_path / "o")
    assert code == 2
    assert needle in err and "Traceback" not in err
    assert err.count("\n") == 1


def test_npz_missing_array_is_named(tmp_path, clean):
    t, qa, tau = clean
    np.savez(
        tmp_path / "x.npz",
        t=t,
        qa1=qa[:, 0],
        qa2=qa[:, 1],
        qa3=qa[:, 2],
        tau1=tau[:, 0],
        tau3=tau[:, 2],
    )
    with pytest.raises(LogError, match="missing column 'tau2'"):
        read_log(tmp_path / "x.npz", n=3)


def test_log_of_wrong_joint_count_is_refused(tmp_path, clean, capsys):
    t, qa, tau = clean
    path = write_log(tmp_path / "two.csv", t, qa[:, :2], tau[:, :2])
    code, err = _cli(capsys, "--log", path, "--mechanism", "shang2009", "--out", tmp_path / "o")
    assert code == 2 and "missing column 'qa3'" in err


def test_motion_in_one_direction_is_refused_naming_the_joint(tmp_path, capsys):
    m = rapm.load_mechanism("shang2009")
    # a slow quarter of a sine: every joint moves one way only
    traj = SumOfSines(
        center=m.home,
        harmonics=(1,),
        amplitude_x=(0.03,),
        amplitude_y=(0.02,),
        phase_x=(0.0,),
        phase_y=(0.0,),
        f0=0.05,
        ramp=0.0,
        duration=4.0,
    )
    t, qa, tau, (qe, dqe, _) = synthetic_log(m, traj, seed=0)
    dqa1 = np.array([m.active_velocity(a, b)[0] for a, b in zip(qe, dqe, strict=True)])
    assert dqa1.max() < 0.05  # joint 1 only ever moves the negative way
    path = write_log(tmp_path / "oneway.csv", t, qa, tau)
    code, err = _cli(capsys, "--log", path, "--mechanism", "shang2009", "--out", tmp_path / "o")
    assert code == 2
    assert "joint 1 is not excited in the positive direction" in err
    assert "Traceback" not in err
