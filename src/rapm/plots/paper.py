"""Figures in the style of the paper's Figs. 3-5, drawn from run results only.

Every controller keeps its colour and label of :mod:`.style`; legends sit below the
axes, outside the data; long titles wrap. Paths are ``str`` or ``Path``.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from .save import DEFAULT_DPI, save_figure
from .style import legend_below, line_kwargs, wrap_title


def _style(name, r):
    stopped = float(r.t[-1]) if not r.stable and len(r.t) else None
    return line_kwargs(
        name, r.stable, stopped, getattr(r, "color", "") or None, getattr(r, "label", "") or None
    )


def _limits(runs, key, scale, cols=slice(None)):
    vals = [
        np.max(np.abs(getattr(r, key)[:, cols])) for r in runs.values() if r.stable and len(r.t)
    ]
    if not vals:
        return None
    lim = 1.15 * max(vals) * scale
    return (-lim, lim) if lim > 0 and np.isfinite(lim) else None


def fig_paths(runs, title: str, path, formats=None, dpi=DEFAULT_DPI) -> list[str]:
    """Fig. 3: desired and actual end-effector paths, and the path deviation (on a
    platform: its frame's origin [px, py] and the position error only; the angle is
    :func:`fig_orientation`'s)."""
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.8), layout="constrained")
    first = next(iter(runs.values()))
    ax.plot(first.qe_d[:, 0], first.qe_d[:, 1], "k:", lw=2, label="desired")
    for name, r in runs.items():
        st = _style(name, r)
        ax.plot(r.qe[:, 0], r.qe[:, 1], lw=1, **st)
        ax2.plot(r.t, 1e3 * np.linalg.norm(r.e_task[:, :2], axis=1), lw=1, **st)
    ax.set_aspect("equal")
    ax.set_xlabel("X-axis (m)")
    ax.set_ylabel("Y-axis (m)")
    ax.set_title("End-effector path")
    ax2.set_xlabel("time (s)")
    ax2.set_ylabel("|qe_d − qe| (mm), true position")
    ax2.set_title("Task-space error")
    lim = _limits(runs, "e_task", 1e3, slice(0, 2))
    if lim:
        ax2.set_ylim(0, lim[1] * 1.5)
    legend_below(fig, [ax, ax2])
    fig.suptitle(wrap_title(title, 11), fontsize=9)
    return save_figure(fig, path, formats, dpi)


def fig_panels(
    runs,
    key: str,
    ylabel: str,
    caption: str,
    title: str,
    path,
    formats=None,
    dpi=DEFAULT_DPI,
    scale: float = 1e3,
) -> list[str]:
    """Figs. 4 and 5 (and the torques): one panel per joint, one curve per controller,
    the series ``key`` times ``scale`` (1e3: in 1e-3 rad)."""
    first = next(iter(runs.values()))
    n = getattr(first, key).shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(7, 2.3 * n + 0.8), sharex=True, layout="constrained")
    axes = np.atleast_1d(axes)
    lim = _limits(runs, key, scale)
    for i, ax in enumerate(axes):
        for name, r in runs.items():
            ax.plot(r.t, scale * getattr(r, key)[:, i], lw=1, **_style(name, r))
        if lim:
            ax.set_ylim(*lim)
        ax.set_ylabel(ylabel.format(i=i + 1, j=(i + 1) % n + 1))
        ax.grid(alpha=0.3)
        ax.set_title(caption.format(i=i + 1, j=(i + 1) % n + 1), fontsize=8)
    axes[-1].set_xlabel("time (s)")
    legend_below(fig, axes[:1])
    fig.suptitle(wrap_title(title, 7), fontsize=9)
    return save_figure(fig, path, formats, dpi)


def fig_orientation(runs, title: str, path, formats=None, dpi=DEFAULT_DPI) -> list[str]:
    """Fig. 7 (a platform's runs, pose ``[px, py, phi]``): the desired and actual angle
    ``phi(t)`` [rad] and the orientation error ``phi_d - phi`` [10⁻³ rad] (wrapped)."""
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(7, 5.6), sharex=True, layout="constrained")
    first = next(iter(runs.values()))
    ax.plot(first.t, first.qe_d[:, 2], "k:", lw=2, label="desired")
    for name, r in runs.items():
        st = _style(name, r)
        ax.plot(r.t, r.qe[:, 2], lw=1, **st)
        ax2.plot(r.t, 1e3 * r.e_task[:, 2], lw=1, **st)
    ax.set_ylabel("φ (rad)")
    ax.set_title("Platform angle", fontsize=8)
    ax2.set_ylabel("φ_d − φ (10⁻³ rad), true")
    ax2.set_title("Orientation error", fontsize=8)
    ax2.set_xlabel("time (s)")
    for a in (ax, ax2):
        a.grid(alpha=0.3)
    lim = _limits(runs, "e_task", 1e3, slice(2, 3))
    if lim:
        ax2.set_ylim(*lim)
    legend_below(fig, [ax])
    fig.suptitle(wrap_title(title, 7), fontsize=9)
    return save_figure(fig, path, formats, dpi)


def paper_figures(runs, out, title: str, formats=("png",), dpi=DEFAULT_DPI) -> list[str]:
    """Write fig3, fig4, fig5 and the torques (fig6: the input the paper's fairness rule
    bounds; 50 N m of chattering shows here and nowhere else) in each of ``formats``
    into the folder ``out`` (str or Path); for a platform's runs (task ``[px, py, phi]``)
    fig3 shows the position only and fig7 the angle (:func:`fig_orientation`); returns
    the file names."""
    out = Path(out)
    names = fig_paths(runs, title, out / "fig3", formats, dpi)
    names += fig_panels(
        runs, "e_a", "e_a{i} (10⁻³ rad)", "joint {i} tracking error", title, out / "fig4",
        formats, dpi,
    )  # fmt: skip
    names += fig_panels(
        runs,
        "eps_a",
        "ε_a{i} (10⁻³ rad)",
        "coordination error e_a{i} − e_a{j}",
        title,
        out / "fig5",
        formats,
        dpi,
    )
    names += fig_panels(
        runs, "tau", "τ{i} (N·m)", "actuator {i} torque", title, out / "fig6", formats, dpi,
        scale=1.0,
    )  # fmt: skip
    if next(iter(runs.values())).qe.shape[1] == 3:
        names += fig_orientation(runs, title, out / "fig7", formats, dpi)
    return names
