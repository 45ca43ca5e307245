"""Closed loop on the MuJoCo plant: the paper's APD experiment on both plants, and a
mismatch scenario built into the MuJoCo plant's MJCF."""

import numpy as np
import pytest

pytest.importorskip("mujoco")

from rapm.control.apd import APD
from rapm.mujoco import MjcfOptions, MujocoPlant
from rapm.simulation.base import Plant
from rapm.simulation.loop import simulate
from rapm.simulation.result import metrics
from rapm.simulation.rigid import RigidPlant
from rapm.simulation.scenario import REALISTIC
from rapm.trajectories import paper_circle

TS = 0.002  # the paper's sampling period [s]


def _apd(m, traj):
    return APD(m, traj, TS, Kp=35000.0, Kv=300.0)


def _both(m, dt, friction):
    traj = paper_circle()
    rigid = RigidPlant(m, substeps=round(TS / dt), friction=friction)
    mj = MujocoPlant(m, MjcfOptions(timestep=dt), friction="applied" if friction else "none")
    return [simulate(p, _apd(m, traj), traj, m, TS) for p in (rigid, mj)]


def test_paper_apd_run_agrees_on_both_plants(shang):
    """The paper's circle (centre (0.29, 0.25), r 0.04 m, 0.2 m/s, 1.4 s) under APD at
    T_s = 2 ms on the rigid and the MuJoCo plant, both integrated by RK4.

    Without friction the runs agree to < 1e-8 rad (measured ~3e-10: the closure's
    compliance, whose time constant is 2 dt). With friction the encoders differ by
    ~5e-5 rad at 0.2 ms — 1.4 % of the run's 3.3e-3 rad peak joint error — all of it in
    the first samples, where the machine breaks away from rest under the tanh friction:
    MuJoCo evaluates the friction law once per step (linearised), the rigid RK4 at each
    stage. It is discretisation error: halving the step divides it by > 3."""
    a, b = _both(shang, 2e-4, friction=False)
    assert a.stable and b.stable
    assert np.max(np.abs(a.qa - b.qa)) < 1e-8
    assert np.max(b.closure_residual) < 1e-8 and np.max(a.closure_residual) == 0.0

    a, b = _both(shang, 2e-4, friction=True)
    assert a.stable and b.stable
    gap = np.max(np.abs(a.qa - b.qa))
    peak = np.max(np.abs(a.e_a))
    assert 1e-3 < peak < 1e-2  # the run tracks (the paper's APD errors are ~1-3e-3 rad)
    assert gap < 0.05 * peak
    assert np.max(np.abs(a.qe - b.qe)) < 5e-5  # [m]
    a2, b2 = _both(shang, 1e-4, friction=True)
    assert gap / np.max(np.abs(a2.qa - b2.qa)) > 3.0
    # the closure residual is a metric of every run
    assert 0 < metrics(b2)["max_closure_residual_m"] < 1e-8


def test_realistic_scenario_runs_on_the_mujoco_plant(shang):
    """Parameter, friction (with Stribeck) and calibration mismatch drawn by the scenario
    go into the MuJoCo plant's MJCF; the controller keeps the nominal model."""
    traj = paper_circle(duration=0.3)
    true = REALISTIC.true_mechanism(shang, seed=3)
    assert true.params != shang.params
    plant = REALISTIC.wrap_plant(MujocoPlant(true))
    ctrl = REALISTIC.wrap_controller(_apd(shang, traj))
    r = simulate(plant, ctrl, traj, shang, TS)
    assert r.stable, r.failure
    rigid = simulate(
        REALISTIC.wrap_plant(RigidPlant(true)),
        REALISTIC.wrap_controller(_apd(shang, traj)),
        traj,
        shang,
        TS,
    )
    # the same mismatched machine on both plants: the same tracking, to 10 % of its error
    assert np.max(np.abs(r.e_a - rigid.e_a)) < 0.1 * np.max(np.abs(rigid.e_a))
    assert 0 < metrics(r)["max_closure_residual_m"] < 1e-7
    assert isinstance(plant, Plant)
