"""The compiled controller step (observer + law in one kernel) equals the Python
composition ``observer.update`` + ``_law`` bit for bit, for every law and option.

The Python engine and the compiled loop both run :func:`rapm.control.step.controller_step`
(so ``tests/test_fast_loop.py`` compares the loop glue); this file checks the step
itself against the controllers' original Python path, which keeps the observer and the
law's memory in Python objects and calls the kernels one by one.
"""

from __future__ import annotations

import numpy as np
import pytest

from rapm.control import make_controller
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
    ctl._law_kernel = None  # after reset: the observer.update + _law composition
    return ctl


@pytest.mark.parametrize("kind, options", CASES)
def test_compiled_step_equals_the_python_composition(shang, readings, kind, options):
    traj = paper_circle()
    a = make_controller(kind, shang, traj, TS, **options)
    b = make_controller(kind, shang, traj, TS, **options)
    a.reset(readings[0])
    b.reset(readings[0])
    assert a._law_kernel is not None
    _python_path(b)
    horizon = len(a.ref.qe)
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
        def _law(self, k, qe, dqe, dqa, qa, ref):
            return np.zeros(self.n)

    ctl = Zero(shang, paper_circle(), TS)
    qa = shang.inverse_kinematics(paper_circle().evaluate(0.0)[0])
    ctl.reset(qa)
    assert ctl._law_kernel is None
    np.testing.assert_array_equal(ctl.step(0, 0.0, qa), np.zeros(3))
    assert "qe_hat" in ctl.signals()


def test_readings_that_do_not_assemble_raise_and_keep_the_state(shang):
    ctl = make_controller("coordination", shang, paper_circle(), TS)
    qa = shang.inverse_kinematics(paper_circle().evaluate(0.0)[0])
    ctl.reset(qa)
    ctl.step(0, 0.0, qa)
    state = ctl._state.copy()
    with pytest.raises(WorkspaceError, match="do not assemble"):
        ctl.step(1, TS, qa + np.array([2.0, -2.0, 2.5]))
    np.testing.assert_array_equal(ctl._state, state)
