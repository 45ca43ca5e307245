"""Desired trajectories: derivatives, the paper's circle, workspace checks, parsing.

Everything is checked against geometry or finite differences, never against numbers
from an earlier run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rapm.errors import ParameterError, TrajectoryError
from rapm.trajectories import (
    KINDS,
    Circle,
    FigureEight,
    Line,
    PointToPoint,
    check_trajectory,
    from_dict,
    paper_circle,
)

SAMPLE = 0.002

TRAJECTORIES = {
    "circle": Circle(),
    "circle_ramp": Circle(ramp=0.3, duration=1.0),
    "circle_cw": Circle(direction=-1, start_angle=0.3, speed=0.15),
    "line": Line(start=(0.27, 0.24), end=(0.31, 0.27), speed=0.1, duration=0.6),
    "line_ramp": Line(start=(0.27, 0.24), end=(0.31, 0.27), speed=0.1, duration=0.6, ramp=0.2),
    "quintic": PointToPoint(start=(0.27, 0.24), end=(0.31, 0.27), move_time=0.5, duration=0.8),
    "figure_eight": FigureEight(),
}


def _kinks(traj) -> list[float]:
    """Instants where a derivative is (by construction) not differentiable."""
    if isinstance(traj, Line):
        L = math.dist(traj.start, traj.end)
        stop = L / traj.speed if traj.ramp == 0 else traj.ramp / 2 + L / traj.speed
        return [stop, traj.ramp]
    if isinstance(traj, Circle):
        return [traj.ramp]
    if isinstance(traj, PointToPoint):
        return [traj.move_time]
    return []


@pytest.mark.parametrize("name", sorted(TRAJECTORIES))
def test_derivatives_match_central_differences(name):
    traj = TRAJECTORIES[name]
    h = 1e-5
    t = np.linspace(h, traj.duration - h, 997)
    for tk in _kinks(traj):
        t = t[np.abs(t - tk) > 3 * h]
    qp, dqp, _ = traj.evaluate(t + h)
    qm, dqm, _ = traj.evaluate(t - h)
    q, dq, ddq = traj.evaluate(t)
    assert q.shape == dq.shape == ddq.shape == (len(t), 2)
    vscale = max(np.max(np.abs(dq)), 1e-3)
    ascale = max(np.max(np.abs(ddq)), 1e-3)
    # central difference error ~ h^2 |q'''| / 6: tiny for these smooth curves
    np.testing.assert_allclose((qp - qm) / (2 * h), dq, rtol=0, atol=1e-6 * vscale)
    np.testing.assert_allclose((dqp - dqm) / (2 * h), ddq, rtol=0, atol=1e-5 * ascale)


@pytest.mark.parametrize("name", sorted(TRAJECTORIES))
def test_scalar_and_vector_evaluation_agree(name):
    traj = TRAJECTORIES[name]
    t = np.array([0.0, 0.1234, traj.duration])
    q, dq, ddq = traj.evaluate(t)
    for k, tk in enumerate(t):
        qs, dqs, ddqs = traj.evaluate(float(tk))
        assert qs.shape == (2,)
        np.testing.assert_array_equal(qs, q[k])
        np.testing.assert_array_equal(dqs, dq[k])
        np.testing.assert_array_equal(ddqs, ddq[k])


def test_circle_ramp_is_continuous_and_reaches_full_speed():
    c = Circle(ramp=0.3)
    w0 = c.speed / c.radius
    eps = 1e-9
    a = c.evaluate(np.array([c.ramp - eps]))
    b = c.evaluate(np.array([c.ramp + eps]))
    for x, y in zip(a, b, strict=True):
        np.testing.assert_allclose(x, y, atol=1e-6)
    # at the end of the ramp the speed is the nominal one and the tangential
    # acceleration vanishes (quintic: s'(1) = 0); only the centripetal r w0^2 remains
    _, dq, ddq = c.evaluate(c.ramp)
    assert np.hypot(*dq) == pytest.approx(c.speed, rel=1e-12)
    assert np.hypot(*ddq) == pytest.approx(c.radius * w0**2, rel=1e-9)
    # starts at rest at the same point as the unramped circle
    q0, dq0, ddq0 = c.evaluate(0.0)
    np.testing.assert_allclose(q0, Circle().evaluate(0.0)[0], atol=1e-15)
    np.testing.assert_array_equal(dq0, [0.0, 0.0])
    np.testing.assert_allclose(ddq0, [0.0, 0.0], atol=1e-15)
    # after the ramp it runs exactly half a ramp's angle behind the unramped circle
    t = np.linspace(c.ramp + 0.01, c.duration, 50)
    th = np.unwrap(np.arctan2(*(c.evaluate(t)[0] - c.center).T[::-1]))
    th0 = np.unwrap(np.arctan2(*(Circle().evaluate(t)[0] - c.center).T[::-1]))
    np.testing.assert_allclose(th0 - th, w0 * c.ramp / 2, atol=1e-9)


def test_paper_circle_geometry_direction_speed_period():
    c = paper_circle()
    assert c.center == (0.29, 0.25) and c.radius == 0.04 and c.speed == 0.2
    assert c.duration == 1.4 and c.ramp == 0.0
    q0, dq0, _ = c.evaluate(0.0)
    np.testing.assert_allclose(q0, [0.29, 0.29], atol=1e-15)
    # velocity step: full speed at t = 0 (what the paper prints)
    np.testing.assert_allclose(dq0, [-0.2, 0.0], atol=1e-15)
    t = np.linspace(0, c.duration, 2001)
    q, dq, ddq = c.evaluate(t)
    rel = q - np.array(c.center)
    np.testing.assert_allclose(np.hypot(*rel.T), 0.04, rtol=1e-13)
    np.testing.assert_allclose(np.hypot(*dq.T), 0.2, rtol=1e-13)
    np.testing.assert_allclose(np.hypot(*ddq.T), 0.2**2 / 0.04, rtol=1e-12)
    # counter-clockwise: the angular momentum about the centre is positive everywhere
    assert np.all(rel[:, 0] * dq[:, 1] - rel[:, 1] * dq[:, 0] > 0)
    period = 2 * math.pi * 0.04 / 0.2
    assert period == pytest.approx(1.2566, abs=1e-4)
    np.testing.assert_allclose(c.evaluate(period)[0], [0.29, 0.29], atol=1e-14)
    # a quarter turn counter-clockwise from the top is the leftmost point
    np.testing.assert_allclose(c.evaluate(period / 4)[0], [0.25, 0.25], atol=1e-14)
    np.testing.assert_allclose(c.evaluate(period / 2)[0], [0.29, 0.21], atol=1e-14)


def test_check_trajectory_accepts_the_paper_circle(shang):
    check_trajectory(shang, paper_circle(), SAMPLE)


def _first_unreachable(m, traj, sample_time):
    """Independent scan: first sample outside some chain's annulus (geometry only)."""
    t = np.arange(0.0, traj.duration + 0.5 * sample_time, sample_time)
    q, _, _ = traj.evaluate(t)
    for k in range(len(t)):
        for i, c in enumerate(m.params.chains):
            d = math.dist(q[k], c.base)
            if (
                not abs(c.active_length - c.passive_length)
                <= d
                <= c.active_length + c.passive_length
            ):
                return t[k], i
    return None, None


def test_check_trajectory_names_the_first_unreachable_instant_and_chain(shang):
    # a big circle about the base triangle's centroid: it leaves the reach of a chain
    traj = Circle(center=(0.2887, 0.25), radius=0.2, speed=0.3, duration=1.0)
    t_bad, chain = _first_unreachable(shang, traj, SAMPLE)
    assert t_bad is not None and t_bad > 0
    # reach only (thresholds off): the error is exactly the first unreachable sample
    with pytest.raises(TrajectoryError) as ei:
        check_trajectory(shang, traj, SAMPLE, min_transmission=0.0, max_condition=math.inf)
    err = ei.value
    assert err.time == t_bad
    assert err.chain == chain
    assert f"t = {t_bad:.4f} s" in str(err)
    assert f"chain {chain + 1}" in str(err)
    assert "outside the reach" in str(err)


def test_check_trajectory_stops_before_the_boundary_with_default_margins(shang):
    traj = Circle(center=(0.2887, 0.25), radius=0.2, speed=0.3, duration=1.0)
    t_bad, _ = _first_unreachable(shang, traj, SAMPLE)
    with pytest.raises(TrajectoryError) as ei:
        check_trajectory(shang, traj, SAMPLE)
    err = ei.value
    # the singularity margin trips no later than the reach limit, at a sample instant
    assert err.time <= t_bad
    assert err.time / SAMPLE == pytest.approx(round(err.time / SAMPLE), abs=1e-9)
    # ... and that instant really is the first bad one by the public checks
    t = np.arange(0.0, err.time + 0.5 * SAMPLE, SAMPLE)
    q, _, _ = traj.evaluate(t)
    ok = [shang.in_workspace(p, min_transmission=0.2, max_condition=20.0) for p in q]
    assert all(ok[:-1]) and not ok[-1]
    assert f"t = {err.time:.4f} s" in str(err)
    if err.chain is not None:
        assert f"chain {err.chain + 1}" in str(err)


@pytest.mark.parametrize("name", sorted(TRAJECTORIES))
def test_from_dict_round_trips_settings(name):
    traj = TRAJECTORIES[name]
    s = traj.settings()
    assert s["kind"] in KINDS
    assert from_dict(s) == traj


def test_from_dict_refuses_unknown_kind():
    with pytest.raises(ParameterError) as ei:
        from_dict({"kind": "spiral", "radius": 0.04})
    assert ei.value.field == "trajectory.kind"
    assert "spiral" in str(ei.value)
    with pytest.raises(ParameterError, match=r"trajectory\.kind"):
        from_dict({"radius": 0.04})


def test_from_dict_refuses_unknown_parameter_naming_it():
    with pytest.raises(ParameterError) as ei:
        from_dict({"kind": "circle", "radius": 0.04, "radios": 0.05})
    assert ei.value.field == "trajectory.radios"
    assert "circle" in str(ei.value)


@pytest.mark.parametrize(
    ("kind", "bad"),
    [
        ("circle", {"radius": -0.04}),
        ("circle", {"speed": float("nan")}),
        ("circle", {"direction": 2}),
        ("circle", {"ramp": -1.0}),
        ("line", {"start": (0.3, 0.25), "end": (0.3, 0.25)}),
        ("quintic", {"start": (0.3, 0.25), "end": (0.31, 0.25), "move_time": 0.0}),
        ("figure_eight", {"center": (0.3,)}),
    ],
)
def test_bad_parameter_values_are_refused(kind, bad):
    d = {"kind": kind, **bad}
    if kind == "line" and "start" not in bad:
        d.update(start=(0.28, 0.25), end=(0.3, 0.25))
    with pytest.raises(ParameterError):
        from_dict(d)
