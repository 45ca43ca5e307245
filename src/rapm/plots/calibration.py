"""Figures of a kinematic calibration (reads only results; no numerics)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from .style import finish_figure


def fig_inconsistency(t, before, after, path, title: str = "") -> None:
    """The encoder inconsistency ``|qa - IK(FK(qa))|`` along the log, nominal against
    calibrated model (log scale)."""
    fig, ax = plt.subplots(figsize=(10, 3.6))
    ax.semilogy(t, np.maximum(before, 1e-12), color="tab:red", lw=0.8, label="nominal model")
    ax.semilogy(t, np.maximum(after, 1e-12), color="tab:blue", lw=0.8, label="calibrated model")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|inconsistency| [rad]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="upper right")
    ax.set_title(title or "encoder inconsistency along the log")
    fig.tight_layout()
    finish_figure(fig)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def fig_parameter_errors(names, before, after, stderr, path, title: str = "") -> None:
    """Per parameter: the nominal model's error and the calibrated one's against the
    truth, with the calibrated one's 2-sigma bars (lengths in um, offsets in urad)."""
    k = np.arange(len(names))
    scale = 1e6
    fig, ax = plt.subplots(figsize=(max(8, 0.45 * len(names)), 4))
    ax.bar(k - 0.2, np.asarray(before) * scale, 0.4, color="tab:red", label="nominal - truth")
    ax.bar(k + 0.2, np.asarray(after) * scale, 0.4, color="tab:blue", label="calibrated - truth")
    ax.errorbar(
        k + 0.2,
        np.asarray(after) * scale,
        yerr=2 * np.asarray(stderr) * scale,
        fmt="none",
        ecolor="k",
        capsize=2,
        label="±2 stderr",
    )
    ax.set_xticks(k)
    ax.set_xticklabels(names, rotation=70, fontsize=7)
    ax.set_ylabel("error [µm or µrad]")
    ax.axhline(0, color="k", lw=0.5)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or "parameter errors against the truth")
    fig.tight_layout()
    finish_figure(fig)
    fig.savefig(path, dpi=120)
    plt.close(fig)
