"""The link's faults end to end, across a process boundary (issue 24): `rapm run` in a
child process against a scripted robot in this one (a WELCOME with a NaN torque limit,
a robot that never enables, forged and malformed datagrams), and the runner against
`rapm virtual-robot` children with tick, clock, delay and key faults.

What is judged is safety, not tight timing (the machine is shared): refusals before
ENABLE (exit 2, no log, no result folder, no torque), trips after it (no torque after
the trip), and the counters that say what was seen.
"""

import json
import math
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from rapm.hardware import protocol as P
from rapm.hardware.robot import RefusedToEnable, RobotError
from rapm.hardware.runner import COMPLETED, TRIPPED
from rapm.hardware.udp import UdpRobot
from rapm.mechanism import load_mechanism

sys.path.insert(0, str(Path(__file__).parent))
from test_hardware_e2e import (
    ENV,
    EXPERIMENT,
    RUNNER_CPU,
    TOLERANT,
    TOLERANT_LIMITS,
    TS,
    drive,
    rapm,
    robot_factory,  # noqa: F401  (a fixture)
)

pytestmark = [pytest.mark.flaky(reruns=2, reruns_delay=1), pytest.mark.realtime]


@pytest.fixture(scope="module")
def model():
    return load_mechanism("shang2009")


class ScriptedRobot:
    """A robot side written from docs/hardware.md, in a thread of this process, that
    misbehaves on purpose: ``torque_limit`` declared in its WELCOME, ``enables`` or not,
    ``state_n`` joints in its STATEs, ``pad`` extra bytes per STATE, ``forge``: a second
    socket sends STATEs with the session and absurd readings. Records every message."""

    def __init__(self, qa, torque_limit=20.0, enables=True, state_n=3, pad=0, forge=False):
        self.qa = np.asarray(qa, float)
        self.lim = torque_limit
        self.enables, self.state_n, self.pad, self.forge = enables, state_n, pad, forge
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.0005)
        self.forger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.forger.bind(("127.0.0.1", 0))
        self.url = f"udp://127.0.0.1:{self.sock.getsockname()[1]}"
        self.got: list[int] = []
        self.torques: list[np.ndarray] = []
        self.owner, self.session, self.mode = None, 0, P.DISABLED
        self._stop = False
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        t0 = time.perf_counter_ns()
        j = 0
        while not self._stop:
            due = t0 + j * 2_000_000
            while time.perf_counter_ns() < due:
                try:
                    data, addr = self.sock.recvfrom(4096)
                except (TimeoutError, BlockingIOError):
                    continue
                self._handle(data, addr)
            if self.owner is not None:
                s = P.State(j + 1, due, self.mode, 0, 0, -1, self.qa[: self.state_n].copy()
                            if self.state_n <= 3 else np.r_[self.qa, 0.0])  # fmt: skip
                self.sock.sendto(P.state(self.session, s) + b"\0" * self.pad, self.owner)
                if self.forge:
                    bad = P.State(j + 1, due, self.mode, 0, 0, -1, self.qa + 0.5 * (j % 2))
                    self.forger.sendto(P.state(self.session, bad), self.owner)
            j += 1

    def _handle(self, data, addr):
        h = P.parse_header(data)
        self.got.append(h.type)
        if h.type == P.HELLO:
            self.owner, self.session = addr, 12345
            w = P.Welcome(P.OK, 12345, 3, 2_000_000, 10_000_000, "scripted",
                          (20.0, self.lim, 20.0))  # fmt: skip
            self.sock.sendto(P.welcome(w, h.seq), addr)
        elif h.type == P.ENABLE and self.enables:
            self.mode = P.ENABLED
        elif h.type == P.COMMAND:
            self.torques.append(P.parse_command(data, h)[1])

    def close(self):
        self._stop = True
        self.thread.join(5)
        self.sock.close()
        self.forger.close()


@pytest.fixture
def scripted(model):
    made = []

    def make(**kw):
        r = ScriptedRobot(model.inverse_kinematics([0.29, 0.29]), **kw)
        made.append(r)
        return r

    yield make
    for r in made:
        r.close()


def run_cli(tmp_path, url, *extra, duration=0.3):
    exp = tmp_path / "exp.toml"
    exp.write_text(EXPERIMENT.format(duration=duration))
    (tmp_path / "safety.toml").write_text(TOLERANT)
    p = subprocess.run(
        rapm("run", exp, "--robot", url, "--log", tmp_path / "log.csv", "--out",
             tmp_path / "out", "--no-figures", "--safety", tmp_path / "safety.toml",
             *RUNNER_CPU, *extra),
        capture_output=True, text=True, env=ENV, timeout=300,
    )  # fmt: skip
    err = [e for e in p.stderr.splitlines() if "compiling" not in e]
    return p.returncode, err


@pytest.mark.parametrize("limit", [math.nan, -1.0])
def test_a_welcome_with_a_nan_or_negative_torque_limit_is_refused(scripted, tmp_path, limit):
    robot = scripted(torque_limit=limit)
    code, err = run_cli(tmp_path, robot.url)
    assert code == 2, err
    assert len(err) == 1 and "torque limit" in err[0] and "joint 2" in err[0], err
    assert P.ENABLE not in robot.got
    assert all(np.all(t == 0) for t in robot.torques)  # the stop sequence's zero command only
    assert not (tmp_path / "log.csv").exists() and not (tmp_path / "out").exists()


def test_a_robot_that_never_enables_exits_2_with_nothing_written(scripted, tmp_path):
    robot = scripted(enables=False)
    code, err = run_cli(tmp_path, robot.url)
    assert code == 2, err
    assert len(err) == 1 and "did not confirm ENABLE" in err[0], err
    assert P.ENABLE in robot.got
    assert all(np.all(t == 0) for t in robot.torques)  # at most the stop's zero command
    assert not (tmp_path / "log.csv").exists() and not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "kw, needle", [({"state_n": 2}, "n = 2"), ({"pad": 8}, "expected 60")], ids=["n", "long"]
)
def test_a_malformed_state_is_refused_before_enable(scripted, tmp_path, kw, needle):
    robot = scripted(**kw)
    code, err = run_cli(tmp_path, robot.url)
    assert code == 2, err
    assert len(err) == 1 and "malformed STATE" in err[0] and needle in err[0], err
    assert P.ENABLE not in robot.got
    assert not (tmp_path / "log.csv").exists()


def test_forged_states_from_another_port_are_ignored(scripted, model):
    """With the session in plaintext, a forger sends absurd readings (0.5 rad off every
    other tick): they are not read, so the checks before ENABLE pass on the real ones."""
    robot = scripted(forge=True, enables=False)
    with pytest.raises(RefusedToEnable, match="did not confirm ENABLE") as exc:
        drive(robot.url, model)
    assert P.ENABLE in robot.got  # the pre-enable checks passed: forged readings not used
    assert "not at rest" not in str(exc.value)


# ------------------------------------------------------------- the virtual robot's faults
def test_a_sequence_jump_trips_and_no_torque_follows(robot_factory, model):  # noqa: F811
    robot = robot_factory("--tick-fault-at", 0.1, "--seq-jump", 1000)
    hr = drive(robot.url, model, duration=0.4, limits=TOLERANT_LIMITS)
    st = robot.stats()
    assert hr.status == TRIPPED and "sequence jump" in hr.reason, hr.reason
    assert 0.09 < hr.result.t[-1] < 0.13
    assert st["timeouts"] == 0  # disabled by the runner, not by its watchdog


@pytest.mark.parametrize("kind", ["freeze", "back"])
def test_a_frozen_or_backward_robot_clock_trips(robot_factory, model, kind):  # noqa: F811
    robot = robot_factory("--tick-fault-at", 0.1, "--clock-fault", kind)
    hr = drive(robot.url, model, duration=0.4, limits=TOLERANT_LIMITS)
    assert hr.status == TRIPPED, hr.reason
    want = "robot clock frozen" if kind == "freeze" else "robot clock running backward"
    assert want in hr.reason
    assert hr.result.t[-1] < 0.13
    assert robot.stats()["timeouts"] == 0


def test_a_phase_slip_is_realigned_and_counted(robot_factory, model):  # noqa: F811
    """The robot's tick grid moves 0.7 T_s later once (a robot re-basing its timer):
    the runner's deadlines are then early, every reading arrives after the 0.4 T_s
    window; the runner re-aligns and the law gets each tick's own reading again."""
    robot = robot_factory("--tick-fault-at", 0.1, "--phase-step", 0.7)
    hr = drive(robot.url, model, duration=0.4, limits=TOLERANT_LIMITS)
    assert hr.status == COMPLETED, hr.reason
    rep = hr.timing_report()
    assert rep["slips"] >= 1
    k_slip = int(np.flatnonzero(hr.timing["slip"] > 0)[0])
    assert k_slip >= 45  # not before the robot's step at 0.1 s (sample 50)
    # after the slip, the readings used are those of their own tick again
    assert np.mean(hr.timing["behind"][k_slip + 5 :] == 0) > 0.9
    assert not hr.verdict()["within_bounds"]  # a slip is reported as a timing verdict


def test_a_link_5_ms_late_is_refused_before_enable(robot_factory, model):  # noqa: F811
    robot = robot_factory("--delay", 5)
    with pytest.raises(RefusedToEnable, match="the link is too slow"):
        drive(robot.url, model)
    assert robot.stats()["enabled"] == 0


def test_authenticated_link_runs_and_a_wrong_key_is_never_answered(
    robot_factory,  # noqa: F811
    model,
    tmp_path,
):
    key = tmp_path / "link.key"
    key.write_bytes(os.urandom(32))
    robot = robot_factory("--key", key)
    wrong = UdpRobot(robot.url, TS, key=os.urandom(32), connect_timeout=0.3)
    with pytest.raises(RobotError, match="did not answer"):
        wrong.connect()
    wrong.close()
    plain = UdpRobot(robot.url, TS, connect_timeout=0.3)
    with pytest.raises(RobotError, match="did not answer"):
        plain.connect()
    plain.close()
    hr = drive(robot.url, model, duration=0.3, limits=TOLERANT_LIMITS,
               robot=UdpRobot(robot.url, TS, key=P.load_key(key)))  # fmt: skip
    st = robot.stats()
    assert hr.status == COMPLETED, hr.reason
    assert st["bad_datagrams"] >= 2  # the HELLOs without the key
    assert hr.link["unauthenticated"] == 0


def test_bad_version_is_answered(robot_factory):  # noqa: F811
    robot = robot_factory()
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.settimeout(2.0)
    hello = bytearray(P.hello(0, 77))
    hello[4] = 2  # version 2
    s.sendto(bytes(hello), ("127.0.0.1", robot.port))
    data, _ = s.recvfrom(4096)
    s.close()
    w = P.parse_welcome(data)
    assert w.status == P.BAD_VERSION and w.session == 0
    assert P.parse_header(data).seq == 77
    robot.kill()


def test_run_cli_reports_the_timing_verdict(robot_factory, tmp_path):  # noqa: F811
    robot = robot_factory("--tick-fault-at", 0.1, "--phase-step", 0.7)
    code, err = run_cli(tmp_path, robot.url)
    assert code == 4, err
    assert "timing out of bounds" in err[-1] and "phase slips" in err[-1], err
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["run"]["timing_within_bounds"] is False
    assert m["timing"]["slips"] >= 1
    assert (tmp_path / "log.csv").exists()


def test_a_python_adapter_runs_from_the_cli_and_the_python_path_writes_the_same(tmp_path):
    """`--robot rapm.hardware.mock:MockRobot` (the documented mock robot), and the same
    run from Python: run_on_robot, then write_run, the function `rapm run` writes with."""
    from rapm.cli.cmd_run import write_run
    from rapm.cli.main import main
    from rapm.control import make_controller
    from rapm.experiments.run import load_experiment
    from rapm.hardware.mock import MockRobot
    from rapm.hardware.runner import run_on_robot
    from rapm.hardware.safety import load_limits

    exp_path = tmp_path / "exp.toml"
    exp_path.write_text(EXPERIMENT.format(duration=0.3))
    (tmp_path / "safety.toml").write_text(TOLERANT)
    code = main(["run", str(exp_path), "--robot", "rapm.hardware.mock:MockRobot", "--out",
                 str(tmp_path / "cli"), "--no-figures", "--safety", str(tmp_path / "safety.toml"),
                 "--log", str(tmp_path / "log.csv"), *RUNNER_CPU])  # fmt: skip
    assert code in (0, 4)
    cli = json.loads((tmp_path / "cli" / "metrics.json").read_text())
    assert cli["run"]["status"] == "completed"
    # the run log as written is a calibration log (issue 24.8: refused for its rt_ columns)
    assert main(["calibrate", "--log", str(tmp_path / "log.csv"), "--mechanism", "shang2009",
                 "--out", str(tmp_path / "cal")]) == 0  # fmt: skip
    assert (tmp_path / "cal" / "calibration.json").is_file()

    exp = load_experiment(exp_path)
    model = load_mechanism("shang2009")
    law = make_controller(exp.controller, model, exp.trajectory, TS, **exp.controller_options)
    hr = run_on_robot(MockRobot(period=TS), law, model, exp.trajectory, TS, 0.3,
                      load_limits(tmp_path / "safety.toml"))  # fmt: skip
    assert hr.status == COMPLETED, hr.reason
    write_run(tmp_path / "py", exp, model, hr, "exp.toml", "mock", figures=False)
    py = json.loads((tmp_path / "py" / "metrics.json").read_text())
    assert py.keys() == cli.keys() and py["timing"].keys() == cli["timing"].keys()
    assert (tmp_path / "py" / "timing.json").is_file()
    # tracking on the mock's rigid plant, ideal: the same machine the law was designed for
    assert np.max(np.linalg.norm(hr.result.e_task, axis=1)) < 5e-3


def _wait_drive(robot, want, timeout=0.5):
    seen = []
    deadline = time.perf_counter_ns() + int(timeout * 1e9)
    while time.perf_counter_ns() < deadline:
        r = robot.read(time.perf_counter_ns() + 4_000_000)
        if r is not None:
            seen.append(r.drive)
            if r.drive == want:
                return r
        robot.ping()
    raise AssertionError(f"no {P.DRIVE_NAMES[want]}: saw {[P.DRIVE_NAMES[d] for d in seen]}")


def test_the_virtual_robots_drive_state_machine(robot_factory):  # noqa: F811
    """CiA 402-style bring-up, a command the state does not allow (ignored), the
    watchdog's fault, fault reset, quick stop: driven message by message."""
    vr = robot_factory()
    u = UdpRobot(vr.url, TS)
    try:
        u.connect()
        r = _wait_drive(u, P.SWITCH_ON_DISABLED)
        assert r.mode == P.DISABLED
        u._send(P.control(u.session, P.ENABLE_OPERATION))  # not allowed from here
        time.sleep(0.02)
        assert _wait_drive(u, P.SWITCH_ON_DISABLED).mode == P.DISABLED
        for cmd, want in ((P.SHUTDOWN, P.READY_TO_SWITCH_ON), (P.SWITCH_ON, P.SWITCHED_ON),
                          (P.ENABLE_OPERATION, P.OPERATION_ENABLED)):  # fmt: skip
            u._send(P.control(u.session, cmd))
            r = _wait_drive(u, want)
        assert r.mode == P.ENABLED
        r = _wait_drive(u, P.FAULT_STATE)  # no command: the watchdog
        assert r.fault == P.COMMAND_TIMEOUT and r.mode == P.FAULT
        assert u.fault_reset() is not None  # back to switch on disabled, fault cleared
        assert _wait_drive(u, P.SWITCH_ON_DISABLED).fault == P.NO_FAULT
        u.enable(1.0)
        assert u.bring_up[-3:] == ["ready to switch on", "switched on", "operation enabled"]
        u.quick_stop()
        assert _wait_drive(u, P.SWITCH_ON_DISABLED).mode == P.DISABLED
    finally:
        u.close()
    st = vr.stats()
    assert st["controls_ignored"] >= 1 and st["timeouts"] == 1 and st["enabled"] == 2


def test_the_runner_brings_the_drives_up_through_the_state_machine(robot_factory, model):  # noqa: F811
    robot = robot_factory()
    hr = drive(robot.url, model, duration=0.1, limits=TOLERANT_LIMITS)
    assert hr.status == COMPLETED, hr.reason
    b = hr.robot["bring_up"]
    assert b[-3:] == ["ready to switch on", "switched on", "operation enabled"], b
    assert robot.stats()["timeouts"] == 0


def test_a_link_that_becomes_late_during_the_run_stops_it(robot_factory, model):  # noqa: F811
    """From 0.1 s every STATE leaves 6 ms (3 periods) after its tick: the readings are
    old however new their sequence. Either the stale watchdog or, after the runner
    re-aligned to the late arrivals, the robot-measured latency of the commands (> 2.5
    T_s, 10 in a row) stops the run, within 0.1 s of the change."""
    robot = robot_factory("--tick-fault-at", 0.1, "--late", 6)
    hr = drive(robot.url, model, duration=0.6, limits=TOLERANT_LIMITS)
    assert hr.status == TRIPPED, hr.reason
    assert "stale encoders" in hr.reason or "late link" in hr.reason, hr.reason
    assert hr.result.t[-1] < 0.2
    assert robot.stats()["timeouts"] == 0  # stopped by the runner, not the robot's watchdog
