"""Sweep figures from the per-run table (``runs.parquet``): a heatmap over two grid
parameters and the per-seed distributions of every cell.

Both read only the table (:func:`rapm.results.tables.load_results`): columns
``cell``, ``scenario``, ``stable``, ``controller.<parameter>`` for each grid
parameter, and the sweep's per-run scalars (``mean_rms_tracking_error_rad``...).
Aggregates are over the stable runs of a cell, as in ``sweep.csv``.
"""

from __future__ import annotations

import itertools
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from .save import DEFAULT_DPI, save_figure
from .style import spread_note, wrap_title

#: (column, label, scale) of the figures' metrics.
METRICS = (
    ("mean_rms_tracking_error_rad", "RMS e_a (10⁻³ rad)", 1e3),
    ("mean_rms_coordination_error_rad", "RMS ε_a (10⁻³ rad)", 1e3),
    ("rms_task_error_m", "RMS task error (mm)", 1e3),
    ("max_peak_torque_Nm", "peak τ (N·m)", 1.0),
)


def _label(v) -> str:
    return f"{v:g}" if isinstance(v, (float, np.floating)) else str(v)


def _values(df, col):
    seen = []
    for v in df[col]:
        if not any(_eq(v, s) for s in seen):
            seen.append(v)
    return seen


def _eq(a, b):
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def heatmap(df, parameters, path, title="", formats=None, dpi=DEFAULT_DPI) -> list[str]:
    """Per metric (rows) and scenario (columns), the mean over the stable runs of each
    (first parameter x second parameter) cell, with ``stable/runs`` written in it; a
    cell with no stable run is marked ✕. With one parameter the map has one row; more
    than two parameters make one panel column per scenario and value of the others."""
    if not parameters:
        raise ValueError("a heatmap needs at least one grid parameter")
    cols = [f"controller.{p}" for p in parameters]
    py, px = cols[0], cols[1] if len(cols) > 1 else None
    rest = cols[2:]
    groups = []
    for sc in _values(df, "scenario"):
        d = df[df["scenario"] == sc]
        for vals in itertools.product(*[_values(d, c) for c in rest]) if rest else [()]:
            sub = d
            for c, v in zip(rest, vals, strict=True):
                sub = sub[sub[c] == v]
            name = ", ".join(
                [sc, *(f"{c[11:]} = {_label(v)}" for c, v in zip(rest, vals, strict=True))]
            )
            groups.append((name, sub))
    ys = _values(df, py)
    xs = _values(df, px) if px else [None]
    nr, nc = len(METRICS), len(groups)
    w = max(4.0, 0.9 * len(xs) + 2.2) * nc
    fig, axes = plt.subplots(
        nr, nc, figsize=(w, (0.55 * len(ys) + 1.4) * nr), squeeze=False, layout="constrained"
    )
    for j, (gname, sub) in enumerate(groups):
        for i, (metric, label, scale) in enumerate(METRICS):
            ax = axes[i, j]
            data = np.full((len(ys), len(xs)), np.nan)
            text = [["" for _ in xs] for _ in ys]
            for a, yv in enumerate(ys):
                for b, xv in enumerate(xs):
                    c = sub[sub[py] == yv]
                    if px:
                        c = c[c[px] == xv]
                    if not len(c):
                        continue
                    st = c[c["stable"]]
                    if len(st):
                        data[a, b] = scale * float(np.nanmean(st[metric].astype(float)))
                        text[a][b] = f"{data[a, b]:.3g}\n{len(st)}/{len(c)}"
                    else:
                        text[a][b] = f"✕\n0/{len(c)}"
            im = ax.imshow(data, origin="lower", aspect="auto", cmap="viridis")
            for a in range(len(ys)):
                for b in range(len(xs)):
                    ok = np.isfinite(data[a, b])
                    ax.text(b, a, text[a][b], ha="center", va="center", fontsize=7,
                            color="white" if ok else "red")  # fmt: skip
            ax.set_yticks(range(len(ys)), [_label(v) for v in ys])
            ax.set_xticks(range(len(xs)), [_label(v) for v in xs] if px else [""])
            ax.set_ylabel(py[11:])
            if px and i == nr - 1:
                ax.set_xlabel(px[11:])
            if i == 0:
                ax.set_title(gname, fontsize=9)
            if np.isfinite(data).any():
                fig.colorbar(im, ax=ax, label=f"{label}\n{spread_note(data)}", shrink=0.9)
            else:
                ax.set_title(f"{gname}: {label}: no stable run", fontsize=8)
    fig.suptitle(
        wrap_title(title + " — mean over stable runs; stable/runs per cell", w), fontsize=9
    )
    return save_figure(fig, path, formats, dpi)


def distributions(df, parameters, path, title="", formats=None, dpi=DEFAULT_DPI) -> list[str]:
    """Per metric, one box per cell over its stable runs, every run's value as a dot
    (unstable runs as red ✕ on the top edge)."""
    cells = sorted(set(int(c) for c in df["cell"]))
    labels = []
    for c in cells:
        row = df[df["cell"] == c].iloc[0]
        parts = [f"{p}={_label(row[f'controller.{p}'])}" for p in parameters]
        labels.append("\n".join([*parts, str(row["scenario"])]))
    w = max(6.0, 0.75 * len(cells) + 1.5)
    fig, axes = plt.subplots(
        len(METRICS), 1, figsize=(w, 2.1 * len(METRICS) + 1.2), sharex=True, layout="constrained"
    )
    rng = np.random.default_rng(0)  # jitter of the dots only
    for ax, (metric, label, scale) in zip(axes, METRICS, strict=True):
        data = []
        for c in cells:
            d = df[(df["cell"] == c) & df["stable"]]
            data.append(scale * d[metric].astype(float).dropna().to_numpy())
        pos = np.arange(len(cells))
        nonempty = [k for k, v in enumerate(data) if len(v)]
        if nonempty:
            ax.boxplot([data[k] for k in nonempty], positions=pos[nonempty], widths=0.5,
                       showfliers=False)  # fmt: skip
        for k, v in enumerate(data):
            ax.plot(k + 0.12 * rng.standard_normal(len(v)), v, ".", color="0.3", ms=3)
            n_bad = int(((df["cell"] == cells[k]) & ~df["stable"]).sum())
            if n_bad:
                top = ax.get_ylim()[1]
                ax.plot([k], [top], "x", color="red", ms=7)
                ax.annotate(f"{n_bad} unstable", (k, top), fontsize=6, color="red",
                            ha="center", va="bottom")  # fmt: skip
        ax.set_ylabel(label, fontsize=8)
        ax.grid(alpha=0.3, axis="y")
    axes[-1].set_xticks(range(len(cells)), labels, fontsize=7)
    fig.suptitle(wrap_title(title + " — per-seed values per cell (stable runs)", w), fontsize=9)
    return save_figure(fig, path, formats, dpi)


def sweep_figures(df, parameters, out, title="", formats=("png",), dpi=DEFAULT_DPI) -> list[str]:
    """``sweep_heatmap`` (with at least one grid parameter) and ``sweep_distributions``
    in each of ``formats`` into the folder ``out``; the file names."""
    from pathlib import Path

    out = Path(out)
    names = []
    if parameters:
        names += heatmap(df, parameters, out / "sweep_heatmap", title, formats, dpi)
    names += distributions(df, parameters, out / "sweep_distributions", title, formats, dpi)
    return names
