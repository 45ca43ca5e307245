"""`rapm run` and `rapm virtual-robot` refuse bad arguments before anything is contacted or
written (issue 25, item 1): exit 2, one line naming the field, no datagram sent to the
robot's address, no log, no result folder."""

import math
import os
import select
import socket

import pytest

from rapm.cli.main import main

EXPERIMENT = """
[experiment]
mechanism = "shang2009"
duration = 0.2
sample_time = 0.002
[trajectory]
kind = "circle"
duration = 0.2
[controller]
kind = "pd"
"""


@pytest.fixture
def listener():
    """A UDP socket where the robot would be: whatever `rapm run` sends arrives here."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    yield s, f"udp://127.0.0.1:{s.getsockname()[1]}"
    s.close()


def _one_line_error(capsys, cmd, *needles):
    err = capsys.readouterr().err.strip().splitlines()
    err = [e for e in err if "compiling numeric kernels" not in e]
    assert len(err) == 1, err
    assert err[0].startswith(f"rapm {cmd}: error: "), err
    for n in needles:
        assert n in err[0], err
    assert "Traceback" not in err[0]
    return err[0]


def _nothing_sent(sock):
    r, _, _ = select.select([sock], [], [], 0.05)
    return not r


@pytest.fixture
def files(tmp_path):
    exp = tmp_path / "exp.toml"
    exp.write_text(EXPERIMENT)
    return tmp_path, exp


def _run(files, listener, *extra, url=None, safety=None):
    tmp, exp = files
    args = ["run", str(exp), "--robot", url or listener[1], "--out", str(tmp / "out")]
    if safety is not None:
        (tmp / "safety.toml").write_bytes(safety if isinstance(safety, bytes) else safety.encode())
        args += ["--safety", str(tmp / "safety.toml")]
    return main([*args, *map(str, extra)])


@pytest.mark.parametrize(
    "url",
    ["udp://127.0.0.1:99999", "udp://127.0.0.1:abc", "udp://:9870", "tcp://127.0.0.1:9870",
     "udp://127.0.0.1:0", "udp://127.0.0.1", "no.such.module:Robot", "rapm.hardware:Nothing",
     "rapm.hardware.robot:RobotInfo"],
)  # fmt: skip
def test_run_refuses_a_bad_robot_address(files, listener, capsys, url):
    assert _run(files, listener, url=url) == 2
    _one_line_error(capsys, "run", "--robot")
    assert not (files[0] / "out").exists()


@pytest.mark.parametrize(
    "extra, field",
    [
        (("--duration", 0), "--duration"),
        (("--duration", 1e9), "--duration"),
        (("--duration", "nan"), "--duration"),
        (("--torque-limit", 0), "--torque-limit"),
        (("--torque-limit", -5), "--torque-limit"),
        (("--torque-limit", "inf"), "--torque-limit"),
        (("--cpu", 99), "--cpu"),
        (("--cpu", -1), "--cpu"),
        (("--log", "/dev/full"), "--log"),
    ],
)
def test_run_refuses_bad_numbers_before_contacting(files, listener, capsys, extra, field):
    assert _run(files, listener, *extra) == 2
    _one_line_error(capsys, "run", field)
    assert _nothing_sent(listener[0])
    assert not (files[0] / "out").exists()


def test_run_refuses_a_bad_log_path(files, listener, capsys):
    tmp, _ = files
    folder = tmp / "a_folder"
    folder.mkdir()
    ro = tmp / "ro.csv"
    ro.write_text("keep me\n")
    os.chmod(ro, 0o444)
    for log in (folder, ro, tmp / "out" / "log.csv", tmp / "exp.toml"):
        assert _run(files, listener, "--log", log) == 2
        _one_line_error(capsys, "run", "--log")
    assert ro.read_text() == "keep me\n"  # untouched
    assert (tmp / "exp.toml").read_text() == EXPERIMENT
    assert _nothing_sent(listener[0])


@pytest.mark.parametrize(
    "text, needle",
    [
        (b"\x00\x01\x02binary", "safety.toml"),
        ("[safety]\ntorque_limt = 5.0\n", "torque_limt"),
        ("", "empty safety file"),
        ("[safety]\n", "empty safety file"),
        ("[[fault]]\nkind = 'x'\n", "fault"),
        ("[safety]\njoint_min = [1.0, 0.0, 0.0]\njoint_max = [0.5, 1.0, 1.0]\n", "joint_min[1]"),
        ("[safety]\njoint_min = [0.0, 0.0]\njoint_max = [1.0, 1.0]\n", "one angle per joint"),
        ("[safety]\njoint_min = [0.0, nan, 0.0]\n", "joint_min"),
        ("[safety]\ntorque_limit = 0.0\n", "safety.torque_limit"),
        ("[safety\n", "not valid TOML"),
    ],
)
def test_run_refuses_a_bad_safety_file(files, listener, capsys, text, needle):
    assert _run(files, listener, safety=text) == 2
    _one_line_error(capsys, "run", needle)
    assert _nothing_sent(listener[0])
    assert not (files[0] / "out").exists()


def test_run_refuses_fault_tables_it_would_ignore(files, listener, capsys):
    _, exp = files
    exp.write_text(EXPERIMENT + '\n[[fault]]\nkind = "actuator_lost"\nchain = 2\nstart = 0.1\n')
    assert _run(files, listener) == 2
    _one_line_error(capsys, "run", "fault", "not applied by `rapm run`")
    assert _nothing_sent(listener[0])


@pytest.fixture
def busy_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    yield s.getsockname()[1]
    s.close()


@pytest.mark.parametrize(
    "extra, field",
    [
        (("--port", -1), "--port"),
        (("--port", 70000), "--port"),
        (("--seed", -1), "--seed"),
        (("--fault-seed", -3), "--fault-seed"),
        (("--clock-ppm", "nan"), "--clock-ppm"),
        (("--command-timeout", "nan"), "--command-timeout"),
        (("--command-timeout", 0), "--command-timeout"),
        (("--max-idle", "nan"), "--max-idle"),
        (("--max-idle", 0), "--max-idle"),
        (("--substeps", 0), "--substeps"),
        (("--offset", "1=nan"), "--offset"),
        (("--freeze", "1@nan"), "--freeze"),
        (("--period", 1e-9), "--period"),
        (("--period", "nan"), "--period"),
        (("--die-after", -1), "--die-after"),
        (("--delay", "inf"), "--delay"),
        (("--drop", 1.5), "--drop"),
        (("--cpu", 99), "--cpu"),
        (("--phase-step", -1), "--phase-step"),
        (("--late", "nan"), "--late"),
        (("--at", "nan,0.29"), "--at"),
    ],
)
def test_virtual_robot_refuses_bad_numbers(capsys, extra, field):
    assert main(["virtual-robot", "shang2009", *map(str, extra)]) == 2
    _one_line_error(capsys, "virtual-robot", field)


def test_virtual_robot_refuses_a_port_in_use(capsys, busy_port):
    assert main(["virtual-robot", "shang2009", "--port", str(busy_port)]) == 2
    _one_line_error(capsys, "virtual-robot", "--port", "in use")


def test_virtual_robot_refuses_a_short_key(capsys, tmp_path):
    (tmp_path / "k").write_bytes(b"short")
    assert main(["virtual-robot", "shang2009", "--key", str(tmp_path / "k")]) == 2
    _one_line_error(capsys, "virtual-robot", "--key", "at least 16")


def test_safety_limits_refuse_an_empty_joint_range():
    from rapm.errors import ParameterError
    from rapm.hardware.safety import SafetyLimits

    with pytest.raises(ParameterError, match=r"joint_min\[2\]"):
        SafetyLimits(joint_min=(0.0, 1.0, 0.0), joint_max=(1.0, 1.0, 1.0))
    with pytest.raises(ParameterError, match="joint_min"):
        SafetyLimits(joint_min=(0.0, math.inf, 0.0))
    SafetyLimits(joint_min=(0.0, 0.0, 0.0), joint_max=(1.0, 1.0, 1.0))  # a valid range


class _Exploding:
    """An adapter with every Robot method whose constructor fails (no card present)."""

    def __init__(self, period):
        raise OSError("no fieldbus card")

    def connect(self): ...
    def read(self, until_ns): ...
    def write(self, tau, state_seq): ...
    def enable(self, timeout): ...
    def disable(self, timeout): ...
    def ping(self): ...
    def close(self): ...


def test_run_reports_an_adapter_that_cannot_be_built_in_one_line(files, listener, capsys):
    assert _run(files, listener, url=f"{__name__}:_Exploding") == 2
    _one_line_error(capsys, "run", "--robot", "no fieldbus card")
    assert not (files[0] / "out").exists()
