"""Trajectories with orientation (issue 22.2): platform poses ``[px, py, phi]``.

Checked against closed forms and finite differences, and the workspace check against
the platform mechanism's own ``in_workspace``; never numbers from an earlier run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rapm.errors import ParameterError, TrajectoryError
from rapm.mechanism import load_mechanism
from rapm.trajectories import (
    Circle,
    FigureEight,
    Line,
    PointToPoint,
    check_trajectory,
    from_dict,
    workspace_circle,
)

SAMPLE = 0.002
C3 = (0.3, 0.3, 0.1)

POSES = {
    "circle_const": Circle(center=C3, radius=0.03, speed=0.15, duration=1.0),
    "circle_swing": Circle(
        center=C3, radius=0.03, speed=0.15, duration=1.0, phi_amplitude=0.3, phi_period=0.7
    ),
    "circle_swing_default_period": Circle(center=C3, radius=0.03, speed=0.15, phi_amplitude=0.2),
    "line": Line(start=(0.28, 0.29, 0.0), end=(0.32, 0.31, 0.4), speed=0.05, duration=1.2),
    "line_stop": Line(
        start=(0.28, 0.29, 0.0),
        end=(0.32, 0.31, -0.3),
        speed=0.05,
        duration=1.2,
        ramp=0.2,
        stop=0.2,
    ),
    "quintic": PointToPoint(start=(0.28, 0.29, 0.0), end=(0.3, 0.3, 0.5), move_time=0.5),
    "figure_eight": FigureEight(center=C3, amplitude=0.02),
}


@pytest.mark.parametrize("name", sorted(POSES))
def test_pose_paths_have_three_columns_and_consistent_derivatives(name):
    traj = POSES[name]
    assert traj.dim == 3
    t = np.linspace(0.05, traj.duration - 0.05, 57)
    qe, dqe, ddqe = traj.evaluate(t)
    assert qe.shape == dqe.shape == ddqe.shape == (t.size, 3)
    h = 1e-6
    qp, dp, _ = traj.evaluate(t + h)
    qm, dm, _ = traj.evaluate(t - h)
    smooth = np.ones(t.size, bool)
    for k in getattr(traj, "ramp", 0.0), getattr(traj, "arrival_time", None):
        if k:
            smooth &= np.abs(t - k) > 1e-3
    if isinstance(traj, Line) and traj.stop:
        smooth &= np.abs(t - (traj.arrival_time - traj.stop)) > 1e-3
    np.testing.assert_allclose(((qp - qm) / (2 * h))[smooth], dqe[smooth], atol=1e-6)
    np.testing.assert_allclose(((dp - dm) / (2 * h))[smooth], ddqe[smooth], atol=2e-4)


def test_circle_position_is_the_point_circle_and_phi_is_constant_or_the_swing():
    point = Circle(center=C3[:2], radius=0.03, speed=0.15, duration=1.0)
    t = np.linspace(0, 1, 101)
    p2 = point.evaluate(t)
    const = POSES["circle_const"].evaluate(t)
    swing = POSES["circle_swing"].evaluate(t)
    for a, b, c in zip(p2, const, swing, strict=True):
        np.testing.assert_array_equal(b[:, :2], a)
        np.testing.assert_array_equal(c[:, :2], a)
    np.testing.assert_array_equal(const[0][:, 2], C3[2])
    assert np.all(const[1][:, 2] == 0) and np.all(const[2][:, 2] == 0)
    np.testing.assert_allclose(
        swing[0][:, 2], C3[2] + 0.3 * np.sin(2 * math.pi * t / 0.7), rtol=0, atol=1e-13
    )
    # the default swing period is one revolution: phi back where it started with the point
    c = POSES["circle_swing_default_period"]
    T = 2 * math.pi * c.radius / c.speed
    q0, qT = (c.evaluate(x)[0] for x in (0.0, T))
    np.testing.assert_allclose(qT, q0, atol=1e-12)


def test_line_turns_phi_in_proportion_to_the_distance_travelled():
    traj = POSES["line"]
    t = np.linspace(0, traj.duration, 61)
    qe, dqe, _ = traj.evaluate(t)
    s = np.hypot(qe[:, 0] - 0.28, qe[:, 1] - 0.29) / math.hypot(0.04, 0.02)
    np.testing.assert_allclose(qe[:, 2], 0.4 * s, atol=1e-12)
    np.testing.assert_allclose(
        np.hypot(dqe[:, 0], dqe[:, 1])[t < traj.arrival_time - 1e-9], 0.05, rtol=1e-12
    )
    np.testing.assert_allclose(qe[-1], traj.end, atol=1e-12)


def test_quintic_pose_reaches_its_end_at_rest():
    traj = POSES["quintic"]
    q, d, a = traj.evaluate(np.array([0.0, 0.5, 0.9]))
    np.testing.assert_allclose(q[0], traj.start, atol=1e-15)
    np.testing.assert_allclose(q[1:], [traj.end, traj.end], atol=1e-15)
    assert np.all(d[[0, 2]] == 0) and np.all(a[[0, 2]] == 0)


@pytest.mark.parametrize("name", sorted(POSES))
def test_pose_settings_round_trip(name):
    traj = POSES[name]
    assert from_dict(traj.settings()) == traj


def test_point_circle_settings_carry_no_orientation_keys():
    s = Circle().settings()
    assert "phi_amplitude" not in s and "phi_period" not in s and Circle().dim == 2


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(phi_amplitude=0.1), "phi_amplitude"),  # a point circle
        (dict(phi_period=1.0), "phi_period"),
        (dict(center=(0.3, 0.3, 0.0), phi_amplitude=-0.1), "phi_amplitude"),
        (dict(center=(0.3, 0.3, 0.0), phi_period=0.0), "phi_period"),
        (dict(center=(0.3, 0.3, 0.0, 1.0)), "center"),
        (dict(center=(0.3, 0.3, math.nan)), "center"),
    ],
)
def test_bad_orientation_settings_are_refused_naming_the_field(kwargs, field):
    with pytest.raises(ParameterError) as ei:
        Circle(**kwargs)
    assert ei.value.field == field


def test_line_and_quintic_refuse_mixed_dimensions_and_pure_rotation():
    with pytest.raises(ParameterError) as ei:
        Line(start=(0.3, 0.3, 0.0), end=(0.31, 0.3))
    assert ei.value.field == "end"
    with pytest.raises(ParameterError) as ei:
        PointToPoint(start=(0.3, 0.3), end=(0.31, 0.3, 0.2))
    assert ei.value.field == "end"
    with pytest.raises(ParameterError, match="quintic"):
        Line(start=(0.3, 0.3, 0.0), end=(0.3, 0.3, 0.5))


def test_workspace_check_covers_orientation():
    m = load_mechanism("4rrr", task="any")
    ok = Circle(center=(0.3, 0.3, 0.0), radius=0.03, speed=0.15, duration=1.0)
    check_trajectory(m, ok, SAMPLE)
    # the same circle swinging phi until the platform turns out of the workspace
    amp = next(
        a
        for a in np.arange(0.1, 3.2, 0.1)
        if not all(
            m.in_workspace(p, 0.2, 20.0)
            for p in Circle(
                center=(0.3, 0.3, 0.0),
                radius=0.03,
                speed=0.15,
                duration=1.0,
                phi_amplitude=float(a),
            ).evaluate(np.arange(0, 1.0 + 1e-9, SAMPLE))[0]
        )
    )
    bad = Circle(
        center=(0.3, 0.3, 0.0), radius=0.03, speed=0.15, duration=1.0, phi_amplitude=float(amp)
    )
    with pytest.raises(TrajectoryError) as ei:
        check_trajectory(m, bad, SAMPLE)
    assert f"t = {ei.value.time:.4f} s" in str(ei.value)
    t_bad = ei.value.time
    p = bad.evaluate(t_bad)[0]
    assert not m.in_workspace(p, 0.2, 20.0)
    # every earlier sample passes: the first bad instant is named
    earlier = bad.evaluate(np.arange(0, t_bad - SAMPLE / 2, SAMPLE))[0]
    assert all(m.in_workspace(q, 0.2, 20.0) for q in earlier)


def test_dimension_mismatch_is_refused_in_one_line():
    plat = load_mechanism("4rrr", task="any")
    point = load_mechanism("shang2009")
    with pytest.raises(ParameterError) as ei:
        check_trajectory(plat, Circle(center=(0.3, 0.3)), SAMPLE)
    assert ei.value.field == "trajectory.center" and "[px, py, phi]" in str(ei.value)
    with pytest.raises(ParameterError) as ei:
        check_trajectory(point, Circle(center=(0.29, 0.25, 0.0)), SAMPLE)
    assert ei.value.field == "trajectory.center" and "\n" not in str(ei.value)


def test_workspace_circle_on_a_platform_holds_the_home_orientation():
    m = load_mechanism("4rrr", task="any")
    c = workspace_circle(m)
    assert c.dim == 3 and c.center == tuple(m.home)
    check_trajectory(m, c, SAMPLE)
