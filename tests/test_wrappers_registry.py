"""One wrapper base each: the safety layer, fault tolerance, delay and saturation are
:class:`ControllerWrapper` s and the plant faults :class:`PlantWrapper` s, forwarding the
protocol written once; one fault registry: every kind with its side, check and effect,
a random stream keyed by the kind's name, and the virtual robot's faults in the same
vocabulary."""

import math

import numpy as np
import pytest

import rapm
from rapm.control import APD
from rapm.control.wrappers import ControllerWrapper, OneSampleDelay, TorqueSaturation
from rapm.errors import ParameterError
from rapm.faults import Fault, FaultTolerant
from rapm.faults.kinds import KINDS, SIDES, kinds, stream, stream_key
from rapm.faults.records import fault_from_dict
from rapm.hardware.faults import RobotFaults
from rapm.hardware.safety import SafetyLayer
from rapm.simulation.plant_faults import WRAPPERS, apply_faults
from rapm.simulation.rigid import RigidPlant
from rapm.simulation.wrappers import PlantWrapper, QuantizedEncoders
from rapm.trajectories import Circle


@pytest.fixture(scope="module")
def shang():
    return rapm.load_mechanism("shang2009")


class Recorder:
    """A controller that records what it was asked (a protocol-only law)."""

    name = "rec"
    n = 3
    sample_time = 0.002

    def __init__(self):
        self.calls = []

    def reset(self, qa):
        self.calls.append("reset")

    def prepare(self):
        self.calls.append("prepare")

    def step(self, k, t, qa):
        return np.array([1.0, -2.0, 3.0])

    def signals(self):
        return {"x": np.array([1.0])}

    def settings(self):
        return {"kind": "rec", "g": 2.0}


def _wrappers(shang, inner):
    circle = Circle(duration=0.1)
    return [
        OneSampleDelay(inner),
        TorqueSaturation(inner, 10.0),
        FaultTolerant(inner, shang, 0.002),
        SafetyLayer(inner, shang, circle, 0.002),
    ]


def test_every_controller_wrapper_forwards_the_protocol_through_one_base(shang):
    for w in _wrappers(shang, Recorder()):
        assert isinstance(w, ControllerWrapper), type(w)
        inner = w.inner
        inner.calls.clear()
        w.reset(shang.inverse_kinematics(np.array([0.29, 0.25])))
        w.prepare()
        assert inner.calls == ["reset", "prepare"], type(w)
        assert (w.n, w.name, w.sample_time) == (3, "rec", 0.002)
        assert w.signals()["x"].tolist() == [1.0]
        st = w.settings()
        assert st["kind"] == "rec" and st["g"] == 2.0, type(w)
    # and they compose: a law behind the safety layer behind fault tolerance
    law = APD(shang, Circle(duration=0.1), 0.002)
    chain = SafetyLayer(FaultTolerant(law, shang, 0.002), shang, Circle(duration=0.1), 0.002)
    assert chain.settings()["kind"] == "apd" and "fault_tolerance" in chain.settings()
    assert "safety" in chain.settings() and chain.name == "apd"


def test_every_plant_fault_is_a_plant_wrapper_and_passes_through_when_inactive(shang):
    qe = np.array([0.29, 0.25])
    tau = np.array([0.5, -0.3, 0.2])
    ref = RigidPlant(shang)
    ref.reset(qe, np.zeros(2))
    ref.advance(tau, 0.002)
    for name, cls in WRAPPERS.items():
        mag = {"derating": 1.0, "encoder_noise": 1e-3, "dropped_samples": 0.5}.get(name, 0.0)
        f = Fault(name, 2, start=1.0, magnitude=mag)
        p = cls(RigidPlant(shang), f)
        assert isinstance(p, PlantWrapper), name
        p.reset(qe, np.zeros(2))
        p.advance(tau, 0.002)  # before start: the plant's own motion, bit for bit
        np.testing.assert_array_equal(p.measure(), ref.measure())
        np.testing.assert_array_equal(p.state()[0], ref.state()[0])
        assert p.closure_residual() == ref.closure_residual()
        assert p.settings()["fault"]["kind"] == name
    assert isinstance(QuantizedEncoders(RigidPlant(shang), 1e-4), PlantWrapper)


def test_the_registry_names_every_kind_once_with_its_side_and_effect():
    assert set(WRAPPERS) == set(kinds("plant", "sensor"))  # one effect per simulated kind
    assert all(k.side in SIDES and k.effect for k in KINDS.values())
    assert kinds("robot") == ("robot_dies",)
    for name, spec in KINDS.items():  # each kind's magnitude check is the record's
        bad = {"derating": 0.0, "encoder_noise": -1.0, "dropped_samples": 2.0}.get(name)
        if bad is not None:
            with pytest.raises(ParameterError, match=r"fault\.magnitude"):
                Fault(name, magnitude=bad)
            assert not spec.check(bad)
    with pytest.raises(ParameterError, match="robot process"):
        fault_from_dict({"kind": "robot_dies", "start": 1.0})
    with pytest.raises(ParameterError, match="robot process"):
        apply_faults(RigidPlant(rapm.load_mechanism("shang2009")), (Fault("robot_dies"),))


def test_a_kinds_stream_is_keyed_by_its_name_not_its_position(monkeypatch):
    import rapm.faults.kinds as K

    a = stream("encoder_noise", 3, 2).standard_normal(5)
    # inserting a kind before it (and reordering the table) changes nothing
    table = {"new_kind": K.KINDS["actuator_lost"], **dict(reversed(K.KINDS.items()))}
    monkeypatch.setattr(K, "KINDS", table)
    np.testing.assert_array_equal(stream("encoder_noise", 3, 2).standard_normal(5), a)
    # distinct kinds, seeds and chains give distinct streams
    keys = {stream_key(k) for k in table}
    assert len(keys) == len(set(table))
    assert stream("dropped_samples", 3, 2).random() != stream("encoder_noise", 3, 2).random()
    assert stream("encoder_noise", 4, 2).random() != stream("encoder_noise", 3, 2).random()


def test_the_virtual_robots_faults_are_registry_records_checked_the_same_way():
    rf = RobotFaults(freeze=(2, 0.5), offset=(1, 0.01), die_after=1.0)
    assert [(f.kind, f.chain, f.start, f.magnitude) for f in rf.faults()] == [
        ("encoder_frozen", 2, 0.5, 0.0),
        ("encoder_bias", 1, 0.0, 0.01),
        ("robot_dies", 1, 1.0, 0.0),
    ]
    for kw, field in (
        ({"offset": (1, math.nan)}, "offset"),
        ({"offset": (1, math.inf)}, "offset"),
        ({"die_after": -1.0}, "die_after"),
        ({"freeze": (0, 1.0)}, "freeze"),
        ({"freeze": (1,)}, "freeze"),
    ):
        with pytest.raises(ParameterError) as exc:
            RobotFaults(**kw)
        assert exc.value.field == field


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--offset", "1=nan"], "--offset"),
        (["--offset", "2=inf"], "--offset"),
        (["--die-after", "-1"], "--die-after"),
    ],
)
def test_virtual_robot_refuses_a_fault_the_registry_refuses(args, field, capsys):
    # the CLI names its flag; RobotFaults (the registry, above) names the record's field
    from rapm.cli.main import main

    assert main(["virtual-robot", "shang2009", *args, "--once"]) == 2
    err = [x for x in capsys.readouterr().err.strip().splitlines() if "compiling" not in x]
    assert len(err) == 1 and err[0].startswith(f"rapm virtual-robot: error: {field} = "), err
