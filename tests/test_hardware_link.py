"""The runner's picture of the link, without sockets: each plausibility rule of
:class:`rapm.hardware.link.TickTracker`, the robot's declaration, the phase lock's
late shift, the wire format's sizes and authentication, the lazily created log, and
the run log read by calibration."""

import math

import numpy as np
import pytest

from rapm.hardware import protocol as P
from rapm.hardware.link import TickTracker, check_info, check_link
from rapm.hardware.log import SampleLog, log_columns
from rapm.hardware.robot import Reading, RefusedToEnable, RobotInfo
from rapm.hardware.runner import RunnerOptions
from rapm.hardware.safety import SafetyTrip

TS_NS = 2_000_000
OPT = RunnerOptions()


def reading(seq, t_ns=None, received_ns=None, n=3, latency=math.nan, mode=P.DISABLED):
    """A reading of tick ``seq`` stamped and arriving on the nominal grid by default."""
    t_ns = seq * TS_NS if t_ns is None else t_ns
    received_ns = 10**9 + seq * TS_NS if received_ns is None else received_ns
    return Reading(seq=seq, t_robot=t_ns * 1e-9, qa=np.zeros(n), mode=mode, fault=0,
                   applied_seq=0, cmd_latency=latency, received_ns=received_ns,
                   t_ns=t_ns)  # fmt: skip


def tracker(refuse=False):
    return TickTracker(TS_NS, reading(100), OPT, refuse=refuse)


def test_readings_on_the_grid_are_accepted_and_old_ones_ignored():
    tr = tracker()
    assert tr.accept(reading(101)) and tr.accept(reading(103))  # one lost: fine
    assert tr.counts["ticks_missing"] == 1
    assert not tr.accept(reading(102))  # older than the newest: ignored
    assert not tr.accept(reading(103))  # the same again
    assert tr.due(105) == 10**9 + 105 * TS_NS


def test_a_frozen_backward_or_jumping_robot_clock_trips_naming_it():
    tr = tracker()
    with pytest.raises(SafetyTrip, match="robot clock frozen"):
        tr.accept(reading(101, t_ns=100 * TS_NS), 7, 0.014)
    with pytest.raises(SafetyTrip, match="robot clock running backward"):
        tracker().accept(reading(101, t_ns=90 * TS_NS))
    with pytest.raises(SafetyTrip, match="robot time jump"):
        tracker().accept(reading(101, t_ns=102 * TS_NS))  # 4 ms for one tick
    # within the documented tolerance (0.25 T_s) it is jitter, not a jump
    assert tracker().accept(reading(101, t_ns=101 * TS_NS + 0.2 * TS_NS))
    # a robot without a clock (t_ns = 0) is not judged by it
    tr = TickTracker(TS_NS, reading(100, t_ns=0), OPT)
    assert tr.accept(reading(101, t_ns=0))


def test_a_sequence_jump_is_a_reading_that_arrives_long_before_its_tick_is_due():
    with pytest.raises(SafetyTrip, match="sequence jump: tick 1100"):
        tracker().accept(reading(1100, t_ns=1100 * TS_NS, received_ns=10**9 + 101 * TS_NS))
    # the same seq after a real gap of 1000 ticks (the robot stalled 2 s): consistent
    assert tracker().accept(reading(1100))


def test_a_wrong_joint_count_trips_and_before_enable_refuses():
    with pytest.raises(SafetyTrip, match="2 joint readings at tick 101"):
        tracker().accept(reading(101, n=2))
    with pytest.raises(RefusedToEnable, match="before ENABLE"):
        tracker(refuse=True).accept(reading(101, n=4))


def test_late_shift_needs_two_consecutive_late_ticks():
    tr = tracker()
    w = int(0.4 * TS_NS)
    late = int(0.9 * TS_NS)
    tr.accept(reading(101, received_ns=tr.due(101) + late))
    assert tr.late_shift(w) == 0  # one late reading: jitter, not a slip
    tr.accept(reading(102, received_ns=tr.due(102) + late + 1000))
    assert tr.late_shift(w) == late  # the robot's tick lags the runner's phase
    tr.shifted(late)
    assert tr.late_shift(w) == 0  # forgotten after the shift
    tr.accept(reading(103, received_ns=tr.due(103) + 1000))
    tr.accept(reading(105, received_ns=tr.due(105) + late))  # not consecutive
    assert tr.late_shift(w) == 0


def _info(**kw):
    d = {"n": 3, "period": 0.002, "torque_limit": (20.0, 20.0, math.inf),
         "command_timeout": 0.01}  # fmt: skip
    d.update(kw)
    return RobotInfo(**d)


def test_the_robots_declaration_is_checked_before_enable():
    check_info(_info(), 3, 0.002, "shang2009")
    for kw, needle in (
        ({"torque_limit": (20.0, math.nan, 20.0)}, "torque limit nan N m on joint 2"),
        ({"torque_limit": (20.0, 20.0, -1.0)}, "torque limit -1.0 N m on joint 3"),
        ({"torque_limit": (20.0, 20.0, 0.0)}, "joint 3"),
        ({"torque_limit": (20.0, 20.0)}, "2 torque limits"),
        ({"command_timeout": math.nan}, "command timeout"),
        ({"command_timeout": 0.0}, "command timeout"),
        ({"n": 4}, "4 joints"),
        ({"period": 0.001}, "1 ms"),
    ):
        with pytest.raises(RefusedToEnable, match=needle.replace("(", r"\(")):
            check_info(_info(**kw), 3, 0.002, "shang2009")


def test_a_slow_link_is_refused_before_enable_and_an_unmeasured_one_noted():
    fast = [reading(i, latency=0.3e-3) for i in range(20)]
    assert check_link(fast, OPT, TS_NS)["round_trip_ms"]["p50"] == pytest.approx(0.3)
    slow = [reading(i, latency=10e-3) for i in range(20)]  # 5 ms each way at 2 ms
    with pytest.raises(RefusedToEnable, match="the link is too slow"):
        check_link(slow, OPT, TS_NS)
    unknown = [reading(i) for i in range(20)]
    assert "not measured" in check_link(unknown, OPT, TS_NS)["note"]


def test_datagram_sizes_are_exact():
    s = P.State(seq=7, t_ns=1, mode=0, fault=0, applied_seq=0, cmd_latency_ns=-1,
                qa=np.zeros(3))  # fmt: skip
    data = P.state(42, s)
    h = P.parse_header(data)
    P.check_size(data, h)
    with pytest.raises(P.ProtocolError, match="STATE of 68 bytes, expected 60"):
        P.check_size(data + b"\0" * 8, h)  # over-long
    with pytest.raises(P.ProtocolError, match="expected 60"):
        P.check_size(data[:-1], h)  # short
    for msg in (P.hello(2_000_000), P.simple(P.PING, 5), P.command(5, 1, 7, [0.0] * 3)):
        P.check_size(msg, P.parse_header(msg))


def test_hmac_authenticates_every_byte_and_needs_the_same_key():
    key, other = b"k" * 32, b"x" * 32
    msg = P.command(5, 1, 7, [1.0, 2.0, 3.0])
    signed = P.sign(msg, key)
    assert len(signed) == len(msg) + P.TAG_SIZE and signed[7] & P.FLAG_AUTH
    assert P.verify(signed, key) == msg
    for i in range(len(signed)):  # any flipped bit is refused
        bad = bytearray(signed)
        bad[i] ^= 0x01
        with pytest.raises(P.ProtocolError):
            P.verify(bytes(bad), key)
    with pytest.raises(P.ProtocolError, match="wrong authentication tag"):
        P.verify(signed, other)
    with pytest.raises(P.ProtocolError, match="not authenticated"):
        P.verify(msg, key)  # plaintext where a key is configured
    with pytest.raises(P.ProtocolError, match="no key"):
        P.verify(signed, None)
    assert P.verify(msg, None) == msg


def test_welcome_echoes_the_hello_nonce():
    w = P.Welcome(P.OK, 9, 3, 2_000_000, 10_000_000, "x", (1.0, 1.0, 1.0))
    assert P.parse_header(P.welcome(w, 0xDEADBEEF)).seq == 0xDEADBEEF
    assert P.parse_header(P.hello(0, 0xDEADBEEF)).seq == 0xDEADBEEF


def test_sample_log_is_created_at_start_and_discarded_if_empty(tmp_path):
    log = SampleLog(tmp_path / "sub" / "log.csv", 3)
    assert not (tmp_path / "sub" / "log.csv").exists()  # a refused run leaves nothing
    log.start()
    assert (tmp_path / "sub" / "log.csv").read_text() == ",".join(log_columns(3)) + "\n"
    log.discard()
    assert not (tmp_path / "sub" / "log.csv").exists()
    log = SampleLog(tmp_path / "log.csv", 3)
    log.row(0.0, [1, 2, 3], [0, 0, 0], 0, 5, True, False, 1.0, 2.0, 3.0, float("nan"))
    log.discard()  # holds a sample: kept
    log.close()
    assert len((tmp_path / "log.csv").read_text().splitlines()) == 2


def test_calibration_reads_the_run_log_as_written(tmp_path):
    """`rapm calibrate --log` refused the rt_ timing columns `rapm run --log` writes."""
    from rapm.calibration.data import read_encoder_log

    path = tmp_path / "run.csv"
    with SampleLog(path, 3) as log:
        for k in range(5):
            log.row(k * 0.002, [1.0 + k * 1e-3, 2.0, -1.0], [0.1, 0.2, 0.3], k, 100 + k, True,
                    False, 1.0, 2.0, 3.0, float("nan"))  # fmt: skip
    enc = read_encoder_log(path, 3)
    assert enc.qa.shape == (5, 3) and np.allclose(np.diff(enc.t), 0.002)
    assert enc.qa[4, 0] == pytest.approx(1.004)


def test_state_carries_the_drive_state_and_the_robots_overruns():
    s = P.State(seq=7, t_ns=1, mode=P.ENABLED, fault=0, applied_seq=3, cmd_latency_ns=5,
                qa=np.zeros(3), drive=P.OPERATION_ENABLED, overruns=300 % 256)  # fmt: skip
    data = P.state(1, s)
    assert data[26] == P.OPERATION_ENABLED and data[27] == 44  # the documented offsets
    back = P.parse_state(data, P.parse_header(data))
    assert (back.drive, back.overruns, back.applied_seq, back.cmd_latency_ns) == (4, 44, 3, 5)
    assert P.mode_of(P.QUICK_STOP_ACTIVE) == P.DISABLED and P.mode_of(P.FAULT_STATE) == P.FAULT
    c = P.control(9, P.FAULT_RESET)
    P.check_size(c, P.parse_header(c))
    assert P.parse_control(c) == P.FAULT_RESET
    assert P.TRANSITIONS[(P.FAULT_STATE, P.FAULT_RESET)] == P.SWITCH_ON_DISABLED
