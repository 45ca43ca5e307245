"""The hardware path's parts in isolation: wire format, link impairments, safety layer."""

import math

import numpy as np
import pytest

from rapm.control import make_controller
from rapm.hardware import protocol as P
from rapm.hardware.faults import Link, LinkFaults
from rapm.hardware.robot import RefusedToEnable
from rapm.hardware.safety import SafetyLayer, SafetyLimits, SafetyTrip
from rapm.simulation.loop import simulate
from rapm.simulation.rigid import RigidPlant
from rapm.trajectories import Circle

TS = 0.002


def test_state_and_command_round_trip_and_layout():
    qa = np.array([1.0, -2.5, 3.0])
    s = P.State(seq=7, t_ns=123456789, mode=P.ENABLED, fault=0, applied_seq=6,
                cmd_latency_ns=250_000, qa=qa, qe=np.array([0.29, 0.29]),
                dqe=np.zeros(2))  # fmt: skip
    data = P.state(42, s)
    # the documented layout: 16-byte header, 20-byte body, n doubles, 4 truth doubles
    assert len(data) == 16 + 20 + 8 * 3 + 8 * 4
    assert data[:4] == b"RAPM"
    assert int.from_bytes(data[12:16], "little") == 7
    assert np.frombuffer(data[36:60], "<f8").tolist() == qa.tolist()
    h = P.parse_header(data)
    assert (h.type, h.n, h.session, h.seq, h.flags) == (P.STATE, 3, 42, 7, P.FLAG_TRUTH)
    back = P.parse_state(data, h)
    assert back.t_ns == 123456789 and back.cmd_latency_ns == 250_000
    assert np.array_equal(back.qa, qa) and np.array_equal(back.qe, [0.29, 0.29])
    c = P.command(42, 9, 7, [0.5, -1.0, 2.0])
    assert len(c) == 16 + 8 + 24
    h = P.parse_header(c)
    assert P.parse_command(c, h)[0] == 7
    assert P.parse_command(c, h)[1].tolist() == [0.5, -1.0, 2.0]
    w = P.Welcome(P.BUSY, 0, 3, 2_000_000, 10_000_000, "x", (60.0, 60.0, math.inf))
    assert P.parse_welcome(P.welcome(w)) == w
    with pytest.raises(P.ProtocolError):
        P.parse_header(b"XXXX" + data[4:])


def test_sequence_numbers_compare_across_wrap():
    assert P.newer(1, 0) and not P.newer(0, 1) and not P.newer(5, 5)
    assert P.newer(2, 0xFFFFFFFE)  # wrapped
    assert not P.newer(0xFFFFFFFE, 2)


def test_link_faults_drop_duplicate_reorder_delay():
    pk = [bytes([i]) for i in range(200)]
    link = Link(LinkFaults(drop=0.2), seed=1)
    for i, p in enumerate(pk):
        link.put(p, i)
    out = link.due(10**9)
    assert link.counts["dropped"] == 200 - len(out) > 10
    assert out == sorted(out)  # order kept
    link = Link(LinkFaults(duplicate=1.0), seed=1)
    link.put(b"a", 0)
    assert link.due(0) == [b"a", b"a"]
    link = Link(LinkFaults(reorder=1.0), seed=1)
    link.put(b"a", 0)
    assert link.due(0) == []  # held until the next one
    link.put(b"b", 1)
    assert link.due(1) == [b"b", b"a"]
    link = Link(LinkFaults(delay=0.001), seed=1)
    link.put(b"a", 0)
    assert link.due(999_999) == [] and link.next_release_ns() == 1_000_000
    assert link.due(1_000_000) == [b"a"]


class Constant:
    """A law that asks for fixed torques (to trip the torque checks)."""

    name = "constant"

    def __init__(self, tau):
        self.tau = np.asarray(tau, float)
        self.n = len(self.tau)

    def reset(self, qa):
        pass

    def step(self, k, t, qa):
        return self.tau

    def signals(self):
        return {}


def _layer(shang, law, **limits):
    traj = Circle(duration=0.2)
    return SafetyLayer(law, shang, traj, TS, SafetyLimits(**limits)), traj


def test_torque_limit_and_nonfinite_trip(shang):
    s, _ = _layer(shang, Constant([0.0, 50.0, 0.0]))
    s.reset(s.qa_d[0])
    with pytest.raises(SafetyTrip, match=r"torque limit.*joint 2"):
        s.step(1, TS, s.qa_d[0])
    s, _ = _layer(shang, Constant([0.0, math.nan, 0.0]))
    s.reset(s.qa_d[0])
    with pytest.raises(SafetyTrip, match="non-finite torques"):
        s.step(1, TS, s.qa_d[0])


def test_torque_rate_boundary(shang):
    ok, _ = _layer(shang, Constant([0.0, 0.0, 39.0]), ramp_time=0.0, torque_rate_limit=19600)
    ok.reset(ok.qa_d[0])
    ok.step(1, TS, ok.qa_d[0])  # 39 / 0.002 = 19500 N m/s: passes
    bad, _ = _layer(shang, Constant([0.0, 0.0, 39.5]), ramp_time=0.0, torque_rate_limit=19600)
    bad.reset(bad.qa_d[0])
    with pytest.raises(SafetyTrip, match="torque-rate"):
        bad.step(1, TS, bad.qa_d[0])  # 19750 N m/s


def test_ramp_scales_the_law_from_rest(shang):
    s, _ = _layer(shang, Constant([1.0, 2.0, -3.0]), ramp_time=0.02)
    s.reset(s.qa_d[0])
    assert np.allclose(s.step(0, 0.0, s.qa_d[0]), 0.0)
    assert np.allclose(s.step(5, 0.01, s.qa_d[5]), [0.5, 1.0, -1.5])


def test_inconsistent_encoder_and_watchdog_trip(shang):
    law = make_controller("pd", shang, Circle(duration=0.2), TS)
    s, _ = _layer(shang, law)
    s.reset(s.qa_d[0])
    q = s.qa_d[1].copy()
    q[1] += 0.06  # one encoder slipped by 60 mrad: the other two disagree
    with pytest.raises(SafetyTrip, match="encoder inconsistency: the redundant encoders disagree"):
        s.step(1, TS, q)
    s.reset(s.qa_d[0])
    s.watch(True, 1, TS)
    s.watch(False, 2, 2 * TS)
    s.watch(False, 3, 3 * TS)
    with pytest.raises(SafetyTrip, match="stale encoders"):
        s.watch(False, 4, 4 * TS)


def test_frozen_encoder_trips_in_closed_loop(shang):
    """A plant whose encoder 1 freezes at 0.05 s: the layer stops the run."""

    class Frozen(RigidPlant):
        k = 0

        def advance(self, tau, duration):
            self.k += 1
            super().advance(tau, duration)

        def measure(self):
            qa = super().measure()
            if self.k >= 25:
                self.held = getattr(self, "held", qa[0])
                qa[0] = self.held
            return qa

    traj = Circle(duration=0.3)
    law = make_controller("coordination", shang, traj, TS, map="pinv")
    s = SafetyLayer(law, shang, traj, TS, SafetyLimits())
    r = simulate(Frozen(shang), s, traj, shang, TS)
    assert not r.stable
    assert "frozen encoder 1" in r.failure or "encoder inconsistency" in r.failure
    assert r.t[-1] < 0.1


def test_precheck_refuses_readings_that_do_not_match(shang):
    s, _ = _layer(shang, Constant([0.0, 0.0, 0.0]))
    q0 = s.qa_d[0]
    assert s.precheck([q0] * 5)["inconsistency_rad"] < 1e-9
    off = q0 + np.array([0.0, 0.05, 0.0])  # a wrong encoder offset on joint 2
    with pytest.raises(RefusedToEnable, match="do not match the mechanism file"):
        s.precheck([off] * 5)
    away = shang.inverse_kinematics([0.29, 0.25])  # assembled, but not at the start
    with pytest.raises(RefusedToEnable, match="bring it to the start"):
        s.precheck([away] * 5)
    moving = [q0 + 1e-3 * i for i in range(5)]
    with pytest.raises(RefusedToEnable, match="not at rest"):
        s.precheck(moving)


class _CountingPlant:
    """A plant that records what is called on it (the protocol, nothing compiled)."""

    def __init__(self, inner):
        self.inner, self.n, self.calls = inner, inner.n, []

    def __getattr__(self, name):
        f = getattr(self.inner, name)

        def call(*a):
            self.calls.append(name)
            return f(*a)

        return call


def test_virtual_robot_calls_its_plant_before_serving_and_starts_at_rest(shang):
    """A first tick must not compile (a cold compile under SCHED_FIFO stalled a core for
    seconds): the constructor calls advance, measure and state once, then resets."""
    from rapm.hardware.virtual import VirtualRobot

    plant = _CountingPlant(RigidPlant(shang))
    at = np.array([0.29, 0.29])
    robot = VirtualRobot(plant, at)
    try:
        assert {"advance", "measure", "state"} <= set(plant.calls)
        assert plant.calls[-1] == "reset"
        qe, dqe = plant.inner.state()
        np.testing.assert_array_equal(qe, at)
        np.testing.assert_array_equal(dqe, np.zeros(2))
    finally:
        robot.sock.close()
