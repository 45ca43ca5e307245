"""Law-agnostic fault tolerance: a controller wrapper that detects, isolates and
reconfigures around the inner law (any object of the controller protocol).

Per sample the wrapper

1. checks the encoders: the change of the FK inconsistency
   (:func:`.detect.encoder_residual`) from its slowly adapting baseline (time constant
   ``thresholds.baseline_time``: the calibration error's share is no fault) and of the
   rates; once an encoder fault is isolated (:func:`.detect.isolate_encoder`) it
   replaces that reading, for the inner law and for itself, by the one implied by the
   least-squares FK of the healthy encoders plus that encoder's offset from them
   before the fault (:func:`.detect.substitute_encoders`);
2. estimates ``qe`` (FK), ``dqa`` (backward difference), ``dqe = S^+ dqa`` and runs the
   momentum residual (:class:`.detect.MomentumResidual`) with the torques the drives
   will really output (its own, delayed by ``delay_samples`` and clipped at
   ``torque_limit``, as the scenario's drives do);
3. on an actuator alarm isolates the actuator (:func:`.detect.isolate_actuator`);
4. asks the inner law for ``tau`` (n,) and, with actuators ``L`` lost, keeps only its
   task-space effect ``F = S^T tau`` at the estimated pose and redistributes it by the
   minimum-norm solution over the remaining actuators: ``tau_H = S_H (S_H^T S_H)^-1 F``,
   ``tau_L = 0``, where ``S_H`` are the healthy rows of ``S`` (the reduced machine).

It stops safely — zero torque from that sample on, the run ends with
``"stopped safely: REASON"`` — when the reduced machine is near its singular set
(``cond(S_H) > max_condition``), when fewer actuators than task coordinates m remain
(under-actuated: fewer than two on a point machine, three on a platform), or when an
actuator fault is not explained by a lost or weakened drive (a seized joint). With
``mode="stop"`` it stops at the first alarm, with ``mode="monitor"`` it only records.

On a platform (m = 3) the same steps run on the platform's kernels through
:mod:`.views`: ``cond`` is then the scale-aware ``cond(S_H diag(1, 1, 1/L))``, the
momentum residual's size ``|(Fx, Fy, M/L)|`` [N], and encoders can disagree only with
n > 3 (docs/faults.md, "On a platform"). With n - 1 = m after a loss ``S_H`` is square:
the redistribution is the unique ``tau_H = S_H^-T F`` (no preload left).

Everything it decided is in ``events`` and in ``settings()["fault_tolerance"]``.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ..control.wrappers import ControllerWrapper
from ..errors import ParameterError, RapmError
from .detect import (
    MomentumResidual,
    Thresholds,
    extrapolate,
    isolate_actuator,
    isolate_encoder,
)
from .views import view

MODES = ("monitor", "stop", "reconfigure")

#: Largest ``cond(S_H)`` of the reduced machine it still drives (torques grow with it).
DEFAULT_MAX_CONDITION = 10.0
#: An actuator residual counts as "a drive delivered less" if ``0 < a <= A_MAX`` and the
#: fit's misfit is below ``MAX_MISFIT`` (see :func:`.detect.isolate_actuator`); a seized
#: joint's reaction torque gives larger shares (``rapm faults`` reports both ranges; on
#: shang2009 lost drives gave 0.8-1.5 and seized joints 2.6-6.4 in our runs). A seizure
#: taken for a lost drive is caught at the next alarm (no redundancy left: stop).
A_MAX = 2.0
MAX_MISFIT = 0.5
#: Samples after a reconfiguration before the momentum residual may alarm again.
HOLD_OFF = 5
#: An actuator alarm this soon [s] after an actuator reconfiguration revises it (see
#: ``step``): the residual restarted at the reconfiguration, so the second isolation is
#: the cleaner one.
VERIFY_TIME = 0.2


def _wrap(a):
    """Angles [rad] wrapped to (-pi, pi]."""
    return np.arctan2(np.sin(a), np.cos(a))


class SafeStop(RapmError):
    """The fault-tolerant controller stopped the machine (torques zero) on purpose."""

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(f"stopped safely: {reason}")


class FaultTolerant(ControllerWrapper):
    """Detection, isolation and reconfiguration around ``inner`` (see module); a
    :class:`~rapm.control.wrappers.ControllerWrapper` (the loop calls its ``step``).

    ``model`` (the nominal :class:`~rapm.mechanism.Mechanism`) and ``sample_time`` [s]
    default to the inner law's attributes of those names.
    """

    def __init__(
        self,
        inner,
        model=None,
        sample_time=None,
        mode: str = "reconfigure",
        thresholds: Thresholds | None = None,
        delay_samples: int = 0,
        torque_limit: float = math.inf,
        max_condition: float = DEFAULT_MAX_CONDITION,
    ):
        if mode not in MODES:
            raise ParameterError("fault_tolerance", mode, f"must be one of {MODES}")
        super().__init__(inner)
        self.model = model if model is not None else getattr(inner, "model", None)
        dt = sample_time if sample_time is not None else getattr(inner, "sample_time", None)
        if self.model is None or dt is None:
            raise ParameterError(
                "fault_tolerance", type(inner).__name__, "needs the model and the sample time"
            )
        self.dt = float(dt)
        self.mode = mode
        self.thresholds = thresholds or Thresholds()
        self.delay_samples = int(delay_samples)
        self.torque_limit = float(torque_limit)
        self.max_condition = float(max_condition)
        self.view = view(self.model)
        #: The task dimension m: with fewer than m healthy drives the machine is
        #: under-actuated (a platform of n = 3 chains after one loss, a point machine
        #: of n = 2).
        self.m = self.view.m
        self.momentum = MomentumResidual(self.model, self.dt, self.thresholds.momentum_gain)

    # ------------------------------------------------------------------ protocol
    def reset(self, qa) -> None:
        qa = np.asarray(qa, dtype=float)
        super().reset(qa)
        self.bad_encoders: list[int] = []
        self.lost: list[int] = []
        self.events: list[dict] = []
        self.log: list[tuple] = []  # (t, encoder stat [rad], rate stat [rad/s], |rho| [N], cond)
        self._qe = self.model.forward_kinematics(qa)
        self._qa_raw_prev = qa.copy()
        self._qa_prev = qa.copy()
        self._qa_prev2 = qa.copy()
        self._loo_hist: deque = deque(maxlen=16)
        self._offset = None  # per encoder: reading minus what the others imply (baseline)
        self._offset_frozen = np.zeros(self.n)
        self._fifo = deque([np.zeros(self.n)] * self.delay_samples)
        self._cnt_e = self._cnt_m = 0
        self._d_acc = np.zeros(self.n)
        self._latched_e = self._latched_m = False
        self._hold = 0
        self._t_reconf = -math.inf
        self._r_base = None
        self.momentum.reset()
        self._sig: dict = {}

    def _event(self, t, event, what, chain, **detail) -> None:
        self.events.append(
            {"t": round(float(t), 6), "event": event, "what": what, "chain": chain + 1, **detail}
        )

    def _encoders(self, t, qa, armed):
        """Encoder check; returns ``(qe, qa_use, stat_e, stat_v, pending)``."""
        th = self.thresholds
        V = self.view
        H = [i for i in range(self.n) if i not in self.bad_encoders]
        qe, rh = V.fk(H, qa[H], self._qe)
        if not np.all(np.isfinite(qe)):
            raise SafeStop(f"the encoder readings do not assemble at t = {t:.4f} s")
        redundant = len(H) > V.m  # more encoders than task coordinates: they can disagree
        stat_e = stat_v = 0.0
        loo = None
        if redundant:
            if self._r_base is None:
                self._r_base = rh.copy()
            stat_e = float(np.linalg.norm(rh - self._r_base))
            S = V.jacobian(H, qe)
            dqa = _wrap(qa[H] - self._qa_raw_prev[H]) / self.dt
            if S is not None:
                stat_v = float(np.linalg.norm(dqa - S @ np.linalg.lstsq(S, dqa, rcond=None)[0]))
            loo = self._leave_one_out(qa, H)
        self._qa_raw_prev = qa.copy()
        pending = armed and (stat_e > th.encoder or stat_v > th.encoder_rate)
        self._cnt_e = self._cnt_e + 1 if pending else 0
        if redundant and not pending:  # slowly varying parts (calibration error): no fault
            a = self.dt / th.baseline_time
            self._r_base += a * (rh - self._r_base)
            implied = np.array(
                [V.ik_all(q)[i] if np.all(np.isfinite(q)) else qa[i] for i, q in enumerate(loo)]
            )
            off = _wrap(qa - implied)
            self._offset = off if self._offset is None else self._offset + a * (off - self._offset)
        if loo is not None:
            self._loo_hist.append(loo)
        if not pending:
            self._d_acc = np.zeros(self.n)
        elif redundant and len(self._loo_hist) > self._cnt_e + 7:
            # evidence over the pending samples: each subset against its own prediction
            # from before the alarm began (one sample of margin)
            pred = extrapolate(list(self._loo_hist)[:-1], self._cnt_e + 1)
            self._d_acc = self._d_acc + isolate_encoder(loo, pred, H, V.distance)[1]
        if self._cnt_e >= th.persistence and not self._latched_e and redundant:
            i = int(np.argmin(self._d_acc)) if np.any(np.isfinite(self._d_acc)) else H[0]
            if not np.any(self._d_acc > 0):  # no history yet (alarm right after arming)
                pred = extrapolate(list(self._loo_hist)[:-1], 1)
                i = isolate_encoder(loo, pred, H, V.distance)[0]
            self._event(t, "detected", "encoder", i, residual_rad=stat_e, rate_residual=stat_v)
            if self.mode == "stop":
                raise SafeStop(f"encoder {i + 1} fault detected at t = {t:.4f} s")
            if self.mode == "monitor":
                self._latched_e = True
            else:
                self.bad_encoders.append(i)
                if self._offset is not None:
                    self._offset_frozen[i] = self._offset[i]
                self._event(t, "reconfigured", "encoder", i, action="reading replaced by FK")
                self.momentum.reset()
                self._hold = HOLD_OFF
                self._cnt_e = 0
                self._r_base = None
                self._loo_hist.clear()
                pending = False
        qa_use = qa
        if self.bad_encoders:
            qa_use, qe = self._substitute(qa)
            for i in self.bad_encoders:
                qa_use[i] += self._offset_frozen[i]
        elif pending and self.mode == "reconfigure":
            # until the faulty encoder is named, the law sees the readings extrapolated
            # from the last consistent samples
            qa_use = self._qa_prev + _wrap(self._qa_prev - self._qa_prev2)
            qe = self.model.forward_kinematics_lsq(qa_use, self._qe).qe
        return qe, qa_use, stat_e, stat_v, pending

    def _leave_one_out(self, qa, candidates) -> np.ndarray:
        """(n, m): row ``i`` the least-squares FK of the candidate encoders without ``i``
        (NaN for non-candidates, or with fewer than m left)."""
        V = self.view
        out = np.full((self.n, V.m), np.nan)
        for i in candidates:
            keep = [j for j in candidates if j != i]
            if len(keep) >= V.m:
                out[i] = V.fk(keep, qa[keep], self._qe)[0]
        return out

    def _substitute(self, qa):
        """``(qa', qe)``: the readings of the isolated encoders replaced by the ones
        implied by the least-squares FK ``qe`` of the healthy encoders (``IK_i(qe)``)."""
        V = self.view
        keep = [i for i in range(self.n) if i not in self.bad_encoders]
        qe = V.fk(keep, qa[keep], self._qe)[0]
        q = np.array(qa, dtype=float)
        if np.all(np.isfinite(qe)):
            qik = V.ik(qe)
            if qik is not None:
                for i in self.bad_encoders:
                    q[i] = qik[i]
        return q, qe

    def step(self, k, t, qa) -> np.ndarray:
        th = self.thresholds
        qa = np.asarray(qa, dtype=float)
        armed = t >= th.arm_time - 1e-12
        qe, qa_use, stat_e, stat_v, pending = self._encoders(t, qa, armed)
        # state estimate and momentum residual
        dqa = _wrap(qa_use - self._qa_prev) / self.dt
        self._qa_prev2 = self._qa_prev
        self._qa_prev = qa_use
        V = self.view
        S = V.jacobian(range(self.n), qe)
        if S is None:
            raise SafeStop(
                f"the estimated pose left chain {V.unreachable(qe) + 1}'s reach at t = {t:.4f} s"
            )
        dqe = np.linalg.lstsq(S, dqa, rcond=None)[0]
        rho = self.momentum.observe(qe, dqe)
        stat_m = V.force_norm(rho)
        if self._hold > 0 or pending:  # an encoder alarm explains a dynamics residual
            self._hold = max(self._hold - 1, 0)
            self._cnt_m = 0
        else:
            self._cnt_m = self._cnt_m + 1 if armed and stat_m > th.momentum else 0
        healthy = [i for i in range(self.n) if i not in self.lost]
        if self._cnt_m >= th.persistence and not self._latched_m:
            i, a, mis = isolate_actuator(rho, self.momentum.g, healthy, V.fit_scale)
            self._event(
                t, "detected", "actuator", i, residual_N=stat_m, share=a, misfit=round(mis, 4)
            )
            if self.mode == "stop":
                raise SafeStop(f"actuator fault detected at t = {t:.4f} s (|rho| = {stat_m:.3g} N)")
            if self.mode == "monitor":
                self._latched_m = True
            else:
                if i < 0 or mis > MAX_MISFIT or a > A_MAX:
                    raise SafeStop(
                        f"actuator fault at t = {t:.4f} s not explained by a lost or weakened "
                        f"drive (best: chain {i + 1}, share {a:.3g}, misfit {mis:.3g}): seized?"
                    )
                action = "torque redistributed"
                if self.lost and t - self._t_reconf <= VERIFY_TIME:
                    # a clean alarm right after a reconfiguration names another drive: the
                    # first isolation was wrong (two drives' rows nearly parallel), so the
                    # drive dropped then is given back (if it is lost too, it alarms again)
                    back = self.lost.pop()
                    healthy.append(back)
                    action = f"isolation revised: drive {back + 1} given back"
                self.lost.append(i)
                healthy.remove(i)
                if len(healthy) < self.m:
                    raise SafeStop(
                        f"only {len(healthy)} actuator(s) left at t = {t:.4f} s: "
                        f"under-actuated (the task has {self.m} coordinates)"
                    )
                self._event(t, "reconfigured", "actuator", i, action=action)
                self._t_reconf = t
                self.momentum.reset()
                self._hold = HOLD_OFF
                self._cnt_m = 0
        # the law, then the redistribution
        tau = np.asarray(self.inner.step(k, t, qa_use), dtype=float)
        c = 1.0
        if self.lost:
            SH = S[healthy]
            c = V.condition(SH)
            if not c <= self.max_condition:
                raise SafeStop(
                    f"the remaining chains {[h + 1 for h in healthy]} cannot hold the task at "
                    f"t = {t:.4f} s: {V.cond_name}(S_H) = {c:.3g} > {self.max_condition:g}"
                )
            F = S.T @ tau
            out = np.zeros(self.n)
            out[healthy] = SH @ np.linalg.solve(SH.T @ SH, F)
            tau = out
        # what the drives will output, for the momentum model
        self._fifo.append(tau)
        applied = np.clip(self._fifo.popleft(), -self.torque_limit, self.torque_limit)
        applied[self.lost] = 0.0
        self.momentum.hold(dqa, applied)
        self._qe = qe
        self.log.append((float(t), stat_e, stat_v, stat_m, c))
        self._sig = {"fault_encoder_residual": stat_e, "fault_momentum_residual": rho}
        return tau

    def signals(self) -> dict:
        return {**super().signals(), **self._sig}

    def settings(self) -> dict:
        return {
            **super().settings(),
            "fault_tolerance": {
                "mode": self.mode,
                "thresholds": self.thresholds.settings(),
                "delay_samples": self.delay_samples,
                "torque_limit": None if math.isinf(self.torque_limit) else self.torque_limit,
                "max_condition": self.max_condition,
                "events": list(getattr(self, "events", [])),
            },
        }


def find_tolerant(controller):
    """The :class:`FaultTolerant` inside a chain of wrappers (``.inner``), or None."""
    c = controller
    while c is not None:
        if isinstance(c, FaultTolerant):
            return c
        c = getattr(c, "inner", None)
    return None
