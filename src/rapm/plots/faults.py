"""Figures of the fault study: one per case, and the controllability map."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from .style import finish_figure


def _marks(ax, case, fault_time):
    ax.axvline(fault_time, color="k", ls=":", lw=1, label="fault")
    for e in case.tolerant.events:
        st = {"detected": ("tab:orange", "--"), "reconfigured": ("tab:green", "-.")}
        c, ls = st.get(e["event"], ("k", "-"))
        ax.axvline(e["t"], color=c, ls=ls, lw=1, label=f"{e['event']} ({e['what']} {e['chain']})")
    if case.result.failure.startswith("stopped safely"):
        ax.axvline(case.result.t[-1], color="tab:red", lw=1.5, label="stopped safely")


def fig_case(case, title: str, fault_time: float, thresholds, path) -> None:
    """Task error, torques and the detection statistics (over their thresholds) of one
    case; the fault, detection, reconfiguration and stop instants marked."""
    r = case.result
    L = np.array(case.tolerant.log)
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    ax[0].plot(r.t, 1e3 * np.linalg.norm(r.e_task, axis=1), color="tab:blue")
    ax[0].set_ylabel("|qe_d − qe| (mm), true")
    _marks(ax[0], case, fault_time)
    ax[0].legend(fontsize=7, loc="upper left")
    for i in range(r.tau.shape[1]):
        ax[1].plot(r.t, r.tau[:, i], lw=1, label=f"τ{i + 1}")
    ax[1].set_ylabel("commanded τ (N·m)")
    ax[1].legend(fontsize=7, ncol=r.tau.shape[1], loc="upper left")
    _marks(ax[1], case, fault_time)
    if len(L):
        ax[2].semilogy(L[:, 0], L[:, 1] / thresholds.encoder + 1e-6, lw=1, label="encoder / thr")
        ax[2].semilogy(
            L[:, 0], L[:, 2] / thresholds.encoder_rate + 1e-6, lw=1, label="encoder rate / thr"
        )
        ax[2].semilogy(L[:, 0], L[:, 3] / thresholds.momentum + 1e-6, lw=1, label="momentum / thr")
    ax[2].axhline(1.0, color="k", lw=0.8)
    ax[2].axvline(thresholds.arm_time, color="grey", ls=":", lw=1)
    ax[2].set_ylabel("statistic / threshold")
    ax[2].set_xlabel("time (s)")
    ax[2].set_ylim(1e-3, 1e3)
    ax[2].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"{title}\nverdict: {case.metrics['verdict']}", fontsize=9)
    fig.tight_layout()
    finish_figure(fig)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_map(cmap: dict, trajectory_points, max_condition: float, title: str, path) -> None:
    """``log10 cond(S_H)`` with each actuator lost (and the full machine's), the path
    overlaid and the ``max_condition`` contour (beyond it: stop safely)."""
    lost = cmap["lost"]
    n = len(lost)
    fig, axes = plt.subplots(1, n + 1, figsize=(3.6 * (n + 1), 3.6), sharey=True)
    x, y = cmap["x"], cmap["y"]
    panels = [("full machine", cmap["full"])] + [
        (f"actuator {i + 1} lost", lost[i]) for i in range(n)
    ]
    im = None
    for ax, (name, c) in zip(axes, panels, strict=True):
        im = ax.pcolormesh(x, y, np.log10(c), vmin=0, vmax=2, cmap="viridis", shading="auto")
        if np.any(np.isfinite(c)):
            ax.contour(x, y, c, levels=[max_condition], colors="r", linewidths=1)
        ax.plot(trajectory_points[:, 0], trajectory_points[:, 1], "w-", lw=1.5)
        ax.set_title(name, fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")
    fig.colorbar(im, ax=axes, label="log10 cond(S_H)", shrink=0.8)
    fig.suptitle(
        f"{title}\nred: cond = {max_condition:g} (beyond it the controller stops safely); "
        "white: the path; blank: out of reach or singular",
        fontsize=9,
    )
    finish_figure(fig)
    fig.savefig(path, dpi=110)
    plt.close(fig)
