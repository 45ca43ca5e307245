"""Residual-based fault detection and isolation (pure functions and two small filters).

Two residuals, each usable by any controller (they need only the encoder angles and
the torques the controller sent):

* **Encoder residual** (:func:`encoder_residual`): the least-squares forward-kinematics
  inconsistency ``r = qa - IK(qe_hat)`` over all ``n`` encoders [rad]. With ``n = 2``
  it is identically zero (nothing to compare). With one degree of redundancy
  (``n = 3``) every encoder fault moves ``r`` along the same direction (the null
  space of ``S^T``, near ``(1, 1, 1)/sqrt 3`` on the paper's circle), so one sample
  detects a fault but cannot say *which* encoder: :func:`isolate_encoder` uses time
  instead — the leave-one-out estimate that agrees with a prediction from before the
  fault names the faulty encoder.
* **Dynamics residual** (:class:`MomentumResidual`): the generalised-momentum observer
  (De Luca and Mattone, 2003) of the task-space model eq. (1). With ``p = Me dqe`` and
  ``dp/dt = S^T (tau - f_a) + Ce^T dqe`` (from ``dMe/dt = Ce + Ce^T``),
  ``rho_k = K (p_k - p_0 - sum_j T_s (S^T (tau_j - f_j) + Ce_j^T dqe_j + rho_j))`` [N]
  follows ``K/(s + K)`` times the task-space force the model does not explain: the
  part of commanded minus delivered torque along range(S) (plus model error). No
  acceleration is differentiated. :func:`isolate_actuator` fits the residual with each
  actuator's own filtered contribution ``S_i tau_i``: a lost actuator ``i`` gives
  ``rho ~ -g_i``, a derated one ``rho ~ -a g_i`` with ``0 < a < 1``.

Thresholds are not set by hand: :mod:`rapm.studies.faults` measures each
statistic's peak on fault-free realistic runs over >= 20 seeds and sets the threshold
to a stated multiple of the largest peak (docs/faults.md).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..errors import ParameterError
from ..mechanism.kernels.point import forward_kinematics, inverse_kinematics


@dataclass(frozen=True)
class Thresholds:
    """Detector settings.

    ``encoder`` [rad]: alarm when ``|r - r_base|_2`` exceeds it, ``r`` the FK
    inconsistency and ``r_base`` its exponential average over ``baseline_time`` [s]
    (frozen while an alarm is pending); ``encoder_rate`` [rad/s]: alarm when the
    encoder rates are inconsistent, ``|dqa - S S^+ dqa|_2`` above it (a frozen or
    dropped reading shows there at once);
    ``momentum`` [N]: alarm when ``|rho|_2`` exceeds it; ``persistence``: consecutive
    samples above threshold before an alarm; ``arm_time`` [s]: no alarm before (the
    start-up transient); ``momentum_gain`` ``K`` [1/s] of the momentum observer.

    The defaults of ``encoder``, ``encoder_rate`` and ``momentum`` are those measured by
    ``rapm faults --mechanism shang2009`` for the coordination controller (map "pinv"):
    1.5 x the largest fault-free peak over 20 realistic seeds (docs/faults.md); the
    other fields are stated choices. ``rapm faults``
    recomputes them for the mechanism it runs.
    """

    encoder: float = 7.3e-4
    encoder_rate: float = 0.053
    momentum: float = 2.86
    persistence: int = 3
    arm_time: float = 0.2
    momentum_gain: float = 50.0
    baseline_time: float = 0.1

    def __post_init__(self):
        for f in ("encoder", "encoder_rate", "momentum", "momentum_gain", "baseline_time"):
            v = getattr(self, f)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ParameterError(f"thresholds.{f}", v, "must be a finite number > 0")
        if not (isinstance(self.persistence, int) and self.persistence >= 1):
            raise ParameterError("thresholds.persistence", self.persistence, "must be >= 1")
        if not (np.isfinite(self.arm_time) and self.arm_time >= 0):
            raise ParameterError("thresholds.arm_time", self.arm_time, "must be >= 0 [s]")

    def settings(self) -> dict:
        return asdict(self)


def thresholds_from_dict(d) -> Thresholds:
    """:class:`Thresholds` from a table (an experiment file's ``fault_thresholds``): the
    measured defaults with the given fields replaced; unknown keys are refused."""
    fields = tuple(Thresholds.__dataclass_fields__)
    if not isinstance(d, dict):
        raise ParameterError("experiment.fault_thresholds", d, f"must be a table of {fields}")
    bad = sorted(set(d) - set(fields))
    if bad:
        raise ParameterError(f"experiment.fault_thresholds.{bad[0]}", d[bad[0]], f"one of {fields}")
    return Thresholds(**d)


def encoder_residual(P, qa, guess):
    """``(qe_hat (2,), r (n,))``: least-squares FK of all encoders ``qa`` [rad] and its
    inconsistency [rad]; raises nothing, returns NaNs if the readings do not assemble."""
    qe, r, _, status = forward_kinematics(
        P, np.ascontiguousarray(qa, float), guess, True, 1e-13, 30
    )
    if status == 1:
        return np.full(2, np.nan), np.full(len(qa), np.nan)
    return qe, r


def subset_estimate(P, qa, keep, guess):
    """Task position (2,) [m] from the encoders ``keep`` only (least squares; exact for
    two); NaN if they do not assemble."""
    keep = np.asarray(keep, dtype=np.int64)
    qe, _, _, status = forward_kinematics(
        np.ascontiguousarray(P[keep]), np.ascontiguousarray(qa[keep], float), guess, True, 1e-13, 30
    )
    return np.full(2, np.nan) if status == 1 else qe


def substitute_encoders(P, qa, bad, guess):
    """``(qa', qe)``: the readings of the encoders ``bad`` replaced by the ones implied by
    the least-squares FK ``qe`` of the healthy encoders (``IK_i(qe)``)."""
    keep = [i for i in range(P.shape[0]) if i not in bad]
    qe = subset_estimate(P, qa, keep, guess)
    q = np.array(qa, dtype=float)
    if np.all(np.isfinite(qe)):
        qik, _, badc = inverse_kinematics(P, qe)
        if badc < 0:
            for i in bad:
                q[i] = qik[i]
    return q, qe


def leave_one_out(P, qa, candidates, guess) -> np.ndarray:
    """(n, 2) [m]: row ``i`` the least-squares FK of the candidate encoders without ``i``
    (NaN for non-candidates, or with fewer than 2 left)."""
    out = np.full((P.shape[0], 2), np.nan)
    for i in candidates:
        keep = [j for j in candidates if j != i]
        if len(keep) >= 2:
            out[i] = subset_estimate(P, qa, keep, guess)
    return out


def extrapolate(history, lag: int, span: int = 5):
    """Predict the present from ``history`` (a sequence of arrays, newest last): the
    entry ``lag`` samples ago plus ``lag`` times its mean change over ``span`` samples."""
    if len(history) < lag + span + 1:
        return history[0] if len(history) else None
    q0, q1 = history[-lag], history[-lag - span]
    return q0 + lag * (q0 - q1) / span


def isolate_encoder(loo_now, loo_pred, candidates, distance=None):
    """``(i, distances)``: the candidate encoder whose leave-one-out estimate (row ``i`` of
    ``loo_now`` (n, m)) moved as predicted from before the fault (``loo_pred``): the
    estimate without the faulty encoder is the one the fault did not disturb.
    Comparing each subset with its *own* prediction cancels the offsets between the
    subsets that calibration errors cause. ``distance(d)`` measures a task-space
    difference (default ``hypot`` of a point's [m]; a platform's view counts the
    rotation as the arc at the characteristic length)."""
    d = np.full(loo_now.shape[0], np.inf)
    for i in candidates:
        diff = loo_now[i] - loo_pred[i]
        v = float(np.hypot(*diff)) if distance is None else float(distance(diff))
        if np.isfinite(v):
            d[i] = v
    return int(np.argmin(d)), d


def isolate_actuator(rho, g, candidates, scale=None):
    """``(i, a, misfit)``: the actuator whose filtered contribution ``g[i]`` (m,) [N]
    explains the momentum residual ``rho`` (m,) [N] best as ``rho = -a g_i``.

    ``a`` is the fitted share of actuator ``i``'s commanded torque that did not arrive
    (1: lost); ``misfit = |rho + a g_i| / |rho|`` (0: fully explained). ``scale`` (m,)
    weights the task directions of the fit (a platform: ``(1, 1, 1/L)``, a moment
    counted as the force at the characteristic distance L); None: unweighted (m = 2)."""
    if scale is not None:
        rho = np.asarray(rho, float) * scale
        g = np.asarray(g, float) * scale
        norm = np.linalg.norm
    else:

        def norm(v):
            return np.hypot(*v)

    best = (-1, 0.0, np.inf)
    nr = float(norm(rho))
    for i in candidates:
        gg = float(g[i] @ g[i])
        if gg <= 0 or nr == 0:
            continue
        a = -float(rho @ g[i]) / gg
        mis = float(norm(rho + a * g[i])) / nr
        if a > 0 and mis < best[2]:
            best = (int(i), a, mis)
    return best


class MomentumResidual:
    """The generalised-momentum residual of the nominal task-space model (see module).

    Per sample ``k``: ``observe(qe, dqe)`` with the estimated state returns ``rho_k``
    (m,) [N, and N m for a platform's rotation] (integrating the model over the last
    sample); then ``hold(dqa, tau)`` records the torques applied from ``t_k`` to
    ``t_{k+1}`` (what the drives will really output: delayed, clipped). It also keeps
    ``g`` (n, m): each actuator's contribution ``S_i tau_i`` through the same filter
    ``K/(s + K)``, for :func:`isolate_actuator`. On a platform with gravity the model's
    ``dp/dt`` carries ``- g(qe)`` as well.
    """

    def __init__(self, model, sample_time: float, gain: float, smoothing: float = 1e-3):
        from .views import view

        self.view = view(model)
        self.n = model.n
        self.m = self.view.m
        self.dt = float(sample_time)
        self.K = float(gain)
        self.smoothing = float(smoothing)
        self.reset()

    def reset(self) -> None:
        """Restart the observer at the next sample (e.g. after the estimate changed)."""
        self.rho = np.zeros(self.m)
        self.g = np.zeros((self.n, self.m))
        self._p0 = None
        self._now = None
        self._prev = None

    def observe(self, qe, dqe) -> np.ndarray:
        qe = np.ascontiguousarray(qe, float)
        dqe = np.ascontiguousarray(dqe, float)
        terms = self.view.terms(qe, dqe)
        if terms is None or not np.all(np.isfinite(dqe)):
            self._now = None
            return self.rho
        Me, Ce, S, grav = terms
        p = Me @ dqe
        if self._p0 is None:
            self._p0 = p.copy()
            self._integral = np.zeros(self.m)
        elif self._prev is not None:
            S_, Ce_, dqe_, grav_, tau_, f_ = self._prev
            rate = S_.T @ (tau_ - f_) + Ce_.T @ dqe_ + self.rho
            if grav_ is not None:
                rate = rate - grav_
            self._integral += self.dt * rate
            a = np.exp(-self.K * self.dt)
            self.g = a * self.g + (1 - a) * (S_ * tau_[:, None])
            self.rho = self.K * (p - self._p0 - self._integral)
        self._now = (S, Ce, dqe, grav)
        return self.rho

    def hold(self, dqa, tau_applied) -> None:
        if self._now is None:
            self._prev = None
            return
        f = self.view.friction(dqa, self.smoothing)
        self._prev = (*self._now, np.array(tau_applied, float), f)
