"""The robot path on platform machines (issue 22 item 5): the STATE's pose truth block,
the platform reading check's kernels against NumPy, the platform safety layer (start
check in m and rad, orientation, scale-aware conditioning) offline, and `rapm
virtual-robot 4rrr` + `rapm run` over UDP (marked realtime, as the other e2e tests)."""

from __future__ import annotations

import json
import math
import os
import select
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rapm.control import make_controller
from rapm.errors import RapmError
from rapm.hardware import platform_checks as PC
from rapm.hardware import protocol as P
from rapm.hardware.platform_safety import PlatformSafetyLayer, safety_layer_class
from rapm.hardware.robot import RefusedToEnable
from rapm.hardware.safety import SafetyLayer, SafetyLimits
from rapm.kinematics.platform_kernels import kinematics_into
from rapm.mechanism import load_mechanism
from rapm.simulation.loop import simulate
from rapm.simulation.rigid import RigidPlant
from rapm.trajectories import Circle

TS = 0.002


def _m(name):
    return load_mechanism(name, task="any")


def _traj(m, duration=0.4):
    return Circle(center=tuple(m.home), radius=0.02, speed=0.1, duration=duration, ramp=0.2)


def test_state_carries_a_pose():
    qa = np.array([0.1, 0.2, 0.3, 0.4])
    for qe in (np.array([0.3, 0.33, 0.05]), np.array([0.29, 0.29])):
        s = P.State(7, 123, P.ENABLED, 0, 3, 100, qa, qe, -qe)
        data = P.state(5, s)
        h = P.parse_header(data)
        assert len(data) == P.expected_size(h) == 16 + 20 + 32 + 16 * len(qe)
        back = P.parse_state(data, h)
        np.testing.assert_array_equal(back.qe, qe)
        np.testing.assert_array_equal(back.dqe, -qe)
        assert bool(h.flags & P.FLAG_POSE) == (len(qe) == 3)


@pytest.mark.parametrize("name", ["4rrr", "3rrr", "3prr", "4rpr"])
def test_platform_check_kernels_against_numpy(name):
    """The closed-form scale-aware conditioning is the SVD's; the reach margins are the
    chains' geometry (an RRR chain's annulus, a stroke)."""
    m = _m(name)
    rng = np.random.default_rng(3)
    w = m.kernel_work()
    rm = np.zeros(m.n)
    done = 0
    for _ in range(40):
        qe = m.home + rng.normal(0, [0.01, 0.01, 0.05])
        if kinematics_into(m.T, qe, w)[0] >= 0:
            continue
        try:
            ref = m.scaled_condition_number(qe)
        except RapmError:
            continue
        assert PC.scaled_condition(w.S, m.characteristic_length()) == pytest.approx(ref, rel=1e-9)
        PC.reach_margins(m.T, qe, w, rm)
        C = m.attachment_points(qe)
        for i, c in enumerate(m.params.chains):
            if c.kind == "RRR":
                d = np.hypot(*(C[i] - c.base))
                l1, l2 = c.active_length, c.passive_length
                assert rm[i] == pytest.approx(min(l1 + l2 - d, d - abs(l1 - l2)), abs=1e-12)
            else:
                q = m.inverse_kinematics(qe)[i]
                assert rm[i] <= min(q - c.stroke[0], c.stroke[1] - q) + 1e-12
                assert rm[i] > 0  # inside its stroke (and its link's reach)
        done += 1
    assert done >= 10


def test_the_layer_is_chosen_by_the_machine():
    assert safety_layer_class(_m("4rrr")) is PlatformSafetyLayer
    assert safety_layer_class(_m("shang2009")) is SafetyLayer


def _layer(m, limits=None, duration=0.4):
    traj = _traj(m, duration)
    law = make_controller("apd", m, traj, TS)
    return PlatformSafetyLayer(law, m, traj, TS, limits or SafetyLimits()), traj


def test_precheck_in_position_and_orientation():
    m = _m("4rrr")
    layer, traj = _layer(m)
    start = traj.evaluate(np.zeros(1))[0][0]
    pre = layer.precheck([m.inverse_kinematics(start)] * 20)
    assert pre["start_error_m"] < 1e-12 and pre["start_orientation_error_rad"] < 1e-12
    turned = start + np.array([0.0, 0.0, 0.05])  # 0.05 rad > start_orientation_tolerance
    with pytest.raises(RefusedToEnable, match="start_orientation_tolerance"):
        layer.precheck([m.inverse_kinematics(turned)] * 20)
    moved = start + np.array([0.004, 0.0, 0.0])  # 4 mm > start_tolerance
    with pytest.raises(RefusedToEnable, match="start_tolerance 2 mm"):
        layer.precheck([m.inverse_kinematics(moved)] * 20)


def test_orientation_trip():
    m = _m("4rrr")
    lim = SafetyLimits(max_tracking_error=1.0, max_joint_velocity=1e6, max_orientation_error=0.02)
    layer, traj = _layer(m, lim)
    q0 = layer.qa_d[0]
    layer.reset(q0)
    layer.step(0, 0.0, q0)
    qe = traj.evaluate(np.array([TS]))[0][0] + np.array([0.0, 0.0, 0.03])
    with pytest.raises(RapmError, match=r"max_orientation_error 0\.02 rad"):
        layer.step(1, TS, m.inverse_kinematics(qe))


def test_safety_layer_offline_on_4rrr_and_the_scale_aware_cap():
    """In the simulation loop the layer passes an ideal 4-RRR run; a cap below the
    path's scale-aware conditioning trips it at once, naming the measure."""
    m = _m("4rrr")
    layer, traj = _layer(m)
    r = simulate(RigidPlant(m), layer, traj, m, TS)
    assert r.stable, r.failure
    assert float(np.sqrt(np.mean(np.sum(r.e_task[:, :2] ** 2, axis=1)))) < 1e-4
    c = m.scaled_condition_number(traj.evaluate(np.zeros(1))[0][0])
    layer, traj = _layer(m, SafetyLimits(max_condition=0.99 * c))
    r = simulate(RigidPlant(m), layer, traj, m, TS)
    assert not r.stable and "scale-aware cond(S)" in r.failure


@pytest.mark.realtime
@pytest.mark.flaky(reruns=2, reruns_delay=1)
def test_mock_robot_runs_a_platform_in_process():
    """The in-process mock robot on a platform preset, through the runner and the
    platform safety layer: the run completes and its series are 3-D poses."""
    from rapm.hardware.mock import MockRobot
    from rapm.hardware.runner import COMPLETED, run_on_robot

    m = _m("4rrr")
    traj = _traj(m, 0.3)
    start = traj.evaluate(np.zeros(1))[0][0]
    law = make_controller("apd", m, traj, TS)
    lim = SafetyLimits(stale_samples=10, max_missed=10, torque_limit=200.0)
    hr = run_on_robot(MockRobot(mechanism="4rrr", at=start), law, m, traj, TS, 0.3, lim)
    assert hr.status == COMPLETED, hr.reason
    assert hr.truth and hr.result.qe.shape == (151, 3)
    assert np.max(np.abs(hr.result.e_task[:, 2])) < 0.01  # the orientation held [rad]


# ------------------------------------------------------------- over UDP, real time
SRC = str(Path(__file__).resolve().parents[1] / "src")
ENV = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
RUNNER_CPU_ID, ROBOT_CPU_ID = (0, 1) if len(os.sched_getaffinity(0)) >= 2 else (None, None)
EXPERIMENT = """
[experiment]
mechanism = "4rrr"
sample_time = 0.002
scenario = "ideal"
duration = 0.6
[trajectory]
kind = "circle"
center = [0.3, 0.3, 0.0]
radius = 0.03
speed = 0.15
duration = 0.6
ramp = 0.2
[controller]
kind = "apd"
"""
#: As tests/test_hardware_e2e.py: tolerate the shared VM's stalls of 2-10 ms.
TOLERANT = """[safety]
stale_samples = 10
max_missed = 10
torque_limit = 200.0
torque_rate_limit = 1000000.0
max_joint_velocity = 50.0
"""


@pytest.mark.realtime
@pytest.mark.flaky(reruns=2, reruns_delay=1)
def test_virtual_robot_and_run_on_4rrr(tmp_path, capsys):
    from rapm.cli.main import main
    from rapm.identify.logs import read_log

    cpu = [] if ROBOT_CPU_ID is None else ["--cpu", str(ROBOT_CPU_ID)]
    robot = subprocess.Popen(
        [sys.executable, "-m", "rapm.cli.main", "virtual-robot", "4rrr", "--port", "0",
         "--at", "0.3,0.33,0", "--once", "--max-idle", "120", *cpu],
        stdout=subprocess.PIPE, text=True, env=ENV,
    )  # fmt: skip
    try:
        r, _, _ = select.select([robot.stdout], [], [], 120)
        assert r, "the virtual robot did not start"
        line = robot.stdout.readline()
        assert "(m, m, rad)" in line
        port = int(line.split("udp://127.0.0.1:")[1].split()[0])
        exp = tmp_path / "exp.toml"
        exp.write_text(EXPERIMENT)
        (tmp_path / "safety.toml").write_text(TOLERANT)
        log, out = tmp_path / "log.csv", tmp_path / "out"
        runner_cpu = [] if RUNNER_CPU_ID is None else ["--cpu", str(RUNNER_CPU_ID)]
        code = main(["run", str(exp), "--robot", f"udp://127.0.0.1:{port}", "--log", str(log),
                     "--out", str(out), "--safety", str(tmp_path / "safety.toml"),
                     *runner_cpu])  # fmt: skip
        err = capsys.readouterr().err
        assert code in (0, 4), err  # 4: completed, timing beyond a bound (a shared VM)
        stats = json.loads(robot.communicate(timeout=30)[0].strip().splitlines()[-1])
        assert stats["virtual_robot"]["enabled"] == 1
        assert stats["virtual_robot"]["timeouts"] == 0  # disabled by the runner
    finally:
        if robot.poll() is None:
            robot.kill()
            robot.wait(10)
    lg = read_log(log, 4)
    assert len(lg) == 301 and np.allclose(np.diff(lg.t), TS)
    m = json.loads((out / "metrics.json").read_text())
    assert m["run"]["status"] == "completed"
    assert m["precheck"]["start_orientation_error_rad"] < 1e-9
    apd = m["controllers"]["apd"]
    assert apd["rms_task_error_m"] < 1e-3 and apd["max_orientation_error_rad"] < 0.01
    z = np.load(out / "results.npz")
    qe, qa = z["apd/qe"], z["apd/qa"]
    assert qe.shape == (301, 3)  # the robot's true pose, sent in the STATE's pose block
    # the readings are the true pose's IK (ideal encoders): the pose block and the joint
    # readings of every STATE agree
    model = _m("4rrr")
    ik = np.array([model.inverse_kinematics(p) for p in qe])
    d = qa - ik
    assert np.max(np.abs(np.arctan2(np.sin(d), np.cos(d)))) < 1e-9
    assert math.isclose(float(np.max(np.abs(lg.qa - qa))), 0.0, abs_tol=1e-12)
