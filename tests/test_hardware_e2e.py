"""End to end across a process boundary: `rapm virtual-robot` in a child process, the
runner here or as `rapm run`, over UDP on 127.0.0.1 (free ports), short runs.

Every child is bounded: the robot exits after its session (--once) or after 120 s
without a runner (a runner may first compile its law for tens of seconds on a cold
cache), and every wait has a timeout.
"""

import json
import os
import select
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from rapm.cli.main import main
from rapm.control import make_controller
from rapm.hardware.log import SampleLog
from rapm.hardware.robot import RefusedToEnable, RobotError
from rapm.hardware.runner import COMPLETED, TRIPPED, RunnerOptions, run_on_robot
from rapm.hardware.safety import SafetyLimits
from rapm.hardware.udp import UdpRobot
from rapm.identify.logs import read_log
from rapm.mechanism import load_mechanism
from rapm.trajectories import Circle

#: These runs are real time across two processes on a shared VM, whose scheduler stalls
#: of 2-10 ms (measured: BENCHMARKS.md, "Hardware path") can trip a watchdog by chance.
#: A test is retried twice after a failure: a stall does not repeat three times in a row,
#: a defect does. `make test` runs them in a pytest process of their own (marker
#: ``realtime``), after the rest: a process that has done the rest of the suite (drawn
#: animations, compiled hundreds of kernels) stalls a real-time loop more often than a
#: fresh one, as a `rapm run` is.
pytestmark = [pytest.mark.flaky(reruns=2, reruns_delay=1), pytest.mark.realtime]

TS = 0.002
#: Runner and robot pinned to CPUs of their own where there are two: two SCHED_FIFO
#: processes of ~50 % CPU each that the scheduler puts on one CPU exhaust its real-time
#: budget (sched_rt_runtime_us, 95 % of each second) and are throttled for ~50 ms at once
#: (measured on this 2-core VM), as a real robot on its own controller never is.
RUNNER_CPU_ID, ROBOT_CPU_ID = (0, 1) if len(os.sched_getaffinity(0)) >= 2 else (None, None)
RUNNER_CPU = [] if RUNNER_CPU_ID is None else ["--cpu", str(RUNNER_CPU_ID)]
ROBOT_CPU = [] if ROBOT_CPU_ID is None else ["--cpu", str(ROBOT_CPU_ID)]
SRC = str(Path(__file__).resolve().parents[1] / "src")
ENV = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
EXPERIMENT = """
[experiment]
mechanism = "shang2009"
duration = {duration}
sample_time = 0.002
scenario = "ideal"
[trajectory]
kind = "circle"
duration = {duration}
[controller]
kind = "coordination"
map = "pinv"
"""


def rapm(*args, **kw):
    return [sys.executable, "-m", "rapm.cli.main", *map(str, args)]


class Robot:
    """A `rapm virtual-robot` child at the paper's start point."""

    def __init__(self, *extra):
        self.proc = subprocess.Popen(
            rapm("virtual-robot", "shang2009", "--port", 0, "--at", "0.29,0.29", "--once",
                 "--max-idle", 120, *ROBOT_CPU, *extra),
            stdout=subprocess.PIPE, text=True, env=ENV,
        )  # fmt: skip
        r, _, _ = select.select([self.proc.stdout], [], [], 120)
        assert r, "the virtual robot did not start"
        line = self.proc.stdout.readline()
        self.port = int(line.split("udp://127.0.0.1:")[1].split()[0])
        self.url = f"udp://127.0.0.1:{self.port}"

    def stats(self) -> dict:
        out, _ = self.proc.communicate(timeout=30)
        return json.loads(out.strip().splitlines()[-1])["virtual_robot"]

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)


@pytest.fixture
def robot_factory():
    made = []

    def make(*extra):
        r = Robot(*extra)
        made.append(r)
        return r

    yield make
    for r in made:
        r.kill()


@pytest.fixture(scope="module")
def model():
    return load_mechanism("shang2009")


def drive(url, model, duration=0.3, limits=None, log=None, options=None, robot=None):
    options = options or RunnerOptions()
    if options.cpu is None:
        options = replace(options, cpu=RUNNER_CPU_ID)
    traj = Circle(duration=duration)
    law = make_controller("coordination", model, traj, TS, map="pinv")
    robot = robot if robot is not None else UdpRobot(url, TS)
    return run_on_robot(robot, law, model, traj, TS, duration, limits, log=log, options=options)


#: This shared 2-core VM stalls processes for 2-10 ms now and then, also under
#: SCHED_FIFO (measured, BENCHMARKS.md). Tests that are about something else than the
#: watchdogs and must complete tolerate 20 ms of stall (and the law's torques after one);
#: the dead-robot test keeps the default watchdog (3 samples).
TOLERANT_LIMITS = SafetyLimits(
    stale_samples=10,
    max_missed=10,
    torque_limit=200.0,
    torque_rate_limit=1e6,
    max_joint_velocity=50.0,
)
TOLERANT = "[safety]\n" + "".join(
    f"{k} = {getattr(TOLERANT_LIMITS, k)!r}\n"
    for k in (
        "stale_samples",
        "max_missed",
        "torque_limit",
        "torque_rate_limit",
        "max_joint_velocity",
    )
)


def test_run_cli_completes_and_its_log_identifies(robot_factory, tmp_path, capsys):
    robot = robot_factory()
    exp = tmp_path / "exp.toml"
    exp.write_text(EXPERIMENT.format(duration=1.4))  # identify: every joint both ways
    (tmp_path / "safety.toml").write_text(TOLERANT)
    log, out = tmp_path / "log.csv", tmp_path / "out"
    # the CLI in this process (the robot is the other one): `rapm run`, then `rapm identify`
    code = main(["run", str(exp), "--robot", robot.url, "--log", str(log), "--out", str(out),
                 "--safety", str(tmp_path / "safety.toml"), *RUNNER_CPU])  # fmt: skip
    err = capsys.readouterr().err
    # 0, or 4: completed with the timing beyond a documented bound, which this shared VM
    # produces on its own now and then (one missed deadline in 701 is 0.14 % > 0.1 %;
    # loopback datagrams held ~1 ms in the kernel's deferred softirq under load: measured
    # with the robot's own time stamps on the same clock); said so on the summary line
    assert code in (0, 4), err
    assert code == 0 or "timing out of bounds" in err, err
    st = robot.stats()
    assert st["enabled"] == 1 and st["timeouts"] == 0  # disabled by the runner, not the watchdog
    lg = read_log(log, 3)
    assert len(lg) == 701 and np.allclose(np.diff(lg.t), TS)
    m = json.loads((out / "metrics.json").read_text())
    assert m["run"]["status"] == "completed"
    assert m["run"]["timing_within_bounds"] is (code == 0)
    tm = json.loads((out / "timing.json").read_text())["timing"]
    assert tm["samples"] == 701 and "p99" in tm["latency_us"]
    for f in ("fig3.png", "fig4.png", "timing.png", "results.npz", "metrics.md"):
        assert (out / f).is_file()
    code = main(["identify", "--log", str(log), "--mechanism", "shang2009",
                 "--out", str(tmp_path / "id")])  # fmt: skip
    assert code == 0
    assert (tmp_path / "id" / "identified.json").is_file()


def test_robot_killed_mid_run_stops_within_3_samples(robot_factory, model, tmp_path):
    robot = robot_factory("--die-after", 0.15)
    with SampleLog(tmp_path / "log.csv", 3) as log:
        hr = drive(robot.url, model, duration=0.5, log=log)
    assert robot.proc.wait(30) == 3  # it died
    assert hr.status == TRIPPED and "stale encoders" in hr.reason
    fresh = hr.timing["fresh"].astype(bool)
    last_fresh = int(np.flatnonzero(fresh)[-1])
    trip_k = int(hr.reason.split("(sample ")[1].split(",")[0])
    assert trip_k - last_fresh <= 3
    # the log is kept and readable to the last sample
    lg = read_log(tmp_path / "log.csv", 3, min_samples=50)
    assert len(lg) == len(hr.result.t) >= 50


@pytest.mark.parametrize(
    "fault",
    [("--drop", 0.05, "--duplicate", 0.2, "--reorder", 0.1), ("--delay", 0.3, "--jitter", 0.05)],
    ids=["drop-duplicate-reorder", "delay"],
)
def test_impaired_link_still_completes(robot_factory, model, fault):
    """Faults on both directions of the link (robot-side impairment of what it sends and
    of what it receives)."""
    robot = robot_factory(*fault, "--fault-seed", 1)
    hr = drive(robot.url, model, duration=0.3, limits=TOLERANT_LIMITS)
    st = robot.stats()
    assert hr.status == COMPLETED, hr.reason
    assert np.max(np.linalg.norm(hr.result.e_task, axis=1)) < 5e-3
    if fault[0] == "--delay":  # both ways: the robot sees >= 0.6 ms from its tick to a command
        assert np.nanmedian(hr.timing["robot_latency"]) > 0.6e6
        return
    for counted in ("dropped", "duplicated", "reordered"):
        assert st["link_out"][counted] > 0 and st["link_in"][counted] > 0, counted
    # repeated or overtaken datagrams were ignored on both sides ...
    assert hr.link["stale_or_duplicate"] > 0 and st["commands_ignored"] > 1
    # ... and missing readings were extrapolated
    assert np.sum(hr.timing["fresh"] == 0) > 0


def test_frozen_encoder_trips(robot_factory, model):
    robot = robot_factory("--freeze", "1@0.1")
    hr = drive(robot.url, model, duration=0.4, limits=TOLERANT_LIMITS)
    assert hr.status == TRIPPED
    assert "frozen encoder 1" in hr.reason or "encoder inconsistency" in hr.reason
    assert hr.result.t[-1] < 0.2
    assert robot.stats()["timeouts"] == 0


def test_torque_limit_trip_exits_3_with_torques_zeroed(robot_factory, tmp_path, capsys):
    robot = robot_factory()
    exp = tmp_path / "exp.toml"
    exp.write_text(EXPERIMENT.format(duration=0.3))
    code = main(["run", str(exp), "--robot", robot.url, "--torque-limit", "2",
                 "--out", str(tmp_path / "o"), "--no-figures", *RUNNER_CPU])  # fmt: skip
    assert code == 3
    assert "torque limit" in capsys.readouterr().err
    st = robot.stats()
    assert st["enabled"] == 1 and st["timeouts"] == 0
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert m["run"]["status"] == "tripped"


def test_readings_not_matching_the_mechanism_are_refused_before_enabling(robot_factory, model):
    robot = robot_factory("--offset", "2=0.05")  # a wrong encoder offset
    with pytest.raises(RefusedToEnable, match="do not match the mechanism file"):
        drive(robot.url, model)
    assert robot.stats()["enabled"] == 0


def test_second_runner_refused_and_sigterm_stops_safely(robot_factory, tmp_path, capsys):
    robot = robot_factory()
    exp = tmp_path / "exp.toml"
    exp.write_text(EXPERIMENT.format(duration=20.0))
    (tmp_path / "safety.toml").write_text(TOLERANT)
    log = tmp_path / "log.csv"
    first = subprocess.Popen(
        rapm("run", exp, "--robot", robot.url, "--log", log, "--out", tmp_path / "o",
             "--no-figures", "--safety", tmp_path / "safety.toml", *RUNNER_CPU),
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=ENV,
    )  # fmt: skip
    try:
        t0 = time.monotonic()
        while (
            not log.exists() or log.read_text().count("\n") < 150
        ) and time.monotonic() - t0 < 120:
            assert first.poll() is None, first.stderr.read()
            time.sleep(0.05)
        # a second `rapm run` on the same robot: refused, nothing enabled, exit 2
        code = main(["run", str(exp), "--robot", robot.url, "--out", str(tmp_path / "o2")])
        assert code == 2
        assert "owned by another runner" in capsys.readouterr().err
        second = UdpRobot(robot.url, TS)  # and at the protocol level
        with pytest.raises(RobotError, match="owned by another runner"):
            second.connect()
        second.sock.close()
        first.send_signal(signal.SIGTERM)
        _, err = first.communicate(timeout=60)
    finally:
        if first.poll() is None:
            first.kill()
    assert first.returncode == 143, err
    assert "interrupted by SIGTERM" in err
    st = robot.stats()
    assert st["refused"] == 2 and st["timeouts"] == 0
    text = log.read_text()
    assert text.endswith("\n")  # complete to the last sample
    lg = read_log(log, 3)
    assert 149 <= len(lg) < 10000


def test_runner_follows_a_drifting_robot_clock(robot_factory, model):
    """A robot whose crystal is 2500 ppm slow drifts 5 us per sample: one sample (2 ms)
    over 0.8 s, more than the runner's 0.4-sample wait for a reading."""
    robot = robot_factory("--clock-ppm", 2500)
    hr = drive(robot.url, model, duration=0.8, limits=TOLERANT_LIMITS,
               options=RunnerOptions(track_phase=True))  # fmt: skip
    assert hr.status == COMPLETED, hr.reason
    # the share of the last 100 samples whose reading was older than their tick
    assert np.mean(hr.timing["behind"][-100:] > 0) < 0.1
    # and the readings still arrive at the deadlines, as at the start
    assert abs(np.nanmedian(hr.timing["arrival"][-100:])) < 0.1 * TS * 1e9
