"""The discrete controllers, one sample at a time, against the printed equations.

Every expected value is rebuilt here from the equations (eqs. 2-16 and 24 of Shang,
Cong & Jiang 2009) with plain numpy (``np.linalg.pinv``, ``lstsq``) and the public
model API: the kernels are checked, not copied.
"""

from __future__ import annotations

import numpy as np
import pytest

from rapm.control import (
    APD,
    BUILTINS,
    ComputedTorque,
    Controller,
    Coordination,
    EncoderObserver,
    JointPD,
    OneSampleDelay,
    TorqueSaturation,
    make_controller,
)
from rapm.control.coordination import map_to_task, neighbour_differences
from rapm.control.params import gain_matrix as Gains
from rapm.dynamics.distribution import distribute_min_norm
from rapm.errors import ParameterError
from rapm.simulation.base import Plant
from rapm.simulation.loop import simulate
from rapm.simulation.rigid import RigidPlant
from rapm.simulation.wrappers import QuantizedEncoders
from rapm.trajectories import paper_circle

TS = 0.002
D3 = np.array([[1.0, -1.0, 0.0], [0.0, 1.0, -1.0], [-1.0, 0.0, 1.0]])  # eq. (6)


def _readings(m, n_steps=3, seed=1):
    """Encoder readings of a machine moving near the circle start, slightly off it
    (so every error term is non-zero): consistent readings ``IK(qe_k)``."""
    rng = np.random.default_rng(seed)
    traj = paper_circle()
    q0 = traj.evaluate(0.0)[0] + np.array([0.4e-3, -0.3e-3])
    v = np.array([-0.15, 0.04])
    qes = [q0 + k * TS * v + 1e-6 * rng.standard_normal(2) for k in range(n_steps)]
    return traj, qes, [m.inverse_kinematics(q) for q in qes]


def _observer_expectation(m, qas, k):
    """qe_hat, dqa_hat, dqe_hat at sample k from the definition (backward difference;
    at k = 0 the machine is taken at rest)."""
    qe = m.forward_kinematics(qas[k])
    dqa = np.zeros(m.n) if k == 0 else (qas[k] - qas[k - 1]) / TS
    S = m.jacobian(qe)
    dqe = np.linalg.lstsq(S, dqa, rcond=None)[0]
    return qe, dqa, dqe, S


# ------------------------------------------------------------------ distribution
def test_min_norm_distribution_solves_and_is_minimal(shang, rng):
    for _ in range(20):
        qe = np.array([0.29, 0.25]) + 0.03 * rng.uniform(-1, 1, 2)
        S = shang.jacobian(qe)
        tau_e = rng.normal(size=2) * 10
        tau = distribute_min_norm(S, tau_e)
        np.testing.assert_allclose(S.T @ tau, tau_e, rtol=1e-12, atol=1e-12)
        # minimum norm = the pseudo-inverse solution, orthogonal to the null space of S^T
        np.testing.assert_allclose(tau, np.linalg.pinv(S.T) @ tau_e, rtol=1e-10, atol=1e-12)
        null = np.linalg.svd(S.T)[2][-1]
        assert abs(null @ tau) < 1e-10 * np.linalg.norm(tau)
        # any other solution is larger
        assert np.linalg.norm(tau + 0.1 * null) > np.linalg.norm(tau)


def test_map_to_task_transpose_and_pinv_identities(shang, rng):
    for _ in range(20):
        qe = np.array([0.29, 0.25]) + 0.03 * rng.uniform(-1, 1, 2)
        S = shang.jacobian(qe)
        v = rng.normal(size=3)
        np.testing.assert_allclose(map_to_task(S, v, False), S.T @ v, rtol=1e-13)
        expect = np.linalg.solve(S.T @ S, S.T @ v)  # (S^T S)^-1 S^T v
        np.testing.assert_allclose(map_to_task(S, v, True), expect, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(map_to_task(S, v, True), np.linalg.pinv(S) @ v, rtol=1e-10)


def test_neighbour_differences_are_cyclic_and_sum_to_zero(rng):
    for n in (3, 4, 5):
        e = rng.normal(size=n)
        eps = neighbour_differences(e)
        np.testing.assert_array_equal(eps, [e[i] - e[(i + 1) % n] for i in range(n)])
        assert abs(eps.sum()) < 1e-14
    e = rng.normal(size=3)
    np.testing.assert_allclose(neighbour_differences(e), D3 @ e, rtol=1e-15)
    # equal joint errors are perfectly coordinated
    np.testing.assert_array_equal(neighbour_differences(np.full(3, 0.7)), np.zeros(3))


# ---------------------------------------------------------------------- observer
def test_observer_fk_is_exact_and_velocity_is_backward_difference(shang):
    _, qes, qas = _readings(shang, 4)
    obs = EncoderObserver(shang, TS)
    obs.reset(qas[0])
    for k in range(4):
        qe, r, dqa, dqe = obs.update(qas[k])
        _, exp_dqa, exp_dqe, _ = _observer_expectation(shang, qas, k)
        np.testing.assert_allclose(qe, qes[k], atol=1e-12)  # consistent encoders: exact
        assert np.max(np.abs(r)) < 1e-10  # ... and no inconsistency
        np.testing.assert_allclose(dqa, exp_dqa, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(dqe, exp_dqe, rtol=1e-9, atol=1e-12)


def test_observer_filtered_velocity_is_first_order_low_pass(shang):
    _, _, qas = _readings(shang, 5)
    fc = 80.0
    obs = EncoderObserver(shang, TS, velocity="filtered", cutoff_hz=fc)
    a = np.exp(-2 * np.pi * fc * TS)
    obs.reset(qas[0])
    prev = np.zeros(3)
    for k in range(5):
        _, _, dqa, _ = obs.update(qas[k])
        raw = np.zeros(3) if k == 0 else (qas[k] - qas[k - 1]) / TS
        prev = a * prev + (1 - a) * raw
        np.testing.assert_allclose(dqa, prev, rtol=1e-12, atol=1e-14)


def test_observer_backward_difference_wraps_at_pi(shang):
    _, _, qas = _readings(shang, 2)
    obs = EncoderObserver(shang, TS)
    obs.reset(qas[0])
    obs.update(qas[0])
    shifted = qas[1] + np.array([0.0, 2 * np.pi, -2 * np.pi])  # same machine pose
    qe, _, dqa, _ = obs.update(shifted)
    np.testing.assert_allclose(dqa, (qas[1] - qas[0]) / TS, rtol=1e-9)
    np.testing.assert_allclose(qe, shang.forward_kinematics(qas[1]), atol=1e-12)


def test_observer_inconsistent_encoders_show_a_residual(shang):
    _, qes, qas = _readings(shang, 1)
    obs = EncoderObserver(shang, TS)
    bad = qas[0] + np.array([0.0, 0.0, 1e-3])
    obs.reset(bad)
    qe, r, _, _ = obs.update(bad)
    assert np.max(np.abs(r)) > 1e-5  # three encoders, two DOF: the residual shows it
    assert np.linalg.norm(qe - qes[0]) < 1e-3


# -------------------------------------------------------------------------- APD
def _apd_expected(m, traj, qas, k, Kp, Kv):
    qe, _, dqe, S = _observer_expectation(m, qas, k)
    qd, dqd, ddqd = traj.evaluate(k * TS)
    Me, Ce = m.task_dynamics(qe, dqe)
    tau_e = Me @ ddqd + Ce @ dqd + Kp * (qd - qe) + Kv * (dqd - dqe)
    return np.linalg.pinv(S.T) @ tau_e, S, tau_e


def test_apd_is_eq_24_and_distributes_with_min_norm(shang):
    traj, _, qas = _readings(shang, 3)
    ctl = APD(shang, traj, TS, Kp=35000.0, Kv=300.0, friction_velocity="none")
    ctl.reset(qas[0])
    for k in range(3):
        tau = ctl.step(k, k * TS, qas[k])
        exp, S, tau_e = _apd_expected(shang, traj, qas, k, 35000.0, 300.0)
        np.testing.assert_allclose(tau, exp, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(S.T @ tau, tau_e, rtol=1e-9, atol=1e-9)  # S^T tau = tau_e


@pytest.mark.parametrize("mode", ["measured", "desired", "none"])
def test_apd_friction_velocity_options(shang, mode):
    traj, _, qas = _readings(shang, 3)
    ref = APD(shang, traj, TS, friction_velocity="none")
    ctl = APD(shang, traj, TS, friction_velocity=mode)
    ref.reset(qas[0])
    ctl.reset(qas[0])
    for k in range(3):
        d = ctl.step(k, k * TS, qas[k]) - ref.step(k, k * TS, qas[k])
        qd, dqd, _ = traj.evaluate(k * TS)
        _, dqa, _, _ = _observer_expectation(shang, qas, k)
        expect = {
            "measured": shang.friction(dqa),  # sign, no smoothing, at the estimated rates
            "desired": shang.friction(shang.active_velocity(qd, dqd)),
            "none": np.zeros(3),
        }[mode]
        np.testing.assert_allclose(d, expect, rtol=1e-9, atol=1e-12)
    assert ctl.settings()["friction_velocity"] == mode


# ------------------------------------------------------------------ coordination
def _coordination_expected(m, traj, qas, map_, R, P, Kd, eps_rate="no_sdot"):
    """Eqs. (2)-(16) step by step, for the reading sequence ``qas``."""
    out = []
    integ = np.zeros(2)
    eps_prev = None
    for k in range(len(qas)):
        qe, dqa, dqe, S = _observer_expectation(m, qas, k)
        qd, dqd, ddqd = traj.evaluate(k * TS)
        qad = m.inverse_kinematics(qd)
        dqad = m.active_velocity(qd, dqd)
        e_a = qad - qas[k]  # (2)
        eps_a = D3 @ e_a  # (6)
        deps_a = D3 @ (dqad - dqa)
        Mp = S.T if map_ == "transpose" else np.linalg.pinv(S)  # (8) or S^+
        eps_e = Mp @ eps_a
        if eps_rate == "no_sdot":
            deps_e = Mp @ deps_a
        else:
            deps_e = np.zeros(2) if eps_prev is None else (eps_e - eps_prev) / TS
        eps_prev = eps_e
        integ = integ + TS * eps_e  # rectangle rule incl. the current sample
        e_t, de_t = qd - qe, dqd - dqe
        e_cc = e_t + R * integ  # (9)
        de_cc = de_t + R * eps_e  # (10)
        s = de_cc + P * e_cc  # (11)
        dqer = dqd + R * eps_e + P * e_cc  # (13)
        ddqer = ddqd + R * deps_e + P * de_cc  # (14)
        Me, Ce = m.task_dynamics(qe, dqe)
        tau_e = Me @ ddqer + Ce @ dqer + Kd * s  # (15) without friction
        out.append((np.linalg.pinv(S.T) @ tau_e, s, eps_e, S))
    return out


@pytest.mark.parametrize("map_", ["transpose", "pinv"])
@pytest.mark.parametrize("eps_rate", ["no_sdot", "difference"])
def test_coordination_is_eqs_2_to_16(shang, map_, eps_rate):
    traj, _, qas = _readings(shang, 4)
    R, P, Kd = 30.0, 100.0, 210.0
    ctl = Coordination(
        shang, traj, TS, R=R, P=P, Kd=Kd, map=map_, eps_rate=eps_rate, friction_velocity="none"
    )
    assert ctl.name == f"coordination_{map_}"
    ctl.reset(qas[0])
    expected = _coordination_expected(shang, traj, qas, map_, R, P, Kd, eps_rate)
    for k in range(4):
        tau = ctl.step(k, k * TS, qas[k])
        exp_tau, exp_s, exp_eps_e, _ = expected[k]
        sig = ctl.signals()
        np.testing.assert_allclose(sig["eps_e"], exp_eps_e, rtol=1e-8, atol=1e-13)
        np.testing.assert_allclose(sig["s"], exp_s, rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(tau, exp_tau, rtol=1e-8, atol=1e-9)


def test_coordination_reset_forgets_the_integral(shang):
    traj, _, qas = _readings(shang, 3)
    ctl = Coordination(shang, traj, TS, map="pinv")
    first = []
    ctl.reset(qas[0])
    for k in range(3):
        first.append(ctl.step(k, k * TS, qas[k]))
    ctl.reset(qas[0])
    for k in range(3):
        np.testing.assert_array_equal(ctl.step(k, k * TS, qas[k]), first[k])


def test_coordination_friction_in_task_or_joint_space(shang):
    """Eq. (15) puts S^T f_a inside tau_e (then distributes); "joint" adds f_a like APD.
    Same task-space effect, different actuator torques (by the null-space part of f_a)."""
    traj, _, qas = _readings(shang, 3)
    kw = dict(map="pinv", friction_velocity="measured")
    none = Coordination(shang, traj, TS, map="pinv", friction_velocity="none")
    task = Coordination(shang, traj, TS, friction="task", **kw)
    joint = Coordination(shang, traj, TS, friction="joint", **kw)
    for c in (none, task, joint):
        c.reset(qas[0])
    for k in range(3):
        t0, tt, tj = (c.step(k, k * TS, qas[k]) for c in (none, task, joint))
        _, dqa, _, S = _observer_expectation(shang, qas, k)
        f = shang.friction(dqa)
        np.testing.assert_allclose(tj - t0, f, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(tt - t0, np.linalg.pinv(S.T) @ (S.T @ f), atol=1e-9)
        np.testing.assert_allclose(S.T @ (tt - t0), S.T @ (tj - t0), atol=1e-9)
        if k > 0:  # moving: f_a is not in the range of S, so the torques really differ
            assert np.linalg.norm(tt - tj) > 1e-3


# --------------------------------------------------------------- computed torque
def test_computed_torque_law(shang):
    traj, _, qas = _readings(shang, 3)
    w, z = 100.0, 0.8
    ctl = ComputedTorque(shang, traj, TS, Kp=w * w, Kv=2 * z * w, friction_velocity="none")
    ctl.reset(qas[0])
    for k in range(3):
        tau = ctl.step(k, k * TS, qas[k])
        qe, _, dqe, S = _observer_expectation(shang, qas, k)
        qd, dqd, ddqd = traj.evaluate(k * TS)
        Me, Ce = shang.task_dynamics(qe, dqe)
        v = ddqd + 2 * z * w * (dqd - dqe) + w * w * (qd - qe)
        np.testing.assert_allclose(S.T @ tau, Me @ v + Ce @ dqe, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(tau, np.linalg.pinv(S.T) @ (Me @ v + Ce @ dqe), atol=1e-9)


def test_joint_pd_law(shang):
    traj, _, qas = _readings(shang, 3)
    ctl = JointPD(shang, traj, TS, Kp=1500.0, Kd=13.0, friction_velocity="none")
    ctl.reset(qas[0])
    for k in range(3):
        tau = ctl.step(k, k * TS, qas[k])
        _, dqa, _, _ = _observer_expectation(shang, qas, k)
        qd, dqd, _ = traj.evaluate(k * TS)
        exp = 1500.0 * (shang.inverse_kinematics(qd) - qas[k]) + 13.0 * (
            shang.active_velocity(qd, dqd) - dqa
        )
        np.testing.assert_allclose(tau, exp, rtol=1e-9, atol=1e-9)


# -------------------------------------------------------------------- wrappers
class _Recorder:
    """A protocol controller returning ``k + [0, 0.1, 0.2]`` at sample k."""

    name = "recorder"
    n = 3

    def reset(self, qa):
        self.resets = getattr(self, "resets", 0) + 1

    def step(self, k, t, qa):
        return k + np.array([0.0, 0.1, 0.2])

    def signals(self):
        return {"k": 1}

    def settings(self):
        return {"kind": "recorder"}


def test_one_sample_delay_and_saturation_compose():
    inner = _Recorder()
    ctl = TorqueSaturation(OneSampleDelay(inner), [1.5, 2.0, 2.5])
    assert isinstance(ctl, Controller)
    assert ctl.name == "recorder" and ctl.n == 3
    ctl.reset(np.zeros(3))
    assert inner.resets == 1
    out = np.array([ctl.step(k, k * TS, np.zeros(3)) for k in range(5)])
    expected = np.vstack([np.zeros(3)] + [k + np.array([0.0, 0.1, 0.2]) for k in range(4)])
    np.testing.assert_array_equal(out, np.clip(expected, -np.array([1.5, 2.0, 2.5]), [1.5, 2, 2.5]))
    assert ctl.signals() == {"k": 1} and ctl.settings() == {"kind": "recorder"}
    # reset forgets the pending torque
    ctl.reset(np.zeros(3))
    np.testing.assert_array_equal(ctl.step(0, 0.0, np.zeros(3)), np.zeros(3))


def test_saturation_refuses_bad_limit():
    for bad in (0.0, -1.0, np.inf, [1.0, np.nan, 1.0]):
        with pytest.raises(ParameterError, match="torque_limit"):
            TorqueSaturation(_Recorder(), bad)


CONTROLLERS = [
    ("apd", {}),
    ("coordination", {"map": "pinv"}),
    ("computed_torque", {}),
    ("pd", {}),
]
PLANT_WRAPS = {
    "rigid": lambda p: p,
    "quantized": lambda p: QuantizedEncoders(p, 2 * np.pi / 2**17),
}
CTL_WRAPS = {
    "bare": lambda c: c,
    "delay": OneSampleDelay,
    "saturation": lambda c: TorqueSaturation(c, 60.0),
    "delay+saturation": lambda c: TorqueSaturation(OneSampleDelay(c), 60.0),
}


@pytest.mark.parametrize(("kind", "opts"), CONTROLLERS, ids=[c[0] for c in CONTROLLERS])
@pytest.mark.parametrize("pw", sorted(PLANT_WRAPS))
@pytest.mark.parametrize("cw", sorted(CTL_WRAPS))
def test_every_controller_runs_on_every_plant(shang, kind, opts, pw, cw):
    traj = paper_circle(duration=0.2)
    plant = PLANT_WRAPS[pw](RigidPlant(shang))
    ctl = CTL_WRAPS[cw](make_controller(kind, shang, traj, TS, **opts))
    assert isinstance(plant, Plant) and isinstance(ctl, Controller)
    r = simulate(plant, ctl, traj, shang, TS)
    assert r.stable, r.failure
    assert len(r.t) == 101
    assert np.all(np.isfinite(r.tau)) and np.all(np.isfinite(r.qe))
    # the paper circle starts with a velocity step: the first millimetre is the transient
    assert np.max(np.linalg.norm(r.e_task, axis=1)) < 2e-3
    if "saturation" in cw:
        assert np.max(np.abs(r.tau)) <= 60.0
    if "delay" in cw:
        np.testing.assert_array_equal(r.tau[0], np.zeros(3))


def test_literal_transpose_runs_on_every_plant_at_half_a_millisecond(shang):
    ts = 0.0005
    traj = paper_circle(duration=0.1)
    for pw in PLANT_WRAPS.values():
        ctl = make_controller("coordination", shang, traj, ts, map="transpose")
        r = simulate(pw(RigidPlant(shang)), ctl, traj, shang, ts)
        assert r.stable, r.failure


# ------------------------------------------------------------------ bad options
@pytest.mark.parametrize("kind", sorted(BUILTINS))
def test_make_controller_names_an_unknown_option(shang, kind):
    with pytest.raises(ParameterError) as ei:
        make_controller(kind, shang, paper_circle(), TS, gain_typo=3.0)
    assert ei.value.field == "controller.gain_typo"
    assert kind in str(ei.value)


def test_make_controller_refuses_unknown_kind(shang):
    with pytest.raises(ParameterError) as ei:
        make_controller("lqr", shang, paper_circle(), TS)
    assert ei.value.field == "controller.kind" and "lqr" in str(ei.value)


@pytest.mark.parametrize(
    ("kind", "option", "value"),
    [
        ("apd", "Kp", -1.0),
        ("apd", "Kv", [1.0, 2.0, 3.0]),
        ("apd", "Kp", float("nan")),
        ("apd", "Kp", [[1.0, 2.0], [0.0, 1.0]]),  # not symmetric
        ("apd", "friction_velocity", "estimated"),
        ("apd", "velocity", "kalman"),
        ("apd", "cutoff_hz", -5.0),
        ("coordination", "R", [[1.0, 0.0], [0.0, -1.0]]),
        ("coordination", "Kd", "big"),
        ("coordination", "map", "adjoint"),
        ("coordination", "eps_rate", "exact"),
        ("coordination", "friction", "both"),
        ("coordination", "friction_velocity", "true"),
        ("computed_torque", "Kv", -3.0),
        ("computed_torque", "friction_velocity", "x"),
        ("pd", "Kp", -1.0),
        ("pd", "Kd", float("inf")),
        ("pd", "Kp", "x"),
        ("pd", "friction_velocity", "x"),
    ],
)
def test_bad_gains_and_options_are_refused_by_name(shang, kind, option, value):
    with pytest.raises(ParameterError) as ei:
        make_controller(kind, shang, paper_circle(), TS, **{option: value})
    assert ei.value.field == option


@pytest.mark.parametrize("ts", [0.0, -0.002, float("nan"), True, "2ms"])
def test_bad_sample_time_is_refused(shang, ts):
    with pytest.raises(ParameterError, match="sample_time"):
        APD(shang, paper_circle(), ts)


def test_gains_accept_scalar_diagonal_and_matrix():
    np.testing.assert_array_equal(Gains(3.0, "K"), 3.0 * np.eye(2))
    np.testing.assert_array_equal(Gains([1.0, 2.0], "K"), np.diag([1.0, 2.0]))
    M = [[2.0, 0.5], [0.5, 1.0]]
    np.testing.assert_array_equal(Gains(M, "K"), M)


def test_settings_record_every_option(shang):
    traj = paper_circle()
    c = make_controller("coordination", shang, traj, TS, map="pinv", eps_rate="difference")
    s = c.settings()
    assert s["kind"] == "coordination" and s["map"] == "pinv" and s["eps_rate"] == "difference"
    for key in ("R", "P", "Kd", "friction", "friction_velocity", "velocity", "cutoff_hz"):
        assert key in s
    # the settings rebuild the same controller
    opts = {k: v for k, v in s.items() if k != "kind"}
    assert make_controller("coordination", shang, traj, TS, **opts).settings() == s
