"""Figures in the style of the paper's Figs. 3-5, drawn from run results only."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

STYLES = {
    "apd": dict(color="tab:blue", ls="--", label="APD"),
    "coordination_transpose": dict(color="tab:red", ls="-", label="Coordination (Sᵀ, eq. 8)"),
    "coordination_pinv": dict(color="tab:green", ls="-", label="Coordination (S⁺)"),
    "coordination_pinv_fair": dict(
        color="tab:purple", ls="-.", label="Coordination (S⁺), torque ≤ APD's"
    ),
}


def _style(name, r):
    st = dict(STYLES.get(name, dict(label=name)))
    if not r.stable:
        st["label"] = f"{st['label']} — unstable, stopped at {r.t[-1]:.3f} s"
        st["alpha"] = 0.6
    return st


def _limits(runs, key, scale):
    vals = [np.max(np.abs(getattr(r, key))) for r in runs.values() if r.stable and len(r.t)]
    if not vals:
        return None
    lim = 1.15 * max(vals) * scale
    return (-lim, lim)


def fig_paths(runs, title: str, path) -> None:
    """Fig. 3: desired and actual end-effector paths, and the path deviation."""
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.6))
    first = next(iter(runs.values()))
    ax.plot(first.qe_d[:, 0], first.qe_d[:, 1], "k:", lw=2, label="desired")
    for name, r in runs.items():
        st = _style(name, r)
        ax.plot(
            r.qe[:, 0],
            r.qe[:, 1],
            color=st.get("color"),
            ls=st["ls"] if "ls" in st else "-",
            lw=1,
            label=st["label"],
        )
        ax2.plot(
            r.t,
            1e3 * np.linalg.norm(r.e_task, axis=1),
            color=st.get("color"),
            ls=st.get("ls", "-"),
            lw=1,
            label=st["label"],
        )
    ax.set_aspect("equal")
    ax.set_xlabel("X-axis (m)")
    ax.set_ylabel("Y-axis (m)")
    ax.set_title("End-effector path")
    ax.legend(fontsize=7, loc="lower left")
    ax2.set_xlabel("time (s)")
    ax2.set_ylabel("|qe_d − qe| (mm), true position")
    ax2.set_title("Task-space error")
    lim = _limits(runs, "e_task", 1e3)
    if lim:
        ax2.set_ylim(0, lim[1] * 1.5)
    ax2.legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def fig_panels(runs, key: str, ylabel: str, caption: str, title: str, path) -> None:
    """Figs. 4 and 5: one panel per joint, one curve per controller, in 1e-3 rad."""
    first = next(iter(runs.values()))
    n = getattr(first, key).shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(7, 2.3 * n), sharex=True)
    lim = _limits(runs, key, 1e3)
    for i, ax in enumerate(np.atleast_1d(axes)):
        for name, r in runs.items():
            st = _style(name, r)
            ax.plot(
                r.t,
                1e3 * getattr(r, key)[:, i],
                color=st.get("color"),
                ls=st.get("ls", "-"),
                lw=1,
                alpha=st.get("alpha", 1.0),
                label=st["label"],
            )
        if lim:
            ax.set_ylim(*lim)
        ax.set_ylabel(ylabel.format(i=i + 1, j=(i + 1) % n + 1))
        ax.grid(alpha=0.3)
        ax.set_title(caption.format(i=i + 1, j=(i + 1) % n + 1), fontsize=8)
    np.atleast_1d(axes)[0].legend(fontsize=7, loc="upper right")
    np.atleast_1d(axes)[-1].set_xlabel("time (s)")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def paper_figures(runs, out, title: str) -> list[str]:
    """Write fig3.png, fig4.png, fig5.png into ``out``; returns the file names."""
    fig_paths(runs, title, out / "fig3.png")
    fig_panels(
        runs, "e_a", "e_a{i} (10⁻³ rad)", "joint {i} tracking error", title, out / "fig4.png"
    )
    fig_panels(
        runs,
        "eps_a",
        "ε_a{i} (10⁻³ rad)",
        "coordination error e_a{i} − e_a{j}",
        title,
        out / "fig5.png",
    )
    return ["fig3.png", "fig4.png", "fig5.png"]
