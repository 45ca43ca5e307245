"""The timing figure of a hardware run: latency histogram and trace."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def timing_figure(timing: dict, report: dict, path: Path, title: str = "") -> None:
    """Histogram of the per-sample latency and wake-up jitter, robot-measured command
    latency, and the latency over time with the miss budget; saved to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    Ts_us = report["sample_time_s"] * 1e6
    budget = report["miss_budget_us"]
    lat = np.asarray(timing["latency"], float) / 1e3
    wake = np.asarray(timing["wake"], float) / 1e3
    rob = np.asarray(timing["robot_latency"], float) / 1e3
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    top = max(np.nanmax(lat) if np.isfinite(lat).any() else 0, budget) * 1.05
    bins = np.linspace(0, top, 80)
    for x, lab in ((lat, "deadline -> command sent"), (wake, "deadline -> wake-up"),
                   (rob, "robot tick -> command arrived (robot clock)")):  # fmt: skip
        x = x[np.isfinite(x)]
        if x.size:
            a.hist(np.clip(x, 0, top), bins=bins, histtype="step", label=lab)
    a.axvline(budget, color="r", ls="--", label=f"miss budget {budget:.0f} us")
    a.set_yscale("log")
    a.set_xlabel("latency [us]")
    a.set_ylabel("samples")
    a.legend(fontsize=8)
    L = report["latency_us"]
    a.set_title(
        f"p50 {L.get('p50', np.nan):.0f} / p99 {L.get('p99', np.nan):.0f} / "
        f"max {L.get('max', np.nan):.0f} us; missed {report['missed_deadlines']} of "
        f"{report['samples']}",
        fontsize=9,
    )
    t = np.arange(len(lat)) * report["sample_time_s"]
    b.plot(t, lat, lw=0.5, label="deadline -> command sent")
    b.axhline(budget, color="r", ls="--", lw=0.8)
    b.axhline(Ts_us, color="k", ls=":", lw=0.8, label="T_s")
    b.set_xlabel("t [s]")
    b.set_ylabel("latency [us]")
    b.legend(fontsize=8)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
