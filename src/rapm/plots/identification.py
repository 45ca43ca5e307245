"""Measured against predicted torques of an identification (reads only the result)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from .save import DEFAULT_DPI, save_figure
from .style import legend_below, wrap_title


def fig_torques(result, path, title: str = "", formats=None, dpi=DEFAULT_DPI) -> list[str]:
    """Per joint, the measured torque and the model's prediction (top rows), and the
    task-space balance ``S^T tau`` measured and predicted (bottom row).

    With redundancy the motion fixes only ``S^T tau``; the predicted joint torques keep
    the measured internal (null-space) part and replace the rest by the model's.
    """
    n = result.n
    t = result.t
    fig, axes = plt.subplots(
        n + 2, 1, figsize=(10, 1.9 * (n + 2) + 0.6), sharex=True, layout="constrained"
    )
    gap = np.flatnonzero(np.diff(t) > 1.5 * np.median(np.diff(t)))

    def _plot(ax, y, **kw):
        yy = np.array(y, dtype=float)
        tt = np.array(t, dtype=float)
        # break the line where samples were dropped (dead-band), instead of bridging
        yy = np.insert(yy, gap + 1, np.nan)
        tt = np.insert(tt, gap + 1, np.nan)
        ax.plot(tt, yy, **kw)

    for i in range(n):
        ax = axes[i]
        _plot(ax, result.tau[:, i], color="0.4", lw=1.0, label="measured")
        _plot(ax, result.tau_predicted[:, i], color="tab:red", lw=0.9, ls="--", label="predicted")
        ax.set_ylabel(f"τ{i + 1} [N m]")
    for j, lab in enumerate(("x", "y")):
        ax = axes[n + j]
        _plot(ax, result.measured[:, j], color="0.4", lw=1.0, label="measured")
        _plot(ax, result.predicted[:, j], color="tab:red", lw=0.9, ls="--", label="predicted")
        ax.set_ylabel(f"(Sᵀτ)_{lab} [N]")
    legend_below(fig, axes[:1], ncol=2)
    axes[-1].set_xlabel("t [s]")
    head = title or "identification: measured vs predicted torques"
    full = (
        f"{head}  (residual RMS {result.residual_rms:.3g} N m, "
        f"cond {result.condition_number_scaled:.3g})"
    )
    fig.suptitle(wrap_title(full, 10, 10), fontsize=10)
    return save_figure(fig, path, formats, dpi)
