"""Desired end-effector trajectories ``qe_d(t)`` with their first two derivatives.

Every trajectory is a frozen, self-validating record with a ``duration`` [s] and
``evaluate(t) -> (qe, dqe, ddqe)``, each of shape ``(len(t), m)`` (for a scalar ``t``,
shape ``(m,)``): ``m = 2`` for a point machine (``[x, y]`` in m, m/s, m/s^2) and
``m = 3`` for a platform (``[px, py, phi]``, the angle in rad, rad/s, rad/s^2). The
task dimension is the trajectory's :attr:`~Trajectory.dim`, set by its points: a
``center``, ``start`` or ``end`` of 3 numbers is a platform pose.

Orientation (platforms): a :class:`Circle` keeps ``phi`` at ``center[2]``, or swings it
``phi = center[2] + phi_amplitude sin(2 pi t / phi_period)``; a :class:`Line` turns
``phi`` in proportion to the distance travelled; a :class:`PointToPoint` moves all
three coordinates on the same quintic; a :class:`FigureEight` keeps ``phi`` constant.
:func:`check_trajectory` refuses one that leaves the workspace or comes too close to a
singularity, naming the first bad instant (a platform's orientation included: the
check runs :meth:`~rapm.mechanism.BaseMechanism.check_path`).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

from .errors import ParameterError, TrajectoryError
from .mechanism import Mechanism
from .mechanism.kernels import point as _par

#: Largest desired end-effector speed [m/s] and acceleration [m/s^2] accepted: sanity
#: bounds far above any planar manipulator of this size, not physics.
MAX_SPEED = 10.0
MAX_ACCELERATION = 1000.0
#: Longest trajectory accepted [s] (about 11.6 days): the memory of a run grows with it.
MAX_DURATION = 1e6


def _pos(name, v):
    if not _is_number(v) or not math.isfinite(v) or v <= 0:
        raise ParameterError(name, v, "must be a finite number > 0")
    return float(v)


def _nonneg(name, v):
    if not _is_number(v) or not math.isfinite(v) or v < 0:
        raise ParameterError(name, v, "must be a finite number >= 0")
    return float(v)


def _pt_or_pose(name, v):
    """A point ``[x, y]`` [m] or a platform pose ``[px, py, phi]`` (m, m, rad)."""
    ok = (
        not isinstance(v, (str, bytes, dict))
        and hasattr(v, "__len__")
        and len(v) in (2, 3)
        and all(_is_number(x) and math.isfinite(x) for x in v)
    )
    if not ok:
        raise ParameterError(
            name,
            v,
            "must be a point [x, y] [m] or a platform pose [px, py, phi] (m, m, rad) of "
            "finite numbers",
        )
    return tuple(float(x) for x in v)


def _ramped(t, v0: float, ramp: float):
    """``(travel, rate, rate')`` at the times ``t`` (k,) [s] of a motion at the rate
    ``v0`` reached by the smooth ramp of ``ramp`` s (:func:`_smooth_ramp`; none when
    ``ramp = 0``): the travel is v0's integral (m or rad, as ``v0`` is per second)."""
    if ramp > 0:
        s, S, ds = _smooth_ramp(t / ramp)
        travel = np.where(t > ramp, v0 * (t - ramp) + v0 * ramp * 0.5, v0 * ramp * S)
        return travel, v0 * s, v0 * ds / ramp
    return v0 * t, np.full_like(t, v0), np.zeros_like(t)


def _set_endpoints(traj) -> None:
    """Check and store a segment's ``start`` and ``end`` (two points [m] or two poses
    [m, m, rad] of the same size)."""
    object.__setattr__(traj, "start", _pt_or_pose("start", traj.start))
    object.__setattr__(traj, "end", _pt_or_pose("end", traj.end))
    _same_dim("end", traj.start, traj.end)


def _same_dim(name, a, b):
    if len(a) != len(b):
        raise ParameterError(
            name,
            list(b),
            f"must have as many entries as start ({len(a)}: "
            + ("[x, y]" if len(a) == 2 else "[px, py, phi]")
            + ")",
        )


def _is_number(x) -> bool:
    return not isinstance(x, (bool, np.bool_)) and isinstance(
        x, (int, float, np.integer, np.floating)
    )


def _speed(name, v):
    v = _pos(name, v)
    if v > MAX_SPEED:
        raise ParameterError(
            name, v, f"must be at most {MAX_SPEED:g} m/s (a planar manipulator's end effector)"
        )
    return v


def _duration(v):
    v = _pos("duration", v)
    if v > MAX_DURATION:
        raise ParameterError("duration", v, f"must be at most {MAX_DURATION:g} s")
    return v


def _smooth_ramp(tau):
    """Quintic smoothstep s(tau) on [0, 1], its integral and derivative (s(0)=0, s(1)=1,
    s'(0)=s'(1)=0)."""
    tau = np.clip(tau, 0.0, 1.0)
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    S = tau**4 * (2.5 - 3 * tau + tau**2)
    ds = 30 * tau**2 * (1 - tau) ** 2
    return s, S, ds


class Trajectory:
    """Base of the trajectories: subclasses implement ``_evaluate(t)`` on a 1-D array."""

    duration: float
    kind = "trajectory"

    @property
    def dim(self) -> int:
        """The task dimension m: 2 (a point path) or 3 (a platform pose path)."""
        for f in ("center", "start"):
            v = getattr(self, f, None)
            if v is not None:
                return len(v)
        return 2

    def evaluate(self, t):
        scalar = np.ndim(t) == 0
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        qe, dqe, ddqe = self._evaluate(tt)
        if scalar:
            return qe[0], dqe[0], ddqe[0]
        return qe, dqe, ddqe

    def _evaluate(self, t):  # pragma: no cover - abstract
        raise NotImplementedError

    def settings(self) -> dict:
        """Every parameter, for the record written beside results."""
        d = {"kind": self.kind}
        for k, v in self.__dict__.items():
            d[k] = list(v) if isinstance(v, tuple) else v
        return d


@dataclass(frozen=True)
class Circle(Trajectory):
    """Constant-speed circle (the paper's experiment by default).

    ``start_angle`` [rad] is the polar angle of the start point about ``center``
    (pi/2: the top, (0.29, 0.29) for the paper); ``direction`` +1 counter-clockwise,
    -1 clockwise. ``ramp`` [s] = 0 starts at full speed from t = 0 (a velocity step,
    as printed); ``ramp > 0`` brings the speed up smoothly (quintic) over ``ramp`` s.

    A platform circle has ``center = [px, py, phi]``: ``phi`` stays at ``center[2]``
    [rad], or with ``phi_amplitude`` [rad] > 0 swings as
    ``center[2] + phi_amplitude sin(2 pi s(t) / phi_period)`` (``phi_period`` [s],
    default one revolution, ``2 pi radius / speed``), on the circle's clock ``s(t)`` =
    the angle travelled over the full angular rate (``s = t`` without a ramp; with one,
    the swing starts from rest with the motion). A point circle takes neither.
    """

    center: tuple = (0.29, 0.25)
    radius: float = 0.04
    speed: float = 0.2
    duration: float = 1.4
    start_angle: float = math.pi / 2
    direction: int = 1
    ramp: float = 0.0
    phi_amplitude: float = 0.0
    phi_period: float | None = None
    kind = "circle"

    def __post_init__(self):
        object.__setattr__(self, "center", _pt_or_pose("center", self.center))
        object.__setattr__(self, "phi_amplitude", _nonneg("phi_amplitude", self.phi_amplitude))
        if self.phi_period is not None:
            object.__setattr__(self, "phi_period", _pos("phi_period", self.phi_period))
        if len(self.center) == 2 and (self.phi_amplitude != 0.0 or self.phi_period is not None):
            field = "phi_amplitude" if self.phi_amplitude != 0.0 else "phi_period"
            raise ParameterError(
                field,
                getattr(self, field),
                "only for a platform circle: give center = [px, py, phi] (m, m, rad)",
            )
        for f in ("radius", "duration"):
            object.__setattr__(self, f, _pos(f, getattr(self, f)))
        object.__setattr__(self, "speed", _speed("speed", self.speed))
        object.__setattr__(self, "duration", _duration(self.duration))
        object.__setattr__(self, "ramp", _nonneg("ramp", self.ramp))
        if not _is_number(self.start_angle) or not math.isfinite(self.start_angle):
            raise ParameterError("start_angle", self.start_angle, "must be a finite number [rad]")
        object.__setattr__(self, "start_angle", float(self.start_angle))
        if (
            isinstance(self.direction, bool)
            or not isinstance(self.direction, (int, np.integer))
            or self.direction not in (1, -1)
        ):
            raise ParameterError("direction", self.direction, "must be +1 (CCW) or -1 (CW)")

    def _evaluate(self, t):
        w0 = self.speed / self.radius
        ang, w, dw = _ramped(t, w0, self.ramp)
        th = self.start_angle + self.direction * ang
        w = self.direction * w
        dw = self.direction * dw
        c, s_ = np.cos(th), np.sin(th)
        r = self.radius
        qe = np.column_stack([self.center[0] + r * c, self.center[1] + r * s_])
        dqe = np.column_stack([-r * s_ * w, r * c * w])
        ddqe = np.column_stack([-r * s_ * dw - r * c * w**2, r * c * dw - r * s_ * w**2])
        if len(self.center) == 3:
            # the swing runs on the circle's own clock s(t) = angle / w0 (= t without a
            # ramp): with a ramp it starts from rest with the motion along the circle
            a = self.phi_amplitude
            T = self.phi_period if self.phi_period is not None else 2 * math.pi * r / self.speed
            om = 2 * math.pi / T
            sc = ang / w0
            ds = self.direction * w / w0
            dds = self.direction * dw / w0
            cs, sn = np.cos(om * sc), np.sin(om * sc)
            phi = self.center[2] + a * sn
            dphi = a * om * cs * ds
            ddphi = a * om * (cs * dds - om * sn * ds * ds)
            qe = np.column_stack([qe, phi])
            dqe = np.column_stack([dqe, dphi])
            ddqe = np.column_stack([ddqe, ddphi])
        return qe, dqe, ddqe

    def settings(self) -> dict:
        d = super().settings()
        if len(self.center) == 2:  # a point circle's record as before orientation existed
            d.pop("phi_amplitude", None)
            d.pop("phi_period", None)
        return d


@dataclass(frozen=True)
class Line(Trajectory):
    """Straight line from ``start`` towards ``end`` at constant ``speed`` [m/s], held at
    ``end`` once reached; ``ramp`` as for :class:`Circle`.

    ``stop`` [s] = 0 arrives at full speed and stops dead at ``end`` (a velocity step:
    an error spike on any real loop); ``stop > 0`` brings the speed down smoothly
    (the quintic ramp mirrored, zero velocity and acceleration at ``end``) over the
    last ``stop`` s of the motion. The ramps must fit the line:
    ``speed * (ramp + stop) / 2 <= |end - start|``.

    Platform poses ``[px, py, phi]``: ``speed`` and the length are the position's [m];
    ``phi`` turns in proportion to the distance travelled (a pure rotation has no
    length: use ``quintic``).
    """

    start: tuple
    end: tuple
    speed: float = 0.1
    duration: float = 1.0
    ramp: float = 0.0
    stop: float = 0.0
    kind = "line"

    def __post_init__(self):
        _set_endpoints(self)
        if math.dist(self.start[:2], self.end[:2]) == 0:
            raise ParameterError(
                "end",
                list(self.end),
                "must differ from start in position (a pure rotation: use kind = 'quintic')",
            )
        object.__setattr__(self, "speed", _speed("speed", self.speed))
        object.__setattr__(self, "duration", _duration(self.duration))
        object.__setattr__(self, "ramp", _nonneg("ramp", self.ramp))
        object.__setattr__(self, "stop", _nonneg("stop", self.stop))
        L = math.dist(self.start[:2], self.end[:2])
        if self.speed * (self.ramp + self.stop) / 2 > L * (1 + 1e-12):
            raise ParameterError(
                "stop",
                self.stop,
                f"with ramp {self.ramp:g} s at {self.speed:g} m/s must satisfy speed * "
                f"(ramp + stop) / 2 <= the line's length {L:.6g} m",
            )

    @property
    def arrival_time(self) -> float:
        """When the motion reaches ``end`` [s]."""
        L = math.dist(self.start[:2], self.end[:2])
        return L / self.speed + 0.5 * (self.ramp + self.stop)

    def _evaluate(self, t):
        a = np.array(self.start)
        u = np.array(self.end) - a
        L = float(np.linalg.norm(u[:2]))
        u = u / L
        v0 = self.speed
        if self.stop > 0:
            return self._evaluate_with_stop(t, a, u, L)
        dist, v, acc = _ramped(t, v0, self.ramp)
        done = dist >= L
        dist = np.minimum(dist, L)
        v = np.where(done, 0.0, v)
        acc = np.where(done, 0.0, acc)
        return a + dist[:, None] * u, v[:, None] * u, acc[:, None] * u

    def _evaluate_with_stop(self, t, a, u, L):
        v0, r, st = self.speed, self.ramp, self.stop
        t_stop = self.arrival_time - st  # deceleration starts
        # cruise (and the ramp up), as without a stop
        if r > 0:
            s, S, ds = _smooth_ramp(t / r)
            dist = np.where(t > r, v0 * (t - r) + 0.5 * v0 * r, v0 * r * S)
            v = v0 * s
            acc = v0 * ds / r
        else:
            dist, v, acc = v0 * t, np.full_like(t, v0), np.zeros_like(t)
        # the mirrored ramp down: v = v0 (1 - s(tau)), tau = (t - t_stop) / stop
        tau = (t - t_stop) / st
        s2, S2, ds2 = _smooth_ramp(tau)
        d_stop = L - 0.5 * v0 * st
        down = t > t_stop
        dist = np.where(down, d_stop + v0 * st * (np.clip(tau, 0, 1) - S2), dist)
        v = np.where(down, v0 * (1 - s2), v)
        acc = np.where(down, -v0 * ds2 / st, acc)
        done = tau >= 1
        dist = np.where(done, L, dist)
        v = np.where(done, 0.0, v)
        acc = np.where(done, 0.0, acc)
        return a + dist[:, None] * u, v[:, None] * u, acc[:, None] * u


@dataclass(frozen=True)
class PointToPoint(Trajectory):
    """Quintic point-to-point motion from ``start`` to ``end`` in ``move_time`` [s]
    (zero velocity and acceleration at both ends), then held until ``duration``; for
    platform poses ``[px, py, phi]`` all three on the same quintic."""

    start: tuple
    end: tuple
    move_time: float = 0.5
    duration: float = 1.0
    kind = "quintic"

    def __post_init__(self):
        _set_endpoints(self)
        object.__setattr__(self, "move_time", _pos("move_time", self.move_time))
        object.__setattr__(self, "duration", _duration(self.duration))

    def _evaluate(self, t):
        a = np.array(self.start)
        d = np.array(self.end) - a
        T = self.move_time
        tau = np.clip(t / T, 0.0, 1.0)
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = 30 * tau**2 * (1 - tau) ** 2 / T
        dds = 60 * tau * (1 - tau) * (1 - 2 * tau) / T**2
        return a + s[:, None] * d, ds[:, None] * d, dds[:, None] * d


@dataclass(frozen=True)
class FigureEight(Trajectory):
    """Lemniscate of Gerono about ``center``: ``x = cx + a sin(w t)``,
    ``y = cy + (a / 2) sin(2 w t)``, ``w = 2 pi / period``; a platform centre
    ``[px, py, phi]`` keeps ``phi`` constant."""

    center: tuple = (0.29, 0.25)
    amplitude: float = 0.04
    period: float = 2.0
    duration: float = 2.0
    kind = "figure_eight"

    def __post_init__(self):
        object.__setattr__(self, "center", _pt_or_pose("center", self.center))
        for f in ("amplitude", "period"):
            object.__setattr__(self, f, _pos(f, getattr(self, f)))
        object.__setattr__(self, "duration", _duration(self.duration))

    def _evaluate(self, t):
        w = 2 * math.pi / self.period
        a = self.amplitude
        qe = np.column_stack(
            [self.center[0] + a * np.sin(w * t), self.center[1] + 0.5 * a * np.sin(2 * w * t)]
        )
        dqe = np.column_stack([a * w * np.cos(w * t), a * w * np.cos(2 * w * t)])
        ddqe = np.column_stack([-a * w**2 * np.sin(w * t), -2 * a * w**2 * np.sin(2 * w * t)])
        if len(self.center) == 3:
            z = np.zeros_like(t)
            qe = np.column_stack([qe, np.full_like(t, self.center[2])])
            dqe = np.column_stack([dqe, z])
            ddqe = np.column_stack([ddqe, z])
        return qe, dqe, ddqe


def workspace_circle(m: Mechanism, sample_time: float = 0.002, **changes) -> Circle:
    """The paper's experiment moved to the mechanism ``m``'s own workspace: a circle
    about ``m.home`` with the paper's radius (0.04 m), angular rate (5 rad/s: 0.2 m/s
    at 0.04 m) and duration, starting at the top; if it does not pass
    :func:`check_trajectory`, the radius (and the speed with it) is halved until it
    does (down to 5 mm). For ``shang2009`` (home = the paper's centre) it is exactly
    :func:`paper_circle`. ``changes`` override any field (then no shrinking)."""
    center = tuple(float(v) for v in m.home)  # a platform's: [px, py, phi], phi held
    if changes:
        return Circle(center=changes.pop("center", center), **changes)
    r = 0.04
    last = None
    while r >= 0.005 - 1e-12:
        c = Circle(center=center, radius=r, speed=5.0 * r)
        try:
            check_trajectory(m, c, sample_time)
            return c
        except TrajectoryError as exc:
            last = exc
        r /= 2
    raise TrajectoryError(
        f"no circle of radius >= 5 mm about the home point {m.home.tolist()} fits "
        f"mechanism '{m.name}': {last}"
    )


def paper_circle(**changes) -> Circle:
    """The paper's experiment: centre (0.29, 0.25) m, r = 0.04 m, start (0.29, 0.29),
    0.2 m/s counter-clockwise, 1.4 s, starting at full speed (velocity step)."""
    return Circle(**changes)


KINDS = {"circle": Circle, "line": Line, "quintic": PointToPoint, "figure_eight": FigureEight}


def from_dict(d: dict) -> Trajectory:
    """Build a trajectory from a ``[trajectory]`` table (``kind`` plus its parameters)."""
    if not isinstance(d, dict):
        raise ParameterError("trajectory", d, "must be a table (kind = ... and its parameters)")
    d = dict(d)
    kind = d.pop("kind", None)
    if not isinstance(kind, str) or kind not in KINDS:
        raise ParameterError("trajectory.kind", kind, f"must be one of {sorted(KINDS)}")
    cls = KINDS[kind]
    allowed = set(cls.__dataclass_fields__)
    bad = sorted(set(d) - allowed)
    if bad:
        raise ParameterError(
            f"trajectory.{bad[0]}",
            d[bad[0]],
            f"unknown parameter for kind '{kind}'; allowed: {sorted(allowed)}",
        )
    try:
        return cls(**d)
    except ParameterError as exc:
        if exc.field.startswith("trajectory"):
            raise
        raise ParameterError(f"trajectory.{exc.field}", exc.value, exc.allowed) from None
    except TypeError as exc:
        raise ParameterError("trajectory", d, f"bad parameters for kind '{kind}': {exc}") from None


def _check_rates(t, dqe, ddqe) -> None:
    for what, x, lim, unit in (
        ("speed", dqe, MAX_SPEED, "m/s"),
        ("acceleration", ddqe, MAX_ACCELERATION, "m/s^2"),
    ):
        mag = np.hypot(x[:, 0], x[:, 1])
        bad = np.flatnonzero(~(mag <= lim))
        if bad.size:
            j = int(bad[0])
            raise TrajectoryError(
                f"at t = {t[j]:.4f} s the desired {what} is {mag[j]:.4g} {unit}, more than "
                f"the {lim:g} {unit} accepted (trajectory.{what})",
                time=float(t[j]),
            )


def check_trajectory(
    m: Mechanism,
    traj: Trajectory,
    sample_time: float,
    min_transmission: float = 0.2,
    max_condition: float = 20.0,
) -> None:
    """Refuse a trajectory that leaves the workspace or nears a singularity.

    Checks every sample ``t_k = k sample_time`` in ``[0, duration]``; raises
    :class:`TrajectoryError` naming the first bad instant, the point and the chain. A
    trajectory of another task dimension than the machine's is refused
    (:class:`ParameterError` naming ``trajectory``); on a platform the check is the
    mechanism's :meth:`~rapm.mechanism.BaseMechanism.check_path` (orientation included,
    the scale-aware condition number).
    """
    if not _is_number(sample_time) or not (math.isfinite(sample_time) and sample_time > 0):
        raise ParameterError("sample_time", sample_time, "must be a finite number > 0 [s]")
    check_dimension(m, traj)
    key = _passed_key(m, traj, sample_time, min_transmission, max_condition)
    if key is not None and key in _PASSED:
        return
    _check_path(m, traj, sample_time, min_transmission, max_condition)
    if key is not None:
        with _PASSED_LOCK:
            _PASSED[key] = None
            while len(_PASSED) > 256:
                _PASSED.pop(next(iter(_PASSED)))


#: The checks that passed in this process (a check is a pure function of the model's
#: parameters, the trajectory and the limits, so a pass is not repeated for each run of
#: a sweep); a failing check is never remembered.
_PASSED: dict = {}
_PASSED_LOCK = threading.Lock()


def check_dimension(m, traj) -> None:
    """Refuse (:class:`ParameterError` naming ``trajectory.center`` or ``.start``) a
    trajectory whose points
    are not the machine's task coordinates (a point path on a platform or the reverse)."""
    dim = getattr(traj, "dim", 2)
    m_dim = getattr(m, "task_dim", 2)
    if dim != m_dim:
        want = "[px, py, phi] (m, m, rad)" if m_dim == 3 else "[x, y] (m)"
        key = next((f for f in ("center", "start") if hasattr(traj, f)), None)
        raise ParameterError(
            f"trajectory.{key}" if key else "trajectory",
            list(getattr(traj, key)) if key else getattr(traj, "kind", type(traj).__name__),
            f"has {dim} numbers but mechanism '{m.name}' is a {m.task} machine: its "
            f"points are {want}",
        )


def _table(m):
    return m.T if getattr(m, "task", "point") == "platform" else m.P


def _passed_key(m, traj, sample_time, min_transmission, max_condition):
    try:
        hash(traj)
    except TypeError:
        return None
    P = np.ascontiguousarray(_table(m))
    return (
        P.shape,
        P.tobytes(),
        type(traj),
        traj,
        float(sample_time),
        float(min_transmission),
        float(max_condition),
    )


def _check_path(m, traj, sample_time, min_transmission, max_condition) -> None:
    n_samples = math.floor(traj.duration / sample_time + 0.5) + 1
    chunk = 100_000  # bounded memory, whatever the duration
    for k0 in range(0, n_samples, chunk):
        t = np.arange(k0, min(n_samples, k0 + chunk)) * float(sample_time)
        qe, dqe, ddqe = traj.evaluate(t)
        _check_rates(t, dqe, ddqe)
        if getattr(m, "task", "point") == "platform":
            m.check_path(t, qe, min_transmission, max_condition)
            continue
        k, kind, i, a, b = _par.check_path(
            m.P,
            np.ascontiguousarray(qe, dtype=float),
            float(min_transmission),
            float(max_condition),
        )
        if k >= 0:
            break
    else:
        return
    p = qe[k]
    where = f"at t = {t[k]:.4f} s the desired point ({p[0]:.5f}, {p[1]:.5f}) m"
    if kind == 0:
        raise TrajectoryError(
            f"{where} is outside the reach of chain {i + 1}", time=float(t[k]), chain=int(i)
        )
    if kind == 1:
        raise TrajectoryError(
            f"{where} is too close to the singularity of chain {i + 1} "
            f"(|sin(phi - qa)| = {a:.3f} < {min_transmission})",
            time=float(t[k]),
            chain=int(i),
        )
    raise TrajectoryError(
        f"{where} is too close to a parallel singularity "
        f"(cond(S) = {a / max(b, 1e-300):.3g} > {max_condition})",
        time=float(t[k]),
    )
