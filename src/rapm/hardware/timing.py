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


def timing_report(
    timing: dict, sample_time: float, miss_budget: float, max_link_latency: float = 1.0
) -> dict:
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
        "slips": int(np.sum(np.nan_to_num(timing.get("slip", np.zeros(n))) != 0)),
        "max_link_latency_us": max_link_latency * sample_time * 1e6,
        # samples that used a new reading reporting a command later than the bound
        "late_link_samples": int(
            np.sum(
                (np.nan_to_num(timing["robot_latency"]) > max_link_latency * sample_time * 1e9)
                & (np.nan_to_num(timing.get("behind", np.zeros(n))) <= 0)
            )
        ),
        "reading_age_us": _stats_us(timing["age"]) if "age" in timing else {"count": 0},
        "wake_us": _stats_us(timing["wake"]),
        "latency_us": _stats_us(lat),
        "arrival_us": _stats_us(timing["arrival"]),
        "robot_latency_us": _stats_us(timing["robot_latency"]),
    }


def timing_verdict(report: dict, bounds) -> dict:
    """Whether a run's timing stayed within ``bounds`` (a
    :class:`~rapm.hardware.runner.TimingBounds`): ``{"within_bounds": bool,
    "exceeded": [one line per bound exceeded]}``."""
    n = max(report["samples"], 1)
    out = []
    checks = (
        ("missed deadlines", report["missed_deadlines"], bounds.missed_fraction),
        ("stale samples", report["stale_samples"], bounds.stale_fraction),
        ("late link (robot-measured latency over the bound)", report["late_link_samples"],
         bounds.late_link_fraction),
    )  # fmt: skip
    for what, count, frac in checks:
        if count / n > frac:
            out.append(f"{what} {count} of {n} ({100 * count / n:.3g} % > {100 * frac:g} %)")
    if report["slips"] > bounds.slips:
        out.append(f"phase slips {report['slips']} (> {bounds.slips})")
    return {"within_bounds": not out, "exceeded": out}
