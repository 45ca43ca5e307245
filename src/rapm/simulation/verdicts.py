"""Run verdicts: what a run did, in words a reader can trust.

:func:`verdicts` turns one :class:`~.result.RunResult` (over ``t >= after``) into

* ``tracking``: RMS and max true task error [m]; **poor_tracking** if the RMS exceeds
  ``tracking_tolerance``;
* **saturated**: the fraction of samples with some actuator at its torque limit, bad
  above ``saturated_fraction``;
* **chattering**: the high-frequency torque RMS (the torque's content above
  ``chatter_hz``, per actuator, the largest) and the rate of large torque reversals
  (sign changes between two samples both of magnitude >= ``reversal_level``); bad if
  either exceeds its threshold;
* **diverged**: the run failed (non-finite torque, task error above the limit, the plant
  left its workspace) — not a safe stop;
* ``fault_injected_at_s``, ``fault_detected_at_s``, ``reconfigured_at_s``,
  ``detection_delay_s``: from the scenario's fault records and the fault-tolerant
  controller's events (:mod:`rapm.faults`), None when absent;
* **stopped_safely**: the controller stopped the machine on purpose (the reason).
* **infeasible_torque**: on ``infeasible_torque_samples`` samples the law's task force
  had no distribution within the torque limits (a ``distribution = "limits"`` or
  ``"flank"`` run, :mod:`rapm.control.distribution`: the largest feasible fraction of it
  was applied instead, not a clipped one); ``flank_lost_samples`` counts the samples on
  which a ``"flank"`` distribution could not keep every motor on its flank.

``ok`` holds only if none of the bad verdicts (bold) holds. The default thresholds are
measured, not chosen by hand (docs/faults.md, "Verdict thresholds"): on the realistic
plant over 20 seeds the four shipped laws on shang2009's paper circle (160 runs, all
fine) reach at most 1.19 N m of high-frequency torque, 5.7 large reversals per second,
no sample at the limit and 0.84 mm RMS task error; the thresholds are about twice (2.5
N m, 2 mm) to three times (20 /s) those maxima, and 1 % of samples at the limit. The
chattering fourchain runs of docs/faults.md sit at 3.9-22 N m and 50-77 reversals/s.
The N m thresholds are for machines of this torque scale: pass your own for others.
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import ParameterError

#: Bad verdicts, in the order the summary names them.
BAD = (
    "diverged",
    "stopped_safely",
    "infeasible_torque",
    "saturated",
    "chattering",
    "poor_tracking",
)


@dataclass(frozen=True)
class VerdictThresholds:
    """Thresholds of :func:`verdicts` (see the module for how they were measured)."""

    tracking_tolerance: float = 2.0e-3  # [m] RMS task error
    saturated_fraction: float = 0.01  # of samples with some actuator at its limit
    chatter_hz: float = 50.0  # [Hz] lower edge of the "high-frequency" band
    chatter_rms: float = 2.5  # [N m] torque RMS above chatter_hz
    reversal_level: float = 1.0  # [N m]
    reversal_rate: float = 20.0  # [1/s] large torque reversals per second

    def __post_init__(self):
        for k, v in asdict(self).items():
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ParameterError(f"verdicts.{k}", v, "must be a finite number > 0")


DEFAULT_THRESHOLDS = VerdictThresholds()


def _find(d, key, kind=object):
    """The first value of ``key`` of type ``kind`` in nested dicts ``d`` (depth first),
    or None."""
    if isinstance(d, dict):
        if key in d and isinstance(d[key], kind):
            return d[key]
        for v in d.values():
            out = _find(v, key, kind)
            if out is not None:
                return out
    return None


def torque_limit(r) -> np.ndarray | None:
    """The actuators' torque limits [N m] recorded with the run (the scenario's), or None."""
    sc = _find(r.settings, "scenario", dict)
    lim = sc.get("torque_limit") if isinstance(sc, dict) else None
    if lim is None:
        lim = _find(_find(r.settings, "fault_tolerance", dict) or {}, "torque_limit")
    return None if lim is None else np.broadcast_to(float(lim), (r.tau.shape[1],))


def saturation_fraction(tau, limit=None) -> float:
    """Fraction of samples with some actuator at its limit. Without a known limit, a
    joint counts as limited where it sits exactly at its own peak magnitude, if it does
    so on >= 3 samples (a clipped signal repeats its bound exactly; a smooth one does
    not)."""
    if len(tau) == 0:
        return 0.0
    a = np.abs(tau)
    if limit is not None:
        at = a >= np.asarray(limit) * (1 - 1e-9)
    else:
        peak = a.max(axis=0)
        at = (a == peak) & (np.sum(a == peak, axis=0) >= 3) & (peak > 0)
    return float(np.mean(np.any(at, axis=1)))


def chatter(tau, sample_time, th: VerdictThresholds = DEFAULT_THRESHOLDS):
    """``(hf_rms [N m], reversals [1/s])``: the largest per-actuator torque RMS above
    ``th.chatter_hz`` and the largest rate of sign changes between two samples both of
    magnitude >= ``th.reversal_level``."""
    if len(tau) < 4:
        return 0.0, 0.0
    x = tau - tau.mean(axis=0)
    # along contiguous rows: the same transform, 1.6x faster than along axis 0
    F = np.fft.rfft(np.ascontiguousarray(x.T), axis=1)
    f = np.fft.rfftfreq(len(x), sample_time)
    power = np.abs(F[:, f > th.chatter_hz]) ** 2
    hf = np.sqrt(2 * power.sum(axis=1)) / len(x)  # Parseval, one-sided
    big = (np.abs(tau[1:]) >= th.reversal_level) & (np.abs(tau[:-1]) >= th.reversal_level)
    flips = big & (np.sign(tau[1:]) != np.sign(tau[:-1]))
    rate = flips.sum(axis=0) / (len(tau) * sample_time)
    return float(hf.max()), float(rate.max())


def distribution_counts(r, window: int) -> tuple[int, int]:
    """``(infeasible, flank lost)``: the samples of the last ``window`` of run ``r`` whose
    ``distribution_status`` signal (:mod:`rapm.control.distribution`) is 1 and 2; zeros
    for a run without one."""
    st = (getattr(r, "signals", None) or {}).get("distribution_status")
    if st is None or window <= 0:
        return 0, 0
    st = np.asarray(st, dtype=float).reshape(len(st), -1)[-window:, 0]
    return int(np.sum(st == 1)), int(np.sum(st == 2))


def verdicts(r, after: float = 0.0, th: VerdictThresholds = DEFAULT_THRESHOLDS) -> dict:
    """The verdicts of run ``r`` over ``t >= after`` [s] (see the module)."""
    sel = r.t >= after - 1e-12
    et = np.linalg.norm(r.e_task[sel][:, :2], axis=1) if np.any(sel) else np.zeros(0)
    return window_verdicts(r, r.tau[sel], et, th)


@functools.lru_cache(maxsize=32)
def _thresholds_items(th: VerdictThresholds) -> tuple:
    return tuple(asdict(th).items())


def window_verdicts(r, tau, et, th: VerdictThresholds = DEFAULT_THRESHOLDS) -> dict:
    """:func:`verdicts` of run ``r`` from its window's torques ``tau`` (k, n) [N m] and
    true task error norms ``et`` (k,) [m] (what :func:`~.result.metrics` has computed
    already)."""
    rms = float(np.sqrt(np.mean(et**2))) if len(et) else float("nan")
    sat = saturation_fraction(tau, torque_limit(r))
    hf, rev = chatter(tau, r.sample_time, th)
    stopped = r.failure.startswith("stopped safely")
    ft = _find(r.settings, "fault_tolerance", dict) or {}
    events = ft.get("events", [])
    faults = _find(_find(r.settings, "scenario", dict) or {}, "faults", list) or []
    t_inj = min((f["start"] for f in faults), default=None)
    det = [e["t"] for e in events if e["event"] == "detected"]
    rec = [e["t"] for e in events if e["event"] == "reconfigured"]
    t_det = min(det) if det else None
    infeasible, flank_lost = distribution_counts(r, len(tau))
    v = {
        "tracking": {
            "rms_task_error_m": rms,
            "max_task_error_m": float(et.max()) if len(et) else None,
        },
        "poor_tracking": bool(rms > th.tracking_tolerance) if np.isfinite(rms) else True,
        "saturated_fraction": sat,
        "saturated": bool(sat > th.saturated_fraction),
        "chatter_hf_rms_Nm": hf,
        "chatter_reversals_per_s": rev,
        "chattering": bool(hf > th.chatter_rms or rev > th.reversal_rate),
        "diverged": bool(not r.stable and not stopped),
        "stopped_safely": stopped,
        "stop_reason": r.failure[len("stopped safely: ") :] if stopped else None,
        "infeasible_torque": infeasible > 0,
        "infeasible_torque_samples": infeasible,
        "flank_lost_samples": flank_lost,
        "fault_injected_at_s": t_inj,
        "fault_detected_at_s": t_det,
        "detection_delay_s": (t_det - t_inj) if (t_det is not None and t_inj is not None) else None,
        "reconfigured_at_s": min(rec) if rec else None,
        "events": events,
        "thresholds": dict(_thresholds_items(th)),
    }
    v["bad"] = [b for b in BAD if v[b]]
    v["ok"] = not v["bad"]
    return v


def summary(v: dict) -> str:
    """One line: ``"ok"`` or the bad verdicts, with the fault times (for titles, tables)."""
    words = ["ok"] if v["ok"] else [b.replace("_", " ") for b in v["bad"]]
    if v["saturated"]:
        words[words.index("saturated")] = f"saturated {100 * v['saturated_fraction']:.0f} %"
    if v.get("infeasible_torque"):
        words[words.index("infeasible torque")] = (
            f"infeasible torque on {v['infeasible_torque_samples']} samples"
        )
    if v["fault_detected_at_s"] is not None:
        words.append(f"fault detected {v['fault_detected_at_s']:.3f} s")
    if v["reconfigured_at_s"] is not None:
        words.append(f"reconfigured {v['reconfigured_at_s']:.3f} s")
    return ", ".join(words)
