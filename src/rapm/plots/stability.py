"""The stability map as a figure: one panel per map, cells coloured by the RMS tracking
error (log scale), unstable cells marked."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import LogNorm

from .save import DEFAULT_DPI, save_figure
from .style import spread_note, wrap_title


def stability_figure(sm, path, title: str = "", formats=None, dpi=DEFAULT_DPI) -> list[str]:
    """Save the figure as ``path`` (str or Path) in each of ``formats``; the names."""
    w = 5.2 * len(sm.maps)
    fig, axes = plt.subplots(1, len(sm.maps), figsize=(w, 4.4), squeeze=False, layout="constrained")
    vals = np.concatenate([sm.rms_error[m][sm.stable[m]] for m in sm.maps])
    norm = LogNorm(vmin=max(np.min(vals), 1e-7), vmax=np.max(vals)) if vals.size else None
    for ax, mp in zip(axes[0], sm.maps, strict=True):
        data = np.where(sm.stable[mp], sm.rms_error[mp], np.nan)
        im = ax.imshow(data, origin="lower", aspect="auto", cmap="viridis", norm=norm)
        for i in range(len(sm.R)):
            for j in range(len(sm.Ts)):
                if not sm.stable[mp][i, j]:
                    ax.text(j, i, "✕", ha="center", va="center", color="red", fontsize=12)
                else:
                    ax.text(
                        j,
                        i,
                        f"{1e6 * sm.rms_error[mp][i, j]:.1f}",
                        ha="center",
                        va="center",
                        color="white",
                        fontsize=7,
                    )
        ax.set_xticks(range(len(sm.Ts)), [f"{t * 1e3:g}" for t in sm.Ts])
        ax.set_yticks(range(len(sm.R)), [f"{r:g}" for r in sm.R])
        ax.set_xlabel("sample time T_s (ms)")
        ax.set_ylabel("coupling gain R")
        ax.set_title(
            f"ε_e = {'Sᵀ' if mp == 'transpose' else 'S⁺'} ε_a: RMS e_a in µrad, ✕ = unstable",
            fontsize=9,
        )
        if vals.size:
            fig.colorbar(im, ax=ax, label=f"RMS e_a after transient (rad)\n{spread_note(vals)}")
    fig.suptitle(wrap_title(title, w), fontsize=9)
    return save_figure(fig, path, formats, dpi)
