"""Every CLI command on every platform preset (issue 22, "Done when"): each command is run
as a user runs it (the CLI's ``main``, a subprocess for the virtual robot) at small
sizes, and what it writes is read back: the files are there and complete, the task
dimension is 3 (``qe = [px, py, phi]``), the position error [m] and the orientation
error [rad] are reported apart, the exit status is the documented one.

Sizes: a 1 cm circle about each preset's home pose, 0.3 s, ideal plant, one or two
seeds, two trials. The study commands that are slow at any size (``reproduce``,
``compare``, ``faults``, ``calibrate``, ``identify``) run on every preset only under
``RAPM_PLATFORM_CLI=all`` and on 4rrr (plus the 3-RRR for faults and calibrate)
otherwise (see ``CHEAP``, ``CHEAPEST``); everything else runs on all four presets.
``rapm learn`` and ``rapm bench`` are not platform-capable yet: their tests are strict
xfails, so they flip when fixed.
The robot (``virtual-robot`` + ``run``) is marked ``realtime`` (its own pytest process,
conftest.py).

Measured (numba cache warm, 2-core VM shared at load ~6): the non-real-time part 456 s
wall, 141 s CPU (faults 4rrr 110 s, compare 4rrr 100 s, calibrate 4rrr 46 s); the four
real-time runs 77 s wall.
"""

from __future__ import annotations

import importlib.util
import json
import os
import select
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import rapm
from rapm.cli.main import main

PRESETS = ["4rrr", "3rrr", "3prr", "4rpr"]
#: the subset the slow study commands run on by default (every chain kind but the
#: slider's and the leg's appears in the cheap commands on all four presets)
CHEAP = PRESETS if os.environ.get("RAPM_PLATFORM_CLI") == "all" else ["4rrr", "3rrr"]
#: reproduce, compare and identify behave alike on a redundant and a non-redundant
#: machine: by default they run on the 4-RRR only (the suite's time; faults and
#: calibrate keep the 3-RRR, whose outcome differs: under-actuated, nothing to calibrate)
CHEAPEST = PRESETS if os.environ.get("RAPM_PLATFORM_CLI") == "all" else ["4rrr"]
SRC = str(Path(rapm.__file__).resolve().parents[1])
ENV = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
TS = 0.002
DURATION = 0.3

#: ``rapm identify`` and ``rapm calibrate`` take a platform with branch pident
#: (rapm.identify.platform, rapm.calibration.platform): until it merges they refuse one
until_pident = pytest.mark.xfail(
    importlib.util.find_spec("rapm.identify.platform") is None
    or importlib.util.find_spec("rapm.calibration.platform") is None,
    strict=True,
    reason="until branch pident merges",
)


def _experiment(name: str, kind: str = "apd", duration: float = DURATION) -> str:
    """A small experiment on preset ``name``: a 1 cm circle about its home pose."""
    m = rapm.load_mechanism(name, task="any")
    x, y, phi = (float(v) for v in m.home)
    return f"""
[experiment]
mechanism = "{name}"
sample_time = {TS}
scenario = "ideal"
seed = 0

[trajectory]
kind = "circle"
center = [{x}, {y}, {phi}]
radius = 0.01
speed = 0.1
duration = {duration}
ramp = 0.1

[controller]
kind = "{kind}"
"""


def _write_exp(dirpath: Path, name: str, **kw) -> Path:
    p = dirpath / f"{name}.toml"
    p.write_text(_experiment(name, **kw))
    return p


def _samples(duration: float = DURATION) -> int:
    return round(duration / TS) + 1


def _n(name: str) -> int:
    return rapm.load_mechanism(name, task="any").n


def _position_and_orientation_apart(m: dict, position=5e-3, orientation=5e-2) -> None:
    """A platform run's metrics: the position's error in metres and the angle's in
    radians, both finite and non-negative, small on this ideal 1 cm circle."""
    assert m["stable"] is True
    assert 0 <= m["max_task_error_m"] < position
    assert 0 <= m["max_orientation_error_rad"] < orientation
    assert np.isfinite(m["rms_task_error_m"]) and np.isfinite(m["rms_orientation_error_rad"])


# ------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    """``rapm simulate`` on every preset once; plot and animate read its folders."""
    root = tmp_path_factory.mktemp("pcli_sim")
    outs = {}
    for name in PRESETS:
        exp = _write_exp(root, name)
        out = root / f"sim_{name}"
        rc = main(["simulate", str(exp), "--out", str(out)])
        outs[name] = (rc, exp, out)
    return outs


# ------------------------------------------------------------------- model, MJCF
@pytest.mark.parametrize("name", PRESETS)
def test_model(name, capsys):
    assert main(["model", name, "--points", "3"]) == 0
    out = capsys.readouterr().out
    assert name in out and "phi" in out.lower()
    assert "Traceback" not in out


@pytest.mark.parametrize("name", PRESETS)
def test_export_mjcf(name, tmp_path):
    mujoco = pytest.importorskip("mujoco")
    xml = tmp_path / f"{name}.xml"
    assert main(["export-mjcf", name, "-o", str(xml)]) == 0
    ET.parse(xml)  # well-formed
    model = mujoco.MjModel.from_xml_path(str(xml))
    assert model.nu == _n(name)  # one motor per actuated joint
    assert model.neq >= _n(name) - 1  # the loops closed by equalities
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)  # the assembled keyframe exists
    mujoco.mj_forward(model, data)
    assert np.all(np.isfinite(data.qacc))


# ------------------------------------------------------------------- simulate, plot, animate
@pytest.mark.parametrize("name", PRESETS)
def test_simulate(name, simulated):
    rc, _, out = simulated[name]
    assert rc == 0
    for f in ("results.npz", "runs.parquet", "metrics.json", "metrics.md", "MANIFEST.json"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    d = json.loads((out / "metrics.json").read_text())
    assert d["experiment"]["mechanism"] == name
    (m,) = d["controllers"].values()
    _position_and_orientation_apart(m)
    with np.load(out / "results.npz") as z:
        qe = next(z[k] for k in z.files if k.endswith("/qe"))
        qa = next(z[k] for k in z.files if k.endswith("/qa"))
        tau = next(z[k] for k in z.files if k.endswith("/tau"))
    assert qe.shape == (_samples(), 3)
    assert qa.shape == tau.shape == (_samples(), _n(name))


@pytest.mark.parametrize("name", PRESETS)
def test_plot(name, simulated, tmp_path):
    rc, _, out = simulated[name]
    assert rc == 0
    figs = tmp_path / "figs"
    assert main(["plot", str(out), "--out", str(figs), "--format", "svg"]) == 0
    drawn = {p.stem for p in out.glob("*.png")}  # what simulate drew (fig7: the angle)
    assert "fig7" in drawn
    svgs = {p.stem for p in figs.glob("*.svg")}
    assert svgs == drawn and all((figs / f"{s}.svg").stat().st_size > 0 for s in svgs)


@pytest.mark.parametrize("name", PRESETS)
def test_animate(name, simulated, tmp_path):
    rc, _, out = simulated[name]
    assert rc == 0
    gif = tmp_path / "a.gif"
    assert main(["animate", str(out), "--out", str(gif), "--frames", "2", "--dpi", "40"]) == 0
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames == 2


# ------------------------------------------------------------------- sweep, learn, tune
@pytest.mark.parametrize("name", PRESETS)
def test_sweep(name, tmp_path):
    exp = _write_exp(tmp_path, name)
    out = tmp_path / "sw"
    argv = ["sweep", str(exp), "--grid", "Kv=200,300", "--scenario", "ideal", "--seeds", "1"]
    argv += ["--after", "0.1"]
    assert main([*argv, "--workers", "1", "--out", str(out)]) == 0
    d = json.loads((out / "sweep.json").read_text())
    cells = d["cells"]
    assert len(cells) == 2 and all(c["n_runs"] == 1 and c["n_stable"] == 1 for c in cells)
    assert all(0 <= c["max_task_error_m_mean"] < 5e-3 for c in cells)  # the position's [m]
    import pandas as pd

    runs = pd.read_parquet(out / "runs.parquet")
    assert len(runs) == 2 and set(runs["controller.Kv"]) == {200.0, 300.0}
    assert runs["mechanism"].eq(name).all()
    # per run, the angle's error [rad] apart from the position's [m]
    assert (runs["max_orientation_error_rad"] >= runs["rms_orientation_error_rad"]).all()
    assert (runs["rms_orientation_error_rad"] >= 0).all()
    assert {f"peak_torque_Nm_{i}" for i in range(1, _n(name) + 1)} <= set(runs.columns)


@pytest.mark.xfail(
    strict=True,
    reason="sweep.json's cells aggregate the position error only (studies/sweep.py "
    "RUN_METRICS); a platform's orientation errors are per run in runs.parquet",
)
def test_sweep_cells_aggregate_the_orientation_error(tmp_path):
    exp = _write_exp(tmp_path, "4rrr")
    out = tmp_path / "sw"
    argv = ["sweep", str(exp), "--grid", "Kv=200,300", "--scenario", "ideal", "--seeds", "1"]
    assert main([*argv, "--after", "0.1", "--workers", "1", "--out", str(out)]) == 0
    (cell, _) = json.loads((out / "sweep.json").read_text())["cells"]
    assert cell["rms_orientation_error_rad_mean"] >= 0


@pytest.mark.xfail(
    strict=True,
    reason="rapm learn: ilc has a compiled kernel for point machines only (issue 22, left open)",
)
@pytest.mark.parametrize("name", PRESETS)
def test_learn(name, tmp_path):
    exp = _write_exp(tmp_path, name)
    out = tmp_path / "ilc"
    assert main(["learn", str(exp), "--trials", "2", "--out", str(out)]) == 0
    for f in ("learning_curve.csv", "learn.json", "learn.md", "feedforward.csv", "results.npz"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    d = json.loads((out / "learn.json").read_text())
    assert len(d["trials"]) == 2
    ff = np.loadtxt(out / "feedforward.csv", delimiter=",", skiprows=1, ndmin=2)
    assert ff.shape[0] == _samples() and ff.shape[1] >= _n(name)


@pytest.mark.parametrize("name", PRESETS)
def test_tune(name, tmp_path):
    from rapm.experiments.run import load_experiment

    exp = _write_exp(tmp_path, name)
    out = tmp_path / "t"
    argv = ["tune", str(exp), "--params", "Kp,Kv", "--scenario", "ideal", "--seeds", "1"]
    argv += ["--objective", "rms_orientation_error", "--heldout", "1", "--trials", "2"]
    assert main([*argv, "--after", "0.1", "--workers", "1", "--out", str(out)]) == 0
    d = json.loads((out / "tune.json").read_text())
    assert d["settings"]["objective"] == "rms_orientation_error" and d["n_trials"] == 2
    assert "platform machine" in d["platform_gains"]
    for f in ("history.csv", "report.md", "study.jsonl", "MANIFEST.json"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    tuned = load_experiment(out / "tuned.toml")  # a runnable experiment on the same machine
    assert tuned.mechanism == name


# ------------------------------------------------------------------- studies
@pytest.mark.parametrize("name", PRESETS)
def test_stability(name, tmp_path):
    out = tmp_path / "st"
    argv = ["stability", "--mechanism", name, "--R", "5", "--Ts", "2", "--map", "pinv"]
    assert main([*argv, "--out", str(out)]) == 0
    for f in ("stability.png", "stability.md", "stability.json"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f


@pytest.mark.parametrize("name", CHEAPEST)
def test_reproduce(name, tmp_path):
    out = tmp_path / "r"
    argv = ["reproduce", "--mechanism", name, "--no-ablation", "--out", str(out)]
    assert main(argv) == 0
    for f in ("fig3.png", "fig7.png", "metrics.json", "metrics.md", "results.npz"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    d = json.loads((out / "metrics.json").read_text())
    ctl = d["controllers"]
    assert len(ctl) == 3
    for m in ctl.values():  # each run reports both errors, the angle's apart
        assert "max_task_error_m" in m and "max_orientation_error_rad" in m
    # APD tracks (the transpose map with the paper's R may diverge on a platform:
    # docs/controllers.md, "On a platform"; it is reported, not hidden)
    apd = next(m for k, m in ctl.items() if k.startswith("apd"))
    _position_and_orientation_apart(apd, position=0.02, orientation=0.2)


@pytest.mark.parametrize("name", CHEAPEST)
def test_compare(name, tmp_path):
    exp = _write_exp(tmp_path, name)
    out = tmp_path / "cmp"
    argv = ["compare", "--experiment", str(exp), "--laws", "apd,computed_torque"]
    argv += ["--scenario", "ideal", "--trials", "2", "--seeds", "1", "--heldout", "2"]
    assert main([*argv, "--after", "0.1", "--workers", "1", "--out", str(out)]) == 0
    js = json.loads((out / "compare.json").read_text())
    held = js["scenarios"]["ideal"]["heldout"]
    assert {"apd tuned", "apd paper", "computed_torque tuned"} <= set(held)
    for d in held.values():
        if "infeasible" in d or not d["n_ok"]:
            continue
        assert d["rms_orientation_error"]["mean"] >= 0 and d["rms_task_error"]["mean"] >= 0
    assert (out / "compare.md").is_file() and (out / "comparison.png").is_file()


@pytest.mark.parametrize("name", CHEAP)
def test_faults(name, tmp_path):
    out = tmp_path / "f"
    assert main(["faults", "--mechanism", name, "--seeds", "2", "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"faults.md", "faults.json", "workspace_map.png", "MANIFEST.json"} <= names
    d = json.loads((out / "faults.json").read_text())
    assert d["study"]["mechanism"] == name
    n = _n(name)
    # n - 1 chains left for a 3-D task: square (4 chains, 0) or one short (3 chains, -1)
    assert d["reconfiguration"]["redundancy_left"] == n - 1 - 3
    for i in range(1, n + 1):
        assert f"actuator_lost_{i}_monitor.png" in names


@until_pident
@pytest.mark.parametrize("name", CHEAPEST)
def test_identify(name, tmp_path):
    out = tmp_path / "id"
    argv = ["identify", "--plant", "rigid", "--mechanism", name, "--scenario", "friction"]
    assert main([*argv, "--no-compare", "--out", str(out)]) == 0
    for f in ("identified.json", "excitation_log.csv", "torques.png", "MANIFEST.json"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    rep = json.loads((out / "report.json").read_text())
    c = rep["estimates_vs_truth"]
    assert c["max_abs_error_percent"] < 5.0  # estimates against the simulated truth
    m = rapm.load_mechanism(out / "identified.toml", task="any")
    assert m.task == "platform" and m.n == _n(name)
    np.testing.assert_allclose([ch.coulomb_friction for ch in m.params.chains], c["coulomb"])


@until_pident
@pytest.mark.parametrize("name", CHEAP)
def test_calibrate(name, tmp_path, capsys):
    out = tmp_path / "cal"
    argv = ["calibrate", "--plant", "rigid", "--mechanism", name, "--periods", "1"]
    rc = main([*argv, "--out", str(out)])
    if _n(name) == 3:
        # n = 3 encoders for 3 degrees of freedom: the readings carry no inconsistency,
        # so the encoders alone calibrate nothing; refused in one line, nothing written
        err = [e for e in capsys.readouterr().err.splitlines() if "compiling" not in e]
        assert rc == 2 and len(err) == 1 and err[0].startswith("rapm calibrate: error:")
        assert "calibrate nothing" in err[0] and not out.exists()
        return
    assert rc == 0
    doc = json.loads((out / "study.json").read_text())
    (m,) = doc["machines"]
    si = m["self_inconsistency_rms"]
    assert si["calibrated"] < si["nominal"]
    cal = rapm.load_mechanism(out / "calibrated_seed0_points.toml", task="any")
    assert cal.task == "platform" and cal.n == _n(name)


# ------------------------------------------------------------------- bench
@pytest.mark.xfail(strict=True, reason="rapm bench times point machines only (issue 22, left open)")
def test_bench_takes_a_platform_mechanism(capsys):
    """``rapm bench`` times the paper's point machine only: it has no --mechanism, so on
    a platform it is refused (argparse, exit 2). This test fails until it has one."""
    with pytest.raises(SystemExit) as ei:
        main(["bench", "--help"])
    assert ei.value.code == 0
    assert "--mechanism" in capsys.readouterr().out


# ------------------------------------------------------------------- the robot
SAGS = pytest.mark.xfail(
    strict=True,
    reason="the 4-RPR stands in a vertical plane and the disabled virtual robot has no "
    "brake: it sags under gravity and rapm run's start check refuses it (not at rest)",
)
ROBOT_PRESETS = [pytest.param(p, marks=SAGS) if p == "4rpr" else p for p in PRESETS]


@pytest.mark.realtime
@pytest.mark.flaky(reruns=2, reruns_delay=1)
@pytest.mark.parametrize("name", ROBOT_PRESETS)
def test_virtual_robot_and_run(name, tmp_path, capsys):
    m = rapm.load_mechanism(name, task="any")
    # the circle starts a radius above its centre (start_angle pi/2): the robot waits there
    at = ",".join(repr(float(v)) for v in m.home + np.array([0.0, 0.01, 0.0]))
    robot = subprocess.Popen(
        [sys.executable, "-m", "rapm.cli.main", "virtual-robot", name, "--port", "0",
         "--at", at, "--once", "--max-idle", "120"],
        stdout=subprocess.PIPE, text=True, env=ENV,
    )  # fmt: skip
    try:
        r, _, _ = select.select([robot.stdout], [], [], 120)
        assert r, "the virtual robot did not start"
        line = robot.stdout.readline()
        port = int(line.split("udp://127.0.0.1:")[1].split()[0])
        exp = _write_exp(tmp_path, name)
        (tmp_path / "safety.toml").write_text(
            "[safety]\nstale_samples = 10\nmax_missed = 10\ntorque_limit = 200.0\n"
            "torque_rate_limit = 1000000.0\nmax_joint_velocity = 50.0\n"
        )
        log, out = tmp_path / "log.csv", tmp_path / "out"
        code = main(["run", str(exp), "--robot", f"udp://127.0.0.1:{port}", "--log", str(log),
                     "--out", str(out), "--safety", str(tmp_path / "safety.toml"),
                     ])  # fmt: skip
        err = capsys.readouterr().err
        assert code in (0, 4), err  # 4: completed, timing beyond a bound (a shared VM)
        stats = json.loads(robot.communicate(timeout=30)[0].strip().splitlines()[-1])
        assert stats["virtual_robot"]["enabled"] == 1
    finally:
        if robot.poll() is None:
            robot.kill()
            robot.wait(10)
    d = json.loads((out / "metrics.json").read_text())
    assert d["run"]["status"] == "completed"
    (mm,) = d["controllers"].values()
    _position_and_orientation_apart(mm)
    with np.load(out / "results.npz") as z:
        qe = next(z[k] for k in z.files if k.endswith("/qe"))
    assert qe.shape == (_samples(), 3)
    assert len(log.read_text().strip().splitlines()) == _samples() + 1  # header + samples
