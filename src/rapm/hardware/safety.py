"""The safety layer: a controller wrapper every hardware run passes through.

:class:`SafetyLayer` implements the controller protocol around any law, so the runner
puts it between the law and the robot unconditionally (there is no option to leave it
out). Each sample it checks, in this order, and *trips* (raises :class:`SafetyTrip`)
on the first violation:

1. the encoder watchdog: no fresh reading for ``stale_samples`` samples (link or robot
   dead); a joint whose reading has not changed for ``frozen_samples`` samples while
   its reference moved by more than ``frozen_motion`` (a frozen encoder);
2. the readings: finite; the least-squares forward kinematics over all ``n`` encoders
   converges and its inconsistency ``|qa - IK(qe_hat)|`` stays below
   ``max_inconsistency`` (the redundant encoders disagree: an encoder slipped, froze or
   lost counts); joint angles within ``max_tracking_error`` of the reference and within
   ``joint_min, joint_max`` if given; joint rates below ``max_joint_velocity``;
3. the workspace: every chain's reach margin above ``min_reach_margin``, transmission
   ``|sin(phi - qa)|`` above ``min_transmission``, ``cond(S)`` below ``max_condition``;
4. the law's torques: finite, within ``torque_limit``, and (after the start ramp
   scaling) changing by no more than ``torque_rate_limit * T_s`` per sample;
5. the internal (antagonistic) torque ``|N tau|``, the torques' part in the null space
   of ``S^T`` at the estimate, below ``max_internal_torque`` (:func:`check_internal_torque`;
   ``inf`` by default: no cap).

The torques it passes on are the law's, scaled during the first ``ramp_time`` by
``t / ramp_time`` (motion starts with a ramp from rest). :meth:`SafetyLayer.precheck`
is the check before enabling: the robot's readings must match the mechanism file and
its working mode, the robot must be at rest at the trajectory's start.

The defaults are **estimates**: twice what the paper's experiment needs on the
realistic scenario (peak 19 N m, 8400 N m/s at the velocity step, inconsistency
2.5e-3 rad from calibration error); put your machine's values in a safety file.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, fields

import numpy as np

from ..control.wrappers import ControllerWrapper
from ..errors import MechanismFileError, ParameterError, RapmError
from ..files import read_text
from ..mechanism import Mechanism
from ..mechanism.kernels import actuators as _dist
from ..trajectories import Trajectory
from . import checks as C
from .robot import RefusedToEnable


class SafetyTrip(RapmError):
    """A safety limit was violated during a run: ``reason`` says which, at sample
    ``k`` (time ``t`` [s]). (A :class:`RapmError`, so that a simulation loop with the
    layer in it stops the run as failed; the runner handles it itself.)"""

    def __init__(self, reason: str, k: int = -1, t: float = math.nan):
        self.reason = reason
        self.k = k
        self.t = t
        super().__init__(f"{reason} (sample {k}, t = {t:.4f} s)")


@dataclass(frozen=True)
class SafetyLimits:
    """Every limit of :class:`SafetyLayer` (SI units, radians)."""

    torque_limit: float = 40.0  # [N m] per joint
    torque_rate_limit: float = 20000.0  # [N m / s]
    max_inconsistency: float = 0.01  # [rad], largest |qa - IK(FK_lsq(qa))|
    max_tracking_error: float = 0.1  # [rad], |qa - qa_d| per joint
    joint_min: tuple | None = None  # [rad] per joint, or None
    joint_max: tuple | None = None
    max_joint_velocity: float = 5.0  # [rad / s]
    min_reach_margin: float = 0.002  # [m]
    min_transmission: float = 0.1  # |sin(phi - qa)|
    max_condition: float = 20.0  # cond(S)
    stale_samples: int = 3  # consecutive samples without a fresh reading
    frozen_motion: float = 0.005  # [rad] of reference motion with an unchanged reading
    frozen_samples: int = 10  # ... for at least this many samples
    ramp_time: float = 0.02  # [s]
    start_tolerance: float = 0.002  # [m], robot vs trajectory start before enabling
    rest_tolerance: float = 2e-4  # [rad], reading spread before enabling
    max_missed: int = 3  # consecutive missed deadlines
    max_internal_torque: float = math.inf  # [N m], |N tau| (inf: no cap)
    # a platform's pose (docs/hardware.md, "On a platform"); unused on a point machine
    start_orientation_tolerance: float = 0.01  # [rad], robot vs trajectory start angle
    max_orientation_error: float = 0.1  # [rad], |phi_hat - phi_d|

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("joint_min", "joint_max"):
                if v is not None and not (
                    isinstance(v, (tuple, list))
                    and all(
                        isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                        for x in v
                    )
                ):
                    raise ParameterError(
                        f"safety.{f.name}", v, "must be a list of finite angles [rad]"
                    )
                continue
            if f.name in ("stale_samples", "max_missed", "frozen_samples"):
                if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                    raise ParameterError(f"safety.{f.name}", v, "must be an integer >= 1")
                continue
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and v >= 0
            may_be_inf = f.name in ("max_condition", "max_internal_torque")
            if not ok or math.isnan(v) or (not may_be_inf and math.isinf(v)):
                raise ParameterError(f"safety.{f.name}", v, "must be a finite number >= 0")
        if not self.torque_limit > 0:
            raise ParameterError("safety.torque_limit", self.torque_limit, "must be > 0 [N m]")
        lo, hi = self.joint_min, self.joint_max
        if lo is not None and hi is not None:
            if len(lo) != len(hi):
                raise ParameterError(
                    "safety.joint_max", hi, f"must have as many angles as joint_min ({len(lo)})"
                )
            for j, (a, b) in enumerate(zip(lo, hi, strict=True)):
                if not a < b:
                    raise ParameterError(
                        f"safety.joint_min[{j + 1}]", a, f"must be < joint_max[{j + 1}] = {b} [rad]"
                    )

    def settings(self) -> dict:
        return asdict(self)


def load_limits(path, **overrides) -> SafetyLimits:
    """A ``[safety]`` table from a TOML file (unknown keys refused), with overrides."""
    data = {}
    if path is not None:
        try:  # refuses a missing, binary, non-UTF-8 or non-regular file, naming it
            doc = tomllib.loads(read_text(path, "--safety"))
        except tomllib.TOMLDecodeError as exc:
            raise MechanismFileError(str(path), f"not valid TOML: {exc}") from None
        other = sorted(set(doc) - {"safety"})
        if other:
            raise MechanismFileError(
                str(path),
                f"unknown table or key '{other[0]}'; a safety file has one [safety] table",
            )
        if not isinstance(doc.get("safety"), dict) or not doc["safety"]:
            raise MechanismFileError(
                str(path),
                "has no [safety] table with limits (an empty safety file protects nothing)",
            )
        data = dict(doc["safety"])
        known = {f.name for f in fields(SafetyLimits)}
        bad = sorted(set(data) - known)
        if bad:
            raise MechanismFileError(
                str(path), f"[safety]: unknown key '{bad[0]}'; allowed: {', '.join(sorted(known))}"
            )
        for k in ("joint_min", "joint_max"):
            if isinstance(data.get(k), list):
                data[k] = tuple(data[k])
    data.update({k: v for k, v in overrides.items() if v is not None})
    return SafetyLimits(**data)


def _wrap(d):
    return (d + np.pi) % (2 * np.pi) - np.pi


class SafetyLayer(ControllerWrapper):
    """``SafetyLayer(controller, model, trajectory, sample_time, limits)``: the law
    ``controller`` behind every check of :class:`SafetyLimits`, for samples
    ``0 .. n_samples - 1`` of ``trajectory`` (``qa_d = IK(qe_d)`` of the nominal
    ``model``). A :class:`~rapm.control.wrappers.ControllerWrapper`: ``prepare`` and
    ``signals`` are the inner law's."""

    def __init__(
        self,
        controller,
        model: Mechanism,
        trajectory: Trajectory,
        sample_time: float,
        limits: SafetyLimits | None = None,
        n_samples: int | None = None,
    ):
        super().__init__(controller)
        self.model = model
        self.limits = limits or SafetyLimits()
        self.Ts = float(sample_time)
        N = n_samples if n_samples is not None else round(trajectory.duration / self.Ts) + 1
        t = np.arange(N) * self.Ts
        qe_d, _, _ = trajectory.evaluate(t)
        self.qe_d = qe_d
        self.qa_d = np.array([model.inverse_kinematics(p) for p in qe_d])
        L = self.limits
        self._tau_lim = np.broadcast_to(np.asarray(L.torque_limit, float), (self.n,)).copy()
        for f in ("joint_min", "joint_max"):
            v = getattr(L, f)
            if v is not None and len(v) != self.n:
                raise ParameterError(f"safety.{f}", v, f"must have one angle per joint ({self.n})")
        self._jmin = None if L.joint_min is None else np.asarray(L.joint_min, float)
        self._jmax = None if L.joint_max is None else np.asarray(L.joint_max, float)
        self.last_check: dict = {}

    def limit_torque(self, limit) -> None:
        """Lower the per-joint torque limit to ``limit`` (n,) [N m] where it is lower
        (e.g. the drives' declared limit)."""
        self._tau_lim = np.minimum(self._tau_lim, np.asarray(limit, float))

    # ---------------------------------------------------------------- before enable
    def precheck(self, readings) -> dict:
        """Refuse (:class:`RefusedToEnable`) unless the readings (a list of ``qa``
        (n,) taken with the drives disabled) are finite, explained by the mechanism
        file in its working mode, at rest, and at the trajectory's start."""
        L = self.limits
        qa = np.asarray(readings, dtype=float)
        if qa.ndim != 2 or qa.shape[1] != self.n:
            raise RefusedToEnable(
                f"the robot sends {qa.shape[-1]} encoders, the model has {self.n}"
            )
        if not np.all(np.isfinite(qa)):
            raise RefusedToEnable("the robot sends non-finite encoder readings")
        spread = float(np.max(np.abs(_wrap(qa - qa[0]))))
        if spread > L.rest_tolerance:
            raise RefusedToEnable(
                f"the robot is not at rest: its readings moved by {spread:.3g} rad "
                f"(> rest_tolerance {L.rest_tolerance:g} rad) while disabled"
            )
        q = qa[-1]
        for j in range(self.n):
            lo = -np.inf if self._jmin is None else self._jmin[j]
            hi = np.inf if self._jmax is None else self._jmax[j]
            if not lo <= q[j] <= hi:
                raise RefusedToEnable(
                    f"joint {j + 1} reads {q[j]:.4f} rad, outside joint_min..joint_max "
                    f"[{lo:g}, {hi:g}] rad"
                )
        try:
            sol = self.model.forward_kinematics_lsq(q, self.qe_d[0])
        except RapmError as exc:
            raise RefusedToEnable(
                f"the readings qa = {np.round(q, 4).tolist()} rad do not match the mechanism "
                f"file {self.model.name!r}: {exc}"
            ) from None
        inc = np.abs(_wrap(sol.inconsistency))
        if np.max(inc) > L.max_inconsistency:
            j = int(np.argmax(inc))
            raise RefusedToEnable(
                f"the readings do not match the mechanism file {self.model.name!r} in its working "
                f"mode: least-squares residual {inc[j]:.4g} rad on encoder {j + 1} "
                f"(max_inconsistency {L.max_inconsistency:g} rad); check encoder offsets, signs, "
                "units and the working mode"
            )
        start = self._check_start(sol.qe)
        self._check_workspace(sol.qe, 0, 0.0, RefusedToEnable)
        return {
            "qa": q.tolist(),
            "qe_hat": sol.qe.tolist(),
            "inconsistency_rad": float(np.max(inc)),
            **start,
            "rest_spread_rad": spread,
        }

    def _check_start(self, qe) -> dict:
        """Refuse unless the estimate ``qe`` is within ``start_tolerance`` [m] of the
        trajectory's start; ``{"start_error_m": distance}``."""
        L = self.limits
        d = float(np.hypot(*(qe - self.qe_d[0])))
        if d > L.start_tolerance:
            raise RefusedToEnable(
                f"the robot is at qe = {np.round(qe, 4).tolist()} m, the trajectory starts at "
                f"{np.round(self.qe_d[0], 4).tolist()} m ({d * 1e3:.1f} mm > start_tolerance "
                f"{L.start_tolerance * 1e3:g} mm): bring it to the start first"
            )
        return {"start_error_m": d}

    # ---------------------------------------------------------------- the protocol
    def reset(self, qa) -> None:
        qa = np.asarray(qa, dtype=float)
        super().reset(qa)
        L = self.limits
        n = self.n
        self._prev_qa = qa.copy()
        self._prev_k = 0
        self._prev_tau = np.zeros(n)
        self._tau = np.zeros(n)
        self._qe = self.qe_d[0].copy()
        self._guess = self.qe_d[0].copy()
        self.last_inconsistency = np.zeros(n)
        self._since = np.zeros(n, dtype=np.int64)  # sample at which each reading last changed
        self._stale = 0
        self._lim = np.array(
            [L.max_inconsistency, L.max_tracking_error, L.max_joint_velocity,
             L.min_reach_margin, L.min_transmission, L.max_condition, L.frozen_motion,
             L.frozen_samples]
        )  # fmt: skip
        self._jmin_a = np.full(n, -np.inf) if self._jmin is None else self._jmin
        self._jmax_a = np.full(n, np.inf) if self._jmax is None else self._jmax

    def warm_up(self) -> None:
        """Run the law and the compiled checks once on the nominal start, checking
        nothing (compilation and first-call costs before the robot is touched); call
        :meth:`reset` afterwards."""
        q = self.qa_d[0]
        self.reset(q)
        self.inner.step(0, 0.0, q)
        self._check(0, q, self.Ts)
        C.check_torque(
            np.zeros(self.n), self._tau_lim, 0.0, self._prev_tau, self.Ts, 1.0, self._tau
        )
        self.reset(q)

    def watch(self, fresh: bool, k: int, t: float) -> None:
        """The encoder watchdog: call once per sample before :meth:`step`."""
        self._stale = 0 if fresh else self._stale + 1
        if self._stale >= self.limits.stale_samples:
            raise SafetyTrip(
                f"stale encoders: no fresh reading for {self._stale} samples (robot or link dead)",
                k,
                t,
            )

    #: How the workspace check names its condition number (a platform's is scale-aware).
    _cond_label = "cond(S)"

    def _reach_margin(self, qe) -> np.ndarray:
        """Per chain, the distance [m] of ``qe`` to the boundary of its reach."""
        return self.model.reach_margin(qe)

    def _check_workspace(self, qe, k, t, exc=SafetyTrip):
        """The workspace at ``qe``: reach margin, transmission and the (scale-aware)
        ``cond(S)`` against the limits; raises ``exc`` naming the first one broken, else
        returns ``(reach margins, transmissions, condition number)``."""
        L = self.limits
        m = self.model
        try:
            rm = self._reach_margin(qe)
            tr = m.transmission(qe)
            cond = m.scaled_condition_number(qe)  # = condition_number on a point machine
        except RapmError as e:
            raise _make(exc, f"workspace: {e}", k, t) from None
        if np.min(rm) < L.min_reach_margin:
            j = int(np.argmin(rm))
            raise _make(exc, f"workspace: chain {j + 1} reach margin {rm[j] * 1e3:.2f} mm < "
                        f"{L.min_reach_margin * 1e3:g} mm", k, t)  # fmt: skip
        if np.min(tr) < L.min_transmission:
            j = int(np.argmin(tr))
            raise _make(exc, f"workspace: chain {j + 1} transmission {tr[j]:.3f} < "
                        f"{L.min_transmission:g}", k, t)  # fmt: skip
        if not cond <= L.max_condition:
            raise _make(
                exc, f"workspace: {self._cond_label} = {cond:.3g} > {L.max_condition:g}", k, t
            )
        return rm, tr, cond

    def _check(self, k, qa, dt):
        """The compiled reading check of sample ``k`` (``dt`` s since the last reading):
        ``(code, j, value)``, code 0 when the reading passes. A mechanism's own safety layer
        overrides this one method (the platform's checks its pose too)."""
        return C.check_reading(
            self.model.P, qa, self._prev_qa, self.qa_d, k, self._since, self._qe, dt,
            self._lim, self._jmin_a, self._jmax_a, self._guess, self.last_inconsistency,
        )  # fmt: skip

    def step(self, k, t, qa) -> np.ndarray:
        qa = np.asarray(qa, dtype=float)
        dt = max(k - self._prev_k, 1) * self.Ts
        code, j, v = self._check(k, qa, dt)
        if code:
            raise SafetyTrip(self._reading_message(code, j, v, k, qa), k, t)
        self._qe, self._guess = self._guess, self._qe
        self._prev_qa[:] = qa
        self._prev_k = k
        raw = np.asarray(self.inner.step(k, t, qa), dtype=float)
        if raw.shape != (self.n,):
            raise SafetyTrip(f"the controller returned torques of shape {raw.shape}", k, t)
        L = self.limits
        scale = 1.0 if L.ramp_time <= 0 else min(1.0, t / L.ramp_time)
        tau = self._tau
        code, j, v = C.check_torque(
            raw, self._tau_lim, scale, self._prev_tau, dt, L.torque_rate_limit, tau
        )
        if code:
            raise SafetyTrip(self._torque_message(code, j, v, raw), k, t)
        check_internal_torque(self.model, self._qe, tau, L.max_internal_torque, k, t)
        self._tau, self._prev_tau = self._prev_tau, tau
        return tau.copy()

    def _reading_message(self, code, j, v, k, qa) -> str:
        L = self.limits
        j1 = j + 1
        return {
            C.NONFINITE: f"non-finite encoder reading {qa.tolist()}",
            C.FROZEN: f"frozen encoder {j1}: reading unchanged for {k - self._since[j]} "
            f"samples (>= frozen_samples {L.frozen_samples}) while its reference moved "
            f"{v:.4f} rad (> frozen_motion {L.frozen_motion:g} rad)",
            C.FK_FAILED: f"encoder readings {np.round(qa, 5).tolist()} rad do not assemble "
            "(least-squares FK failed)",
            C.INCONSISTENT: f"encoder inconsistency: the redundant encoders disagree, residual "
            f"{v:.4g} rad on encoder {j1} (> max_inconsistency {L.max_inconsistency:g} rad); an "
            "encoder slipped, froze or lost counts",
            C.TRACKING: f"joint {j1} is {v:.4f} rad from its reference (> max_tracking_error "
            f"{L.max_tracking_error:g} rad)",
            C.BELOW_MIN: f"joint {j1} angle {v:.4f} rad below joint_min",
            C.ABOVE_MAX: f"joint {j1} angle {v:.4f} rad above joint_max",
            C.VELOCITY: f"joint {j1} rate {v:.3g} rad/s > max_joint_velocity "
            f"{L.max_joint_velocity:g} rad/s",
            C.REACH: f"workspace: chain {j1} reach margin {v * 1e3:.2f} mm < min_reach_margin "
            f"{L.min_reach_margin * 1e3:g} mm",
            C.TRANSMISSION: f"workspace: chain {j1} transmission {v:.3f} < min_transmission "
            f"{L.min_transmission:g}",
            C.CONDITION: f"workspace: cond(S) = {v:.3g} > max_condition {L.max_condition:g}",
        }[code]

    def _torque_message(self, code, j, v, raw) -> str:
        j1 = j + 1
        if code == C.TORQUE_NONFINITE:
            return f"the controller returned non-finite torques {raw.tolist()}"
        if code == C.TORQUE_LIMIT:
            return (
                f"torque limit: the controller asked {v:.4g} N m on joint {j1} "
                f"(limit {self._tau_lim[j]:g} N m)"
            )
        return (
            f"torque-rate limit: joint {j1} changes at {v:.4g} N m/s "
            f"(limit {self.limits.torque_rate_limit:g} N m/s)"
        )

    def settings(self) -> dict:
        lim = self.limits.settings()
        lim["torque_limit"] = self._tau_lim.tolist()
        return {**super().settings(), "safety": lim}

    @property
    def qe_hat(self) -> np.ndarray:
        return self._qe


def check_internal_torque(model: Mechanism, qe, tau, cap: float, k: int = -1, t=math.nan):
    """Trip (:class:`SafetyTrip`) if the internal torque ``|N tau|`` [N m] -- the part of
    ``tau`` (n,) in the null space of ``S^T``, ``S`` of ``model`` at the estimate ``qe``
    (m,) -- exceeds ``cap`` [N m] (``inf``: never; nothing computed). Returns it (NaN
    when not computed)."""
    if not math.isfinite(cap):
        return math.nan
    try:
        S = model.jacobian(qe)
    except RapmError as exc:
        raise SafetyTrip(f"internal torque: {exc}", k, t) from None
    v = float(
        _dist.internal_torque_norm(S, np.asarray(tau, float), _dist.distribution_work(*S.shape))
    )
    if not v <= cap:
        raise SafetyTrip(
            f"internal torque |N tau| = {v:.4g} N m > max_internal_torque {cap:g} N m "
            "(the motors load each other)",
            k,
            t,
        )
    return v


def _make(exc, msg, k, t):
    return exc(msg, k, t) if exc is SafetyTrip else exc(msg)
