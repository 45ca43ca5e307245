"""Faults, detection and reconfiguration on platform machines (issue 22 item 4): the
detectors through the platform view, the reduced 4-RRR (n - 1 = m: a square S_H), the
3-RRR (n = m: under-actuated after a loss) and `rapm faults --mechanism 4rrr`."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from rapm.faults import Fault, FaultTolerant, Thresholds
from rapm.faults.detect import isolate_actuator
from rapm.faults.views import PlatformView, PointView, view
from rapm.mechanism import load_mechanism
from rapm.simulation.scenario import IDEAL, REALISTIC
from rapm.studies.faults import (
    FaultStudy,
    circle_conditioning,
    reconfiguration_capacity,
    run_case,
    study_trajectory,
)

#: Thresholds for the ideal plant: far above its fault-free statistics (the encoders
#: agree exactly there), far below a lost drive's missing force.
IDEAL_TH = Thresholds(encoder=1e-6, encoder_rate=0.02, momentum=1.0)


def _m(name):
    return load_mechanism(name, task="any")


class _Fixed:
    """A law that always asks the same torques (for the redistribution's algebra)."""

    def __init__(self, model, tau):
        self.model, self.n, self.sample_time, self.name = model, model.n, 0.002, "fixed"
        self.tau = np.asarray(tau, float)

    def reset(self, qa):
        pass

    def step(self, k, t, qa):
        return self.tau.copy()

    def signals(self):
        return {}


def test_views_dispatch_and_measure():
    assert isinstance(view(_m("shang2009")), PointView)
    v = view(_m("4rrr"))
    assert isinstance(v, PlatformView) and v.m == 3
    m = _m("4rrr")
    L = m.characteristic_length()
    # a moment M counts as the force M / L; a rotation d phi as the arc L d phi
    assert v.force_norm([3.0, 0.0, 4.0 * L]) == pytest.approx(5.0)
    assert v.distance([0.0, 3e-3, 4e-3 / L]) == pytest.approx(5e-3)
    S = m.jacobian(m.home)
    assert v.condition(S) == pytest.approx(m.scaled_condition_number(m.home), rel=1e-12)
    # FK of a subset that still determines the pose (3 of 4 chains) is exact
    qa = m.inverse_kinematics(m.home + np.array([0.01, -0.005, 0.05]))
    qe, r = v.fk([0, 2, 3], qa[[0, 2, 3]], m.home)
    np.testing.assert_allclose(qe, m.home + np.array([0.01, -0.005, 0.05]), atol=1e-12)
    np.testing.assert_allclose(r, 0.0, atol=1e-12)
    np.testing.assert_allclose(v.ik(qe), qa, atol=1e-12)


@pytest.mark.parametrize("lost", [0, 1, 2, 3])
def test_square_redistribution_is_the_unique_one(lost):
    """n - 1 = m: after a loss the healthy drives' torques are the only ones that
    produce the law's task force, S_H^T tau_H = S^T tau, with the lost drive at 0."""
    m = _m("4rrr")
    tau = np.array([1.5, -2.0, 0.7, 3.1])
    ft = FaultTolerant(_Fixed(m, tau), m, 0.002, thresholds=IDEAL_TH)
    qa = m.inverse_kinematics(m.home)
    ft.reset(qa)
    ft.lost = [lost]
    out = ft.step(0, 0.0, qa)  # t < arm_time: no detection, only the redistribution
    S = m.jacobian(m.home)
    H = [i for i in range(4) if i != lost]
    assert out[lost] == 0.0
    np.testing.assert_allclose(S.T @ out, S.T @ tau, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(out[H], np.linalg.solve(S[H].T, S.T @ tau), rtol=1e-10)


def test_capacity_by_n_and_m():
    assert reconfiguration_capacity(_m("4rrr"))["verdict"] == "square"
    assert reconfiguration_capacity(_m("3rrr"))["verdict"] == "under-actuated"
    assert reconfiguration_capacity(_m("shang2009"))["verdict"] == "square"
    assert reconfiguration_capacity(_m("fourchain"))["verdict"] == "redundant"
    # the 3-RRR's reduced machine has 2 drives for 3 coordinates: no finite conditioning
    m = _m("3rrr")
    c = circle_conditioning(m, study_trajectory(m), samples=20)
    assert all(v["min"] == np.inf for v in c["lost"].values())
    m = _m("4rrr")
    c = circle_conditioning(m, study_trajectory(m), samples=40)
    assert c["measure"] == "scale-aware cond" and np.isfinite(c["full_max"])
    assert all(np.isfinite(v["max"]) for v in c["lost"].values())


def test_isolation_fit_weights_the_moment():
    """With the moment scaled by 1/L the fit of a residual that is exactly -a g_i names
    chain i with share a and no misfit."""
    g = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.02], [0.3, 0.3, -0.05]])
    rho = -0.8 * g[2]
    i, a, mis = isolate_actuator(rho, g, [0, 1, 2], np.array([1.0, 1.0, 1 / 0.07]))
    assert (i, round(a, 12), round(mis, 12)) == (2, 0.8, 0.0)


@pytest.mark.parametrize("chain", [2, 4])
def test_lost_actuator_detected_and_isolated_on_the_ideal_4rrr(chain):
    """On the ideal plant the model is exact: the momentum residual of a lost drive is
    its own missing contribution, so the isolation names it with a share near 1, the
    reconfigured machine (3 drives, square S_H) keeps the circle."""
    st = FaultStudy(mechanism="4rrr", scenario=IDEAL)
    c = run_case(st, (Fault("actuator_lost", chain, 0.5),), "reconfigure", 0, IDEAL_TH)
    det = [e for e in c.tolerant.events if e["event"] == "detected"]
    assert det and det[0]["what"] == "actuator" and det[0]["chain"] == chain
    # no alarm before the fault; how soon after depends on how much torque the drive
    # was asked for when it died (its missing force must reach the threshold)
    assert 0.5 < det[0]["t"] < 1.0
    assert 0.8 < det[0]["share"] < 1.2
    assert c.result.stable and c.metrics["ok"], c.metrics["verdict"]
    after = c.result.t > det[0]["t"] + 0.01
    assert np.all(c.result.tau[after, chain - 1] == 0.0)


def test_lost_actuator_on_the_3rrr_stops_safely_under_actuated():
    """n = m: one lost drive leaves two for three coordinates: the wrapper says so and
    stops; the run's verdict is a safe stop, not a crash or a divergence."""
    st = FaultStudy(mechanism="3rrr", scenario=IDEAL)
    th = replace(IDEAL_TH, encoder=1e9, encoder_rate=1e9)
    c = run_case(st, (Fault("actuator_lost", 1, 0.5),), "reconfigure", 0, th)
    assert c.result.failure.startswith("stopped safely"), c.result.failure
    assert "under-actuated" in c.result.failure
    assert c.metrics["verdicts"]["stopped_safely"]


def test_encoder_frozen_isolated_on_the_realistic_4rrr():
    """n = 4 > m = 3 encoders: a frozen one makes them disagree; the leave-one-out
    estimates name it and its reading is replaced by the healthy encoders' FK."""
    st = FaultStudy(mechanism="4rrr", scenario=REALISTIC)
    th = Thresholds(encoder=4e-4, encoder_rate=0.06, momentum=6.0)
    c = run_case(st, (Fault("encoder_frozen", 3, 0.5),), "reconfigure", 1, th)
    det = [e for e in c.tolerant.events if e["event"] == "detected"]
    assert det and det[0]["what"] == "encoder" and det[0]["chain"] == 3
    assert c.result.stable


def test_rapm_faults_on_4rrr(tmp_path):
    """The whole study on the 4-RRR at the smallest size: every file, the thresholds
    measured, the platform's verdict on what the reconfiguration can still do."""
    from rapm.cli.main import main

    out = tmp_path / "f"
    assert main(["faults", "--mechanism", "4rrr", "--seeds", "2", "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"faults.md", "faults.json", "workspace_map.png", "MANIFEST.json"} <= names
    for kind in ("actuator_lost", "encoder_frozen"):
        for i in range(1, 5):
            assert f"{kind}_{i}_monitor.png" in names and f"{kind}_{i}_reconfigure.png" in names
    d = json.loads((out / "faults.json").read_text())
    assert d["study"]["mechanism"] == "4rrr"
    assert d["reconfiguration"]["verdict"] == "square"
    assert d["reconfiguration"]["redundancy_left"] == 0
    th = d["thresholds"]
    peaks = d["calibration"]["peaks"]
    for f, key in (("encoder", "encoder_rad"), ("momentum", "momentum_N")):
        assert th[f] == pytest.approx(1.5 * max(peaks[key]))
    assert d["path_conditioning"]["measure"] == "scale-aware cond"
    sd = d["singular_distance"]
    closer = [v is not None and (sd["full"] is None or v < sd["full"]) for v in sd["lost"].values()]
    assert all(closer)
    cases = {c["case"]: c for c in d["cases"]}
    assert len(cases) == 5 * 4
    for i in range(1, 5):
        c = cases[f"actuator_lost_{i}_reconfigure"]
        assert "rms_orientation_after_rad" in c
        assert c["verdict"].startswith(("ok", "stopped safely")), c
    text = (out / "faults.md").read_text()
    assert "no redundancy left" in text and "S_H is square" in text
    assert "scale-aware cond(S_H)" in text


def test_singular_distance_on_a_grid_and_on_the_4rrr():
    """The closest approach is the plain distance to the nearest bad grid point; on the
    4-RRR each reduced machine's bad set (scale-aware cond > 10) comes closer to the
    circle than the full machine's."""
    from rapm.studies.faults import controllability_map, singular_distance

    x = np.linspace(0.0, 1.0, 11)
    full = np.ones((11, 11))
    lost = np.ones((1, 11, 11))
    lost[0, 3, 7] = 50.0  # y = 0.3, x = 0.7
    lost[0, 0, 0] = np.nan  # out of reach: not "bad"
    d = singular_distance({"x": x, "y": x, "full": full, "lost": lost}, [[0.7, 0.7]], 10.0)
    assert d["full"] is None and d["lost"][1] == pytest.approx(0.4)
    m = _m("4rrr")
    tr = study_trajectory(m)
    pts = tr.evaluate(np.linspace(0, tr.duration, 100))[0]
    d = singular_distance(controllability_map(m, points=41), pts, 10.0)
    assert all(v is not None and (d["full"] is None or v < d["full"]) for v in d["lost"].values())
