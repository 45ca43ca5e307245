"""The sampled-data closed loop against physics and closed forms (issue #3).

Nothing here compares with numbers from an earlier run: every expectation is an
analytic solution, a Lyapunov inequality, a convergence order or an identity. The
numbers quoted in comments were measured once to size tolerances (shang2009 preset,
numpy/numba of the venv) and are *not* asserted.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rapm.control import ComputedTorque, Coordination
from rapm.experiments.run import Experiment, run
from rapm.results.output import _clean
from rapm.results.report import metrics_table
from rapm.simulation.integrators import rk4_advance, rk4_step
from rapm.simulation.loop import simulate
from rapm.simulation.result import METRIC_KEYS, RunResult, metrics
from rapm.simulation.rigid import DEFAULT_SUBSTEPS, RigidPlant
from rapm.simulation.scenario import IDEAL
from rapm.trajectories import paper_circle


# ----------------------------------------------------- computed torque: closed form
def _ct_mismatch(m, ts, omega=138.0, zeta=0.7, horizon=0.08):
    """Relative max mismatch between the simulated task error and the closed-form
    solution of e'' + Kv e' + Kp e = 0 with the run's e(0), e'(0)."""
    traj = paper_circle(duration=horizon)
    ctl = ComputedTorque(m, traj, ts, Kp=omega**2, Kv=2 * zeta * omega, friction_velocity="none")
    plant = RigidPlant(m, substeps=2, friction=False)  # exact model, no friction
    r = simulate(plant, ctl, traj, m, ts)
    assert r.stable, r.failure
    # simulate() starts the plant at rest at qe_d(0): e(0) = 0, e'(0) = dqe_d(0) - 0
    e0 = r.e_task[0]
    de0 = traj.evaluate(0.0)[1] - r.dqe[0]
    np.testing.assert_array_equal(e0, [0.0, 0.0])
    wd = omega * math.sqrt(1 - zeta**2)
    decay = np.exp(-zeta * omega * r.t)
    e_cf = decay[:, None] * (
        np.outer(np.cos(wd * r.t), e0) + np.outer(np.sin(wd * r.t) / wd, de0 + zeta * omega * e0)
    )
    return np.max(np.abs(r.e_task - e_cf)) / np.max(np.abs(e_cf))


def test_computed_torque_gives_the_linear_error_dynamics(shang):
    """Exact model, no friction: e(t) follows the damped oscillator, and the mismatch
    is the sampled-data effect (ZOH + backward-difference velocity, both O(T_s)): it
    halves with T_s. Measured: 3.6 % at 0.2 ms, 1.8 % at 0.1 ms, 0.9 % at 0.05 ms."""
    mis = {ts: _ct_mismatch(shang, ts) for ts in (2e-4, 1e-4, 5e-5)}
    assert mis[1e-4] < 0.03
    # first order in T_s: the control law, not luck
    assert 1.7 < mis[2e-4] / mis[1e-4] < 2.3
    assert 1.7 < mis[1e-4] / mis[5e-5] < 2.3


def test_computed_torque_with_wrong_gains_does_not_match(shang):
    """The closed-form comparison can fail: with the plant tuned to omega = 138 rad/s,
    a closed form for another frequency is far off."""
    traj = paper_circle(duration=0.08)
    ctl = ComputedTorque(shang, traj, 1e-4, Kp=90.0**2, Kv=2 * 0.7 * 90.0, friction_velocity="none")
    r = simulate(RigidPlant(shang, substeps=2, friction=False), ctl, traj, shang, 1e-4)
    w, z = 138.0, 0.7
    wd = w * math.sqrt(1 - z * z)
    e_cf = np.outer(np.exp(-z * w * r.t) * np.sin(wd * r.t) / wd, traj.evaluate(0.0)[1])
    assert np.max(np.abs(r.e_task - e_cf)) / np.max(np.abs(e_cf)) > 0.2


# --------------------------------------------------- coordination: Lyapunov function
def _lyapunov_run(m, ts, map_, horizon, friction=False):
    """Own loop over the protocols (simulate() does not keep controller signals).

    Returns V = 1/2 s^T Me s with s from the controller and Me at the estimated state,
    and the same V with s corrected to the true velocity (s depends on the velocity
    only through e_t' = qe_d' - qe')."""
    traj = paper_circle(duration=horizon)
    ctl = Coordination(m, traj, ts, map=map_, friction_velocity="measured" if friction else "none")
    plant = RigidPlant(m, substeps=2, friction=friction)
    plant.reset(traj.evaluate(0.0)[0], np.zeros(2))
    ctl.reset(plant.measure())
    V, V_true = [], []
    for k in range(round(horizon / ts) + 1):
        tau = ctl.step(k, k * ts, plant.measure())
        sig = ctl.signals()
        Me, _ = m.task_dynamics(sig["qe_hat"], sig["dqe_hat"])
        s = sig["s"]
        s_true = s + sig["dqe_hat"] - plant.state()[1]
        V.append(0.5 * s @ Me @ s)
        V_true.append(0.5 * s_true @ Me @ s_true)
        assert np.all(np.isfinite(tau))
        plant.advance(tau, ts)
    return np.array(V), np.array(V_true)


@pytest.mark.parametrize("map_", ["pinv", "transpose"])
def test_coordination_lyapunov_function_never_increases(shang, map_):
    """The paper's argument: Me s' + Ce s + Kd s = 0, V' = -s^T Kd s <= 0.

    At T_s = 0.1 ms, ideal plant, exact model, friction off in plant AND model. Friction
    is off because its compensation cannot be exact in a sampled loop: the model uses
    sgn() at backward-difference rates, the plant tanh-smoothed friction at the true
    rates; at each joint-rate reversal the mismatch (up to 2 F_c = 0.7 N m) is a
    disturbance that makes V grow while s is small (measured with friction on: V rose
    by 4e-7 V(0) near t = 0.14 s, against < 5e-9 V(0) with it off).

    The velocity step of the paper circle needs a huge first acceleration; the backward
    difference sees only half of it at k = 1, so V from the *estimated* s jumps at the
    first sample (an O(T_s) artefact, checked below). From k = 1 on, and from k = 0 with
    the true velocity, V never increases beyond round-off-sized steps. Measured max
    increase: pinv 5e-11 V(0), transpose 5e-9 V(0).
    """
    V, V_true = _lyapunov_run(shang, 1e-4, map_, horizon=0.15)
    tol = 1e-7 * V[0]
    assert np.max(np.diff(V[1:])) <= tol
    assert np.max(np.diff(V_true)) <= tol
    assert V[-1] < 1e-4 * V[0]  # and it decays (s -> 0)


@pytest.mark.parametrize("map_", ["pinv", "transpose"])
def test_first_sample_jump_of_v_is_the_velocity_estimator(shang, map_):
    """The k = 0 -> 1 increase of V (estimated s) halves with T_s: the backward
    difference lags by half a sample, not a flaw of the law. Measured: pinv 0.42 %,
    transpose 13 % of V(0) at 0.1 ms."""
    jump = {}
    for ts in (1e-4, 5e-5):
        V, V_true = _lyapunov_run(shang, ts, map_, horizon=5 * ts)
        jump[ts] = (V[1] - V[0]) / V[0]
        assert V_true[1] < V_true[0]
    assert jump[5e-5] > 0
    assert 1.6 < jump[1e-4] / jump[5e-5] < 2.4


# --------------------------------------------------------------------- convergence
@pytest.mark.parametrize(
    ("kind", "opts", "ts"),
    [
        ("apd", {}, 0.002),
        ("coordination", {"map": "pinv"}, 0.002),
        # the literal map only at a sample time where it is stable (see below)
        ("coordination", {"map": "transpose"}, 0.0005),
    ],
)
def test_apd_and_coordination_converge_on_the_ideal_plant(shang, kind, opts, ts):
    """The velocity step at t = 0 is an initial error; on the ideal plant (plant =
    model, friction compensated) it dies out. Measured: APD 0.71 mm -> 0.012 mm,
    coordination (pinv) 0.42 mm -> 0.014 mm (t < 0.1 s vs t >= 0.5 s); the literal
    map at 0.5 ms has a smaller transient (its R S^T D S term is ~40x stiffer)."""
    r = run(Experiment(controller=kind, controller_options=opts, sample_time=ts, duration=0.8))
    assert r.stable, r.failure
    et = np.linalg.norm(r.e_task, axis=1)
    early, late = np.max(et[r.t < 0.1]), np.max(et[r.t >= 0.5])
    assert early > 2e-5  # there is a transient to speak of (far above round-off)
    assert late < 0.1 * early
    ea = np.max(np.abs(r.e_a), axis=1)
    assert np.max(ea[r.t >= 0.5]) < 0.1 * np.max(ea[r.t < 0.1])


# ---------------------------------------------------------------- divergence
def _assert_reported_unstable(r, model_P, n_full):
    assert r.stable is False
    assert r.failure
    assert 0 < len(r.t) < n_full  # partial data, stopped early
    for k, v in r.arrays().items():
        assert len(v) == len(r.t), k
    m = metrics(r, model_P)
    assert m["stable"] is False and "unstable" in m["note"]
    steady = metrics(r, model_P, after=0.3)
    for key in METRIC_KEYS:
        assert steady[key] is None  # no samples there: nothing, not NaN
    # the empty window's verdict still says the run diverged, and when
    assert steady["verdict"] == f"diverged at {r.t[-1]:.3g} s"
    # what is written: strict JSON (no NaN) and a table with no "nan"
    for mm in (m, steady):
        json.dumps(_clean(mm), allow_nan=False)
    table = metrics_table({"x": m, "y": steady})
    assert "nan" not in table.lower()
    return m


def test_literal_transpose_map_diverges_at_2ms(shang):
    """Notes section 4 predict the literal eps_e = S^T eps_a unstable at T_s = 2 ms with
    R = 30 (an error pole near 1250 1/s). Observed: diverged (20 mm) by t = 14 ms; also
    unstable at 1 ms and with R = 10; stable at 0.5 ms and with R <= 5, as the notes'
    nonlinear simulation says."""
    r = run(Experiment(controller="coordination", controller_options={"map": "transpose"}))
    m = _assert_reported_unstable(r, shang.P, round(1.4 / 0.002) + 1)
    assert "diverged" in r.failure
    # partial data is finite and the metrics of it are numbers
    assert np.all(np.isfinite(r.qe)) and np.all(np.isfinite(r.tau))
    for key in METRIC_KEYS:
        assert np.all(np.isfinite(m[key])), key
    # the same law with the dimensionally consistent map is stable
    assert run(Experiment(controller="coordination", controller_options={"map": "pinv"})).stable


def test_absurd_gains_leave_the_workspace_and_are_reported(shang):
    r = run(Experiment(controller="apd", controller_options={"Kp": 1e9}, duration=0.2))
    _assert_reported_unstable(r, shang.P, 101)
    assert "reach" in r.failure


class _NaNAt:
    """A protocol controller that returns zeros, then NaN at sample ``k_bad``."""

    name = "nan_at"
    n = 3

    def __init__(self, k_bad):
        self.k_bad = k_bad

    def reset(self, qa):
        pass

    def step(self, k, t, qa):
        return np.full(3, np.nan) if k == self.k_bad else np.zeros(3)

    def signals(self):
        return {}


def test_non_finite_torque_is_reported_and_never_presented_as_a_number(shang):
    r = simulate(RigidPlant(shang), _NaNAt(5), paper_circle(), shang)
    m = _assert_reported_unstable(r, shang.P, 701)
    # the sample whose torque was not finite is not kept: the partial data is finite
    assert "non-finite torque" in r.failure and len(r.t) == 5
    assert np.all(np.isfinite(r.tau))
    cleaned = _clean(m)
    assert cleaned["control_energy"] == pytest.approx(float(np.sum(r.tau**2) * r.sample_time))
    assert all(v is not None for v in cleaned["peak_torque_Nm"])
    assert m["note"].startswith("unstable run")


# --------------------------------------------------------------- the integrator
def _rk4_order(m, x0, tau, horizon, steps, friction):
    ref, status = rk4_advance(m.P, m.me, x0, tau, horizon, 4096, friction, 1e-3)
    assert status == -1
    err = []
    for n in steps:
        x, status = rk4_advance(m.P, m.me, x0, tau, horizon, n, friction, 1e-3)
        assert status == -1
        err.append(np.linalg.norm(x - ref))
    h = horizon / np.array(steps)
    return np.polyfit(np.log(h), np.log(err), 1)[0], err


@pytest.mark.parametrize("friction", [False, True])
def test_rk4_plant_step_is_fourth_order(shang, friction):
    """From a state whose joint rates keep their sign over the horizon (so the smoothed
    friction is a smooth, non-stiff term), RK4 error vs a fine reference falls as h^4."""
    ang = 1.05
    x0 = np.array([0.29, 0.25, 0.2 * math.cos(ang), 0.2 * math.sin(ang)])
    tau = np.array([0.5, -0.5, 0.5])
    horizon = 0.05
    # premise: no joint rate crosses zero
    x = x0
    signs = np.sign(shang.active_velocity(x[:2], x[2:]))
    for _ in range(100):
        x, _ = rk4_advance(shang.P, shang.me, x, tau, horizon / 100, 4, friction, 1e-3)
        dqa = shang.active_velocity(x[:2], x[2:])
        assert np.all(np.sign(dqa) == signs) and np.min(np.abs(dqa)) > 0.1
    slope, err = _rk4_order(shang, x0, tau, horizon, (1, 2, 4, 8, 16), friction)
    assert err[-1] > 1e-13  # above the round-off floor, so the fit means something
    assert 3.7 < slope < 4.3


def test_rk4_advance_is_repeated_rk4_step(shang):
    x0 = np.array([0.29, 0.26, 0.1, -0.05])
    tau = np.array([1.0, 0.0, -1.0])
    y = x0
    for _ in range(5):
        y, status = rk4_step(shang.P, shang.me, y, tau, 0.002 / 5, True, 1e-3)
        assert status == -1
    x, _ = rk4_advance(shang.P, shang.me, x0, tau, 0.002, 5, True, 1e-3)
    np.testing.assert_array_equal(x, y)


def test_default_substeps_converge_in_closed_loop(shang):
    """Closed-loop APD on the paper circle, ideal scenario (plant friction on, with its
    velocity reversals): 10 substeps per 2 ms (the default) vs 40 differ by < 1e-3 of
    the tracking error magnitude. Measured: max |e_a(10) - e_a(40)| = 8.2e-7 rad
    against max |e_a| = 3.3e-3 rad (2.5e-4 relative). (With quantized encoders the
    difference is a whole quantum, 4.8e-5 rad: rounding, not integration.)"""
    assert DEFAULT_SUBSTEPS == 10
    r10, r40 = (run(Experiment(controller="apd", scenario=IDEAL, substeps=n)) for n in (10, 40))
    assert r10.stable and r40.stable
    scale = np.max(np.abs(r40.e_a))
    assert np.max(np.abs(r10.e_a - r40.e_a)) < 1e-3 * scale
    scale_t = np.max(np.linalg.norm(r40.e_task, axis=1))
    assert np.max(np.linalg.norm(r10.e_task - r40.e_task, axis=1)) < 1e-3 * scale_t


# -------------------------------------------------------------- loop timing contract
class _Plant:
    """A recording protocol plant (fixed encoders)."""

    n = 3

    def __init__(self, m):
        self.m = m
        self.log = []

    def reset(self, qe, dqe):
        self.log.append(("reset", np.array(qe), np.array(dqe)))
        self.qe = np.array(qe)

    def advance(self, tau, duration):
        self.log.append(("advance", np.array(tau), duration))

    def measure(self):
        return self.m.inverse_kinematics(self.qe)

    def state(self):
        return self.qe.copy(), np.zeros(2)

    def closure_residual(self):
        return 0.0


class _Clock:
    name = "clock"
    n = 3

    def reset(self, qa):
        self.calls = []

    def step(self, k, t, qa):
        self.calls.append((k, t))
        return np.full(3, float(k))

    def signals(self):
        return {}


def test_loop_zero_order_hold_timing(shang):
    traj = paper_circle(duration=0.01)
    plant, ctl = _Plant(shang), _Clock()
    r = simulate(plant, ctl, traj, shang, 0.002, max_task_error=1.0)
    assert r.stable
    assert [k for k, _ in ctl.calls] == list(range(6))
    np.testing.assert_allclose([t for _, t in ctl.calls], 0.002 * np.arange(6), atol=1e-15)
    kind, qe0, dqe0 = plant.log[0]
    assert kind == "reset"
    np.testing.assert_allclose(qe0, traj.evaluate(0.0)[0])
    np.testing.assert_array_equal(dqe0, [0.0, 0.0])  # from rest
    adv = [e for e in plant.log if e[0] == "advance"]
    assert len(adv) == 5  # the torque of the last sample is not applied
    for k, (_, tau, dur) in enumerate(adv):
        assert dur == 0.002
        np.testing.assert_array_equal(tau, np.full(3, float(k)))  # tau_k held on [t_k, t_k+1)


# ------------------------------------------------------------------- metrics
def _synthetic(rng, N=50, ts=0.002):
    t = np.arange(N) * ts
    qa_d = rng.uniform(-3, 3, (N, 3))
    qa = qa_d - rng.normal(scale=1e-3, size=(N, 3))
    qe_d = 0.29 + rng.normal(scale=1e-2, size=(N, 2))
    qe = qe_d - rng.normal(scale=1e-4, size=(N, 2))
    tau = rng.normal(scale=5.0, size=(N, 3))
    return RunResult(
        controller="synthetic",
        t=t,
        qa=qa,
        qa_d=qa_d,
        qe=qe,
        dqe=np.zeros((N, 2)),
        qe_d=qe_d,
        dqe_d=np.zeros((N, 2)),
        tau=tau,
        inconsistency=np.zeros((N, 3)),
        qe_hat=qe,
        closure_residual=np.zeros(N),
        stable=True,
        sample_time=ts,
    )


def test_metrics_on_known_arrays(rng):
    r = _synthetic(rng)
    m = metrics(r)
    e = r.qa_d - r.qa
    eps = np.column_stack([e[:, 0] - e[:, 1], e[:, 1] - e[:, 2], e[:, 2] - e[:, 0]])
    et = np.hypot(*(r.qe_d - r.qe).T)
    np.testing.assert_allclose(m["rms_tracking_error_rad"], np.sqrt((e**2).mean(0)), rtol=1e-12)
    np.testing.assert_allclose(m["max_tracking_error_rad"], np.abs(e).max(0), rtol=1e-12)
    np.testing.assert_allclose(m["rms_coordination_error_rad"], np.sqrt((eps**2).mean(0)))
    np.testing.assert_allclose(m["max_coordination_error_rad"], np.abs(eps).max(0), rtol=1e-12)
    assert m["rms_task_error_m"] == pytest.approx(np.sqrt((et**2).mean()), rel=1e-12)
    assert m["max_task_error_m"] == pytest.approx(et.max(), rel=1e-12)
    np.testing.assert_allclose(m["rms_torque_Nm"], np.sqrt((r.tau**2).mean(0)), rtol=1e-12)
    np.testing.assert_allclose(m["peak_torque_Nm"], np.abs(r.tau).max(0), rtol=1e-12)
    # control energy = sum over samples of tau^T tau times T_s (held torques)
    assert m["control_energy"] == pytest.approx(np.sum(r.tau**2) * 0.002, rel=1e-12)
    assert m["stable"] is True and "note" not in m
    # a window starts at the first sample at or after `after`
    w = metrics(r, after=r.t[10])
    assert w["peak_torque_Nm"] == pytest.approx(np.abs(r.tau[10:]).max(0).tolist())
    np.testing.assert_allclose(w["rms_tracking_error_rad"], np.sqrt((e[10:] ** 2).mean(0)))
    np.testing.assert_allclose(w["max_coordination_error_rad"], np.abs(eps[10:]).max(0))
    assert w["rms_task_error_m"] == pytest.approx(np.sqrt((et[10:] ** 2).mean()), rel=1e-12)
    assert w["verdicts"]["tracking"]["max_task_error_m"] == pytest.approx(et[10:].max())
    assert w["control_energy"] == pytest.approx(np.sum(r.tau[10:] ** 2) * 0.002, rel=1e-12)


def test_tracking_error_wraps_across_pi(rng):
    r = _synthetic(rng, N=4)
    r.qa_d = np.array([[math.pi - 1e-3, 0.0, 0.0]] * 4)
    r.qa = np.array([[-math.pi + 1e-3, 0.0, 0.0]] * 4)  # 2 mrad apart across the cut
    np.testing.assert_allclose(r.e_a[:, 0], -2e-3, atol=1e-12)
    m = metrics(r)
    assert m["max_tracking_error_rad"][0] == pytest.approx(2e-3, rel=1e-9)
    assert m["max_coordination_error_rad"][0] == pytest.approx(2e-3, rel=1e-9)
