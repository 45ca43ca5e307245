"""The compiled controller step (observer + law in one specialised kernel,
:func:`rapm.control.law.controller_step`) equals the Python composition -- the
observer's ``update``, then the law's kernel called from Python -- bit for bit, for
every law and option, signals included.
"""

from __future__ import annotations

import numpy as np
import pytest

from rapm.control import Law, make_controller
from rapm.control.coordination import Coordination
from rapm.errors import WorkspaceError
from rapm.experiments.run import Experiment, run
from rapm.simulation.scenario import REALISTIC
from rapm.trajectories import paper_circle

TS = 0.002

CASES = [
    ("apd", {}),
    ("apd", {"friction_velocity": "desired", "velocity": "filtered"}),
    ("computed_torque", {}),
    ("computed_torque", {"friction_velocity": "none"}),
    ("pd", {}),
    ("pd", {"friction_velocity": "measured"}),
    ("coordination", {}),
    ("coordination", {"map": "pinv"}),
    ("coordination", {"eps_rate": "difference", "friction": "joint"}),
    ("coordination", {"map": "pinv", "friction_velocity": "desired", "velocity": "filtered"}),
]


@pytest.fixture(scope="module")
def readings():
    """Quantized encoder readings of a realistic paper run (inconsistent encoders)."""
    return run(Experiment(controller="coordination", scenario=REALISTIC, duration=0.2)).qa


def _python_path(ctl):
    """The same law, its step run in Python (observer.update, then the kernel)."""

    class Py(type(ctl)):
        def law(self, k, est, ref):
            return Law.law(self, k, est, ref)

    py = object.__new__(Py)
    py.__dict__.update(ctl.__dict__)
    assert py.compiled_step() is None
    return py


@pytest.mark.parametrize("kind, options", CASES)
def test_compiled_step_equals_the_python_composition(shang, readings, kind, options):
    traj = paper_circle()
    a = make_controller(kind, shang, traj, TS, **options)
    b = make_controller(kind, shang, traj, TS, **options)
    b = _python_path(b)
    a.reset(readings[0])
    b.reset(readings[0])
    assert a.compiled_step() is not None
    horizon = len(a.ref)
    # the last steps run past the reference table (rows computed on demand)
    ks = [*range(len(readings)), horizon - 1, horizon, horizon + 3]
    for j, k in enumerate(ks):
        qa = readings[min(j, len(readings) - 1)]
        ta = a.step(k, k * TS, qa)
        tb = b.step(k, k * TS, qa)
        np.testing.assert_array_equal(ta, tb)
        sa, sb = a.signals(), b.signals()
        assert set(sa) == set(sb)
        for key in sb:
            np.testing.assert_array_equal(sa[key], sb[key], err_msg=key)


def test_a_subclass_overriding_the_law_runs_its_own(shang):
    class Zero(Coordination):
        def law(self, k, est, ref):
            return np.zeros(self.n)

    ctl = Zero(shang, paper_circle(), TS)
    qa = shang.inverse_kinematics(paper_circle().evaluate(0.0)[0])
    ctl.reset(qa)
    assert ctl.compiled_step() is None
    np.testing.assert_array_equal(ctl.step(0, 0.0, qa), np.zeros(3))
    assert "qe_hat" in ctl.signals()


def test_readings_that_do_not_assemble_raise_and_keep_the_state(shang):
    ctl = make_controller("coordination", shang, paper_circle(), TS)
    qa = shang.inverse_kinematics(paper_circle().evaluate(0.0)[0])
    ctl.reset(qa)
    ctl.step(0, 0.0, qa)
    state = [a.copy() for a in ctl.state]
    obs = [a.copy() for a in ctl.observer.data[2:]]
    with pytest.raises(WorkspaceError, match="do not assemble"):
        ctl.step(1, TS, qa + np.array([2.0, -2.0, 2.5]))
    for a, b in zip(ctl.state, state, strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(ctl.observer.data[2:], obs, strict=True):
        np.testing.assert_array_equal(a, b)


# ------------------------------------------------------- set-up of the compiled entry
def _counting(monkeypatch):
    """Count the set-ups of ``Law.step``'s compiled entry (the boxed record)."""
    calls = []
    real = Law._step_entry

    def counted(self, steps=None):
        calls.append(steps)
        return real(self, steps)

    monkeypatch.setattr(Law, "_step_entry", counted)
    return calls


def test_prepare_sets_up_the_step_once_and_reset_alone_defers_it(shang, readings, monkeypatch):
    calls = _counting(monkeypatch)
    law = make_controller("coordination", shang, paper_circle(), TS, map="pinv")
    law.reset(readings[0])
    assert calls == []  # reset alone does not box the record
    law.step(1, TS, readings[1])
    assert len(calls) == 1  # the first step does, once
    law.step(2, 2 * TS, readings[2])
    assert len(calls) == 1
    law.reset(readings[0])
    law.prepare()
    assert len(calls) == 2
    tau = law.step(1, TS, readings[1])
    assert len(calls) == 2  # prepared: the first step pays nothing more
    fresh = make_controller("coordination", shang, paper_circle(), TS, map="pinv")
    fresh.reset(readings[0])
    np.testing.assert_array_equal(tau, fresh.step(1, TS, readings[1]))


def test_prepare_reaches_the_law_through_every_wrapper(shang, readings, monkeypatch):
    from rapm.control.protocol import prepare
    from rapm.control.wrappers import OneSampleDelay, TorqueSaturation
    from rapm.faults.tolerant import FaultTolerant
    from rapm.hardware.safety import SafetyLayer, SafetyLimits

    traj = paper_circle()
    law = make_controller("apd", shang, traj, TS)
    layers = [
        TorqueSaturation(OneSampleDelay(law), 60.0),
        FaultTolerant(law),
        SafetyLayer(law, shang, traj, TS, SafetyLimits()),
    ]
    for outer in layers:
        calls = _counting(monkeypatch)
        outer.reset(readings[0])
        assert calls == []
        prepare(outer)
        assert len(calls) == 1, type(outer).__name__
    prepare(object())  # a controller without prepare: nothing to do


def test_the_compiled_loop_never_boxes_the_record_even_for_an_overridden_reset(shang, monkeypatch):
    from rapm.simulation.loop import simulate
    from rapm.simulation.rigid import RigidPlant

    class Mine(Coordination):
        def reset(self, qa):
            super().reset(qa)

    calls = _counting(monkeypatch)
    ctl = Mine(shang, paper_circle(), TS, map="pinv")
    plant = RigidPlant(shang)
    res = simulate(plant, ctl, paper_circle(), shang, TS, duration=0.02)
    assert res.stable and res.failure == "" and calls == []
