"""A compiled law's platform variant is registered (rapm.control.platform_laws), not looked
up in a table that imports the laws (which made law.py and the laws import each other):
the built-in laws' variants are registered with rapm.control, and a user's compiled law
registers its own the same way and then runs on a platform, compiled, with exactly the
torques of the built-in law whose kernels it borrows."""

from __future__ import annotations

import numpy as np
import pytest

from rapm.control import APD, ComputedTorque, Coordination, JointPD
from rapm.control.pd import joint_pd_step
from rapm.control.platform_builtins import joint_pd_params
from rapm.control.platform_laws import (
    _VARIANTS,
    joint_pd_platform_step,
    platform_entry,
    register_platform_kernel,
)
from rapm.errors import ParameterError
from rapm.mechanism import load_mechanism
from rapm.trajectories import Circle

TS = 0.002


def test_every_built_in_compiled_law_has_its_platform_kernel():
    for cls in (APD, ComputedTorque, Coordination, JointPD):
        entry = platform_entry(cls)
        assert entry is not None, cls.name
        assert entry[0].__name__.endswith("_platform_step")


def test_a_users_compiled_law_runs_on_a_platform_once_registered(monkeypatch):
    m = load_mechanism("4rrr", task="any")
    traj = Circle(center=tuple(m.home[:2]), radius=0.02, speed=0.1, duration=0.1, ramp=0.05)

    def my_step(model, params, state, est, ref, tau, sig):
        """The law's own point kernel (never called here: on a platform the registered
        platform kernel runs)."""
        joint_pd_step(model, params, state, est, ref, tau, sig)

    class MyPD(JointPD):
        name = "my_pd"
        kernel = my_step

    with pytest.raises(ParameterError) as ei:
        MyPD(m, traj, TS)
    assert ei.value.field == "controller" and "register" in str(ei.value)

    monkeypatch.setitem(_VARIANTS, my_step, (joint_pd_platform_step, joint_pd_params))
    mine, ref = MyPD(m, traj, TS), JointPD(m, traj, TS)
    assert mine.compiled_step() is ref.compiled_step()  # the same platform step
    qa = m.inverse_kinematics(m.home + np.array([0.003, -0.002, 0.01]))
    for law in (mine, ref):
        law.reset(qa)
    for k in range(3):
        np.testing.assert_array_equal(mine.step(k, k * TS, qa), ref.step(k, k * TS, qa))


def test_register_refuses_what_is_not_a_kernel_pair():
    with pytest.raises(ParameterError) as ei:
        register_platform_kernel(None, joint_pd_platform_step, joint_pd_params)
    assert ei.value.field == "platform kernel"
    with pytest.raises(ParameterError):
        register_platform_kernel(joint_pd_step, joint_pd_platform_step, "not callable")
