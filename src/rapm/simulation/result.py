"""One closed-loop run's time series and the metrics computed from them.

Sign conventions: ``e_a = qa_d - qa`` with ``qa`` the encoder readings (what the
paper plots), ``eps_a`` its neighbour differences (eq. 6), ``e_task = qe_d - qe`` with
``qe`` the plant's *true* end-effector position (which the paper could not measure).
A run that diverged keeps its partial data, ``stable = False`` and its ``failure``;
its metrics are those of the partial data and are never presented as a stable run's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._jit import kernel
from ..mechanism.kernels.actuators import distribution_work, internal_torque_norm
from ..mechanism.kernels.point import jacobian_into

SERIES = (
    "t",
    "qa",
    "qa_d",
    "qe",
    "dqe",
    "qe_d",
    "dqe_d",
    "tau",
    "e_a",
    "eps_a",
    "e_task",
    "inconsistency",
    "qe_hat",
    "closure_residual",
)


def coordination_errors(e: np.ndarray) -> np.ndarray:
    """``eps_i = e_i - e_{i+1}`` (cyclic) for each row of the joint errors ``e`` (k, n)
    [rad]: :func:`rapm.control.coordination.neighbour_differences` per sample."""
    return e - np.roll(e, -1, axis=1)


@dataclass
class RunResult:
    """Time series of one run on the sample grid (``len(t)`` samples)."""

    controller: str
    t: np.ndarray
    qa: np.ndarray
    qa_d: np.ndarray
    qe: np.ndarray
    dqe: np.ndarray
    qe_d: np.ndarray
    dqe_d: np.ndarray
    tau: np.ndarray
    inconsistency: np.ndarray
    qe_hat: np.ndarray
    closure_residual: np.ndarray
    stable: bool
    failure: str = ""
    sample_time: float = 0.002
    settings: dict = field(default_factory=dict)
    #: The controller's signals as series (len(t), size), by name, and their units.
    signals: dict = field(default_factory=dict)
    signal_units: dict = field(default_factory=dict)
    #: The controller's own figure style (its ``label``/``color``; "" for the default).
    label: str = ""
    color: str = ""
    #: The nominal model's chain data (rapm.model.layout), for the internal torque.
    model_P: np.ndarray | None = None

    @property
    def e_a(self) -> np.ndarray:
        """``qa_d - qa`` wrapped to (-pi, pi] (a joint may cross the +-pi cut)."""
        d = self.qa_d - self.qa
        return np.arctan2(np.sin(d), np.cos(d))

    @property
    def eps_a(self) -> np.ndarray:
        return coordination_errors(self.e_a)

    @property
    def e_task(self) -> np.ndarray:
        """``qe_d - qe`` (N, m); a platform's angle (m = 3) wrapped to (-pi, pi]."""
        d = self.qe_d - self.qe
        if d.ndim == 2 and d.shape[1] == 3:
            d[:, 2] = np.arctan2(np.sin(d[:, 2]), np.cos(d[:, 2]))
        return d

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(getattr(self, k)) for k in SERIES}


METRIC_KEYS = (
    "rms_tracking_error_rad",
    "max_tracking_error_rad",
    "rms_coordination_error_rad",
    "max_coordination_error_rad",
    "rms_task_error_m",
    "max_task_error_m",
    "rms_torque_Nm",
    "peak_torque_Nm",
    "control_energy",
    "rms_encoder_inconsistency_rad",
    "max_closure_residual_m",
    "rms_internal_torque_Nm",
)


def _rms(x, axis=0):
    return np.sqrt(np.mean(np.square(x), axis=axis)) if len(x) else np.full(x.shape[1:], np.nan)


@kernel
def internal_torque_into(P, qe, tau, work, out):
    """Per sample ``k``, ``|N tau_k|`` [N m] into ``out`` (K,): the norm of the part of
    ``tau`` (K, n) in the null space of ``S^T`` (the antagonistic load that moves
    nothing), ``N = I - S (S^T S)^{-1} S^T`` with ``S`` of the chain data ``P`` at ``qe``
    (K, m); NaN where ``S`` cannot be evaluated. ``work``: a
    :class:`~rapm.dynamics.distribution.DistributionWork` for (n, m)."""
    K, n = tau.shape
    m = qe.shape[1]
    S = np.empty((n, m))
    for k in range(K):
        bad, _ = jacobian_into(P, qe[k, 0], qe[k, 1], S)
        out[k] = np.nan if bad >= 0 else internal_torque_norm(S, tau[k], work)


def internal_torque(model_P, qe, tau) -> np.ndarray:
    """Per sample, the norm of the part of ``tau`` (K, n) in the null space of ``S^T``
    [N m], with ``S`` of the nominal model at ``qe`` (K, m) (:func:`internal_torque_into`)."""
    tau = np.ascontiguousarray(tau, dtype=float)
    out = np.empty(len(tau))
    if len(tau):
        internal_torque_into(
            np.ascontiguousarray(model_P, dtype=float),
            np.ascontiguousarray(qe, dtype=float),
            tau,
            distribution_work(tau.shape[1], np.shape(qe)[1]),
            out,
        )
    return out


def metrics(r: RunResult, model_P=None, after: float = 0.0) -> dict:
    """The run's figures of merit over ``t >= after`` [s], with its verdicts
    (``"verdicts"``, ``"verdict"``, ``"ok"``: :mod:`.verdicts`).

    Lists are per joint. ``control_energy = int tau^T tau dt`` [N^2 m^2 s] (rectangle
    rule on the held torques). ``rms_internal_torque_Nm``: RMS over the samples of
    ``|N tau|``, the torques' part in the null space of ``S^T`` of the nominal model at
    the estimate ``qe_hat`` (``model_P``, or the run's own ``r.model_P``; 0 for n = m;
    None without a model).
    """
    sel = r.t >= after - 1e-12
    if not np.any(sel):
        ended = float(r.t[-1]) if len(r.t) else 0.0
        return {
            "stable": bool(r.stable),
            "failure": r.failure,
            "duration_s": ended,
            "window_start_s": float(after),
            "note": f"no samples at t >= {after} s (the run ended before)",
            **dict.fromkeys(METRIC_KEYS),
            # a run that diverged before the window says so, not only that it is empty
            "verdict": "no samples" if r.stable else f"diverged at {ended:.3g} s",
            "ok": False,
        }
    k0 = int(np.argmax(sel))  # t increases: the window is the slice from k0
    e = r.e_a[k0:]  # once: each property evaluation wraps the whole series again
    eps = coordination_errors(e)  # r.eps_a over the window, from the same e_a
    e_task = r.e_task[k0:]
    et = np.linalg.norm(e_task[:, :2], axis=1)  # the position error [m] (m = 2 or 3)
    tau = r.tau[k0:]
    n = e.shape[1]
    # one pass for the per-joint columns of e, eps and tau (the same column sums)
    x = np.concatenate([e, eps, tau], axis=1)
    rms = _rms(x).tolist()
    peak = np.max(np.abs(x), axis=0).tolist()
    m = {
        "stable": bool(r.stable),
        "failure": r.failure,
        "duration_s": float(r.t[-1]) if len(r.t) else 0.0,
        "window_start_s": float(after),
        "rms_tracking_error_rad": rms[:n],
        "max_tracking_error_rad": peak[:n],
        "rms_coordination_error_rad": rms[n : 2 * n],
        "max_coordination_error_rad": peak[n : 2 * n],
        "rms_task_error_m": float(_rms(et)),
        "max_task_error_m": float(np.max(et)),
        "rms_torque_Nm": rms[2 * n :],
        "peak_torque_Nm": peak[2 * n :],
        "control_energy": float(np.sum(tau * tau) * r.sample_time),
        "rms_encoder_inconsistency_rad": float(_rms(np.linalg.norm(r.inconsistency[k0:], axis=1))),
        "max_closure_residual_m": float(np.max(r.closure_residual[k0:])),
    }
    if e_task.shape[1] == 3:  # a platform: the orientation error apart [rad]
        m["rms_orientation_error_rad"] = float(_rms(e_task[:, 2]))
        m["max_orientation_error_rad"] = float(np.max(np.abs(e_task[:, 2])))
    # the internal torque needs the point machine's S (a platform's is not wired yet)
    P = model_P if model_P is not None else r.model_P
    point = e_task.shape[1] == 2
    it = internal_torque(P, r.qe_hat[k0:], tau) if P is not None and point else np.zeros(0)
    it = it[np.isfinite(it)]  # samples where S is defined
    m["rms_internal_torque_Nm"] = float(_rms(it)) if len(it) else None
    if not r.stable:
        m["note"] = "unstable run: metrics cover the partial data before it diverged"
    _add_verdicts(m, r, tau, et)
    return m


def _add_verdicts(m: dict, r: RunResult, tau, et) -> None:
    """``verdicts`` (:func:`.verdicts.verdicts` of the window's torques ``tau`` and task
    error norms ``et``), ``verdict`` (its one-line summary) and ``ok`` into the metrics
    dict ``m``."""
    from .verdicts import summary, window_verdicts

    v = window_verdicts(r, tau, et)
    m["verdicts"] = v
    m["verdict"] = summary(v)
    m["ok"] = v["ok"]
