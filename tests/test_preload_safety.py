"""The safety layer's internal-torque cap (issue 23): ``max_internal_torque`` trips on
``|N tau|`` at the estimate, and never computes anything when it is ``inf``."""

import math

import numpy as np
import pytest

import rapm
from rapm.dynamics.distribution import null_basis
from rapm.hardware.safety import SafetyLayer, SafetyLimits, SafetyTrip, check_internal_torque
from rapm.trajectories import Circle

TS = 0.002


class Constant:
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


@pytest.fixture(scope="module")
def shang():
    return rapm.load_mechanism("shang2009")


def test_the_cap_trips_on_the_null_space_part_only(shang):
    traj = Circle(duration=0.2)
    qe0 = np.asarray(traj.evaluate(0.0)[0])
    S = shang.jacobian(qe0)
    z = null_basis(S)[:, 0]
    task = S @ np.linalg.solve(S.T @ S, np.array([3.0, -2.0]))  # 3.6 N of task force
    # a large task part and a 1 N m internal part pass a 2 N m cap ...
    s = SafetyLayer(
        Constant(task + 1.0 * z),
        shang,
        traj,
        TS,
        SafetyLimits(max_internal_torque=2.0, ramp_time=0.0),
    )
    s.reset(s.qa_d[0])
    s.step(1, TS, s.qa_d[0])
    # ... a 3 N m internal part does not
    s = SafetyLayer(
        Constant(task + 3.0 * z),
        shang,
        traj,
        TS,
        SafetyLimits(max_internal_torque=2.0, ramp_time=0.0),
    )
    s.reset(s.qa_d[0])
    with pytest.raises(SafetyTrip, match=r"internal torque \|N tau\| = 3 N m > max_internal"):
        s.step(1, TS, s.qa_d[0])
    v = check_internal_torque(shang, qe0, task + 3.0 * z, 10.0)
    assert abs(v - 3.0) < 1e-9
    assert math.isnan(check_internal_torque(shang, qe0, task + 3.0 * z, math.inf))


def test_the_cap_defaults_to_none_and_is_validated():
    assert SafetyLimits().max_internal_torque == math.inf
    with pytest.raises(ValueError, match=r"safety\.max_internal_torque"):
        SafetyLimits(max_internal_torque=-1.0)
