"""The timing report of a hardware run: latency, jitter, missed deadlines."""

from __future__ import annotations

import numpy as np

PERCENTILES = (50, 90, 99, 99.9)


def _stats_us(x_ns) -> dict:
    x = np.asarray(x_ns, dtype=float)
    x = x[np.isfinite(x)] / 1e3
    if not x.size:
        return {"count": 0}
    out = {"count": int(x.size), "min": float(x.min()), "max": float(x.max())}
    out.update({f"p{p:g}": float(np.percentile(x, p)) for p in PERCENTILES})
    out["mean"] = float(x.mean())
    return out


def timing_report(timing: dict, sample_time: float, miss_budget: float) -> dict:
    """Per-sample timing arrays [ns] of :class:`~rapm.hardware.runner.HardwareRun`
    -> a JSON-ready summary, every duration in microseconds relative to the sample's
    deadline: ``wake`` (scheduling jitter), ``latency`` (deadline to command sent),
    ``arrival`` (reading arrival, negative when before the deadline), ``robot_latency``
    (what the robot measured from its tick to the command's arrival)."""
    n = len(timing["latency"])
    missed = np.nan_to_num(timing["missed"]).astype(bool)
    fresh = np.nan_to_num(timing["fresh"]).astype(bool)
    # longest run of consecutive misses
    run = best = 0
    for m in missed:
        run = run + 1 if m else 0
        best = max(best, run)
    lat = timing["latency"]
    return {
        "samples": n,
        "sample_time_s": sample_time,
        "miss_budget_us": miss_budget * sample_time * 1e6,
        "missed_deadlines": int(missed.sum()),
        "missed_fraction": float(missed.sum() / n) if n else 0.0,
        "longest_miss_streak": best,
        "stale_samples": int(n - fresh.sum()),
        "extrapolated_samples": int(np.sum(np.nan_to_num(timing.get("behind", np.zeros(n))) > 0)),
        "overran_period": int(np.sum(np.asarray(lat) > sample_time * 1e9)),
        "wake_us": _stats_us(timing["wake"]),
        "latency_us": _stats_us(lat),
        "arrival_us": _stats_us(timing["arrival"]),
        "robot_latency_us": _stats_us(timing["robot_latency"]),
    }
