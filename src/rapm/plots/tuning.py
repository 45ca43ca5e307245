"""Figures of a tuning (history, sensitivity, held-out draws) and of a tuned comparison."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from .style import finish_figure


def history_figure(res, path, scale: float, unit: str) -> None:
    """Objective statistic per trial (feasible dots, infeasible crosses on the floor),
    the best so far, and the budget statistic against its limit."""
    h = res.history
    n = np.arange(1, len(h) + 1)
    obj = np.array([c.objective * scale if c.feasible else np.nan for c in h])
    feas = np.array([c.feasible for c in h])
    best = np.fmin.accumulate(np.where(feas, obj, np.inf))
    rows = 2 if math.isfinite(res.limit) else 1
    fig, axes = plt.subplots(rows, 1, figsize=(7, 2.8 * rows), sharex=True, squeeze=False)
    ax = axes[0, 0]
    ax.plot(n[feas], obj[feas], "o", ms=3, color="C0", label="feasible candidate")
    if np.any(feas):
        floor = np.nanmax(obj[feas])
        ax.plot(
            n[~feas],
            np.full((~feas).sum(), floor),
            "x",
            ms=4,
            color="C3",
            label="infeasible (unstable, badly rated or over budget)",
        )
    ax.step(n, np.where(np.isfinite(best), best, np.nan), where="post", color="k", label="best")
    ax.set_yscale("log")
    ax.set_ylabel(f"{res.spec.statistic} {res.spec.objective} ({unit})")
    ax.legend(fontsize=7)
    if rows == 2:
        ax = axes[1, 0]
        b = np.array([c.budget for c in h])
        ax.plot(n, b, ".", ms=3, color="C1")
        ax.axhline(res.limit, color="C3", lw=1, label=f"limit {res.limit:.4g}")
        ax.set_yscale("log")
        ax.set_ylabel(f"{res.spec.statistic} {res.spec.budget.metric}")
        ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel("trial")
    fig.suptitle(f"{res.spec.base.controller}: tuning history ({res.spec.optimiser})", fontsize=9)
    fig.tight_layout()
    finish_figure(fig)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def sensitivity_figure(res, path, scale: float, unit: str) -> None:
    """The objective with one parameter moved at a time around the optimum."""
    params = res.spec.params
    fig, axes = plt.subplots(1, len(params), figsize=(3.2 * len(params), 2.8), squeeze=False)
    for ax, p in zip(axes[0], params, strict=True):
        pts = sorted(
            [(c.params[p], c) for q, _, c in res.sensitivity if q == p]
            + [(res.best.params[p], res.best)],
            key=lambda t: t[0],
        )
        x = [v for v, _ in pts]
        y = [c.objective * scale if c.feasible else np.nan for _, c in pts]
        ax.plot(x, y, "o-", ms=4)
        for v, c in pts:
            if not c.feasible:
                ax.axvline(v, color="C3", ls=":", lw=1)
        ax.plot([res.best.params[p]], [res.best.objective * scale], "k*", ms=9)
        ax.set_xlabel(p)
        ax.set_title("dotted: infeasible", fontsize=7)
    axes[0, 0].set_ylabel(f"{res.spec.objective} ({unit})")
    fig.tight_layout()
    finish_figure(fig)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def heldout_figure(res, path, scale: float, unit: str) -> None:
    """Per held-out draw: the tuned point's objective (and the reference's)."""
    fig, ax = plt.subplots(figsize=(6, 2.8))
    a = np.asarray(res.heldout.objective_draws) * scale
    ax.plot(np.arange(len(a)), a, "o", label="tuned")
    if res.heldout_reference is not None:
        b = np.asarray(res.heldout_reference.objective_draws) * scale
        ax.plot(np.arange(len(b)), b, "s", mfc="none", label=f"reference {res.spec.budget.ref}")
    ax.set_xlabel("held-out draw")
    ax.set_ylabel(f"{res.spec.objective} ({unit})")
    ax.legend(fontsize=7)
    fig.tight_layout()
    finish_figure(fig)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def short_label(row: str) -> str:
    """``"coordination_pinv tuned"`` -> ``"Coordination (S⁺) tuned"``: the law's figure
    label (:func:`.style.controller_style`) and what the row is."""
    from .style import controller_style

    law, _, what = row.partition(" ")
    return f"{controller_style(law)[1]} {what}".strip()


def _law_color(row: str) -> str:
    """The colour of the law a row (``"apd tuned"``) belongs to, as in every figure."""
    from .style import controller_style

    return controller_style(row.partition(" ")[0])[0]


def _interval_grid(data: dict, metrics: list, path, title, height, label, heading, zero=False):
    """Per scenario (rows of axes) and metric (columns), each row's value with its
    interval: ``data[scenario][row][metric] = (mean, lo, hi, scale, unit)`` or None (left
    out). Tuned rows filled, others hollow, in their law's colour."""
    scenarios = list(data)
    fig, axes = plt.subplots(
        len(scenarios),
        len(metrics),
        figsize=(2.9 * len(metrics), height * len(scenarios)),
        squeeze=False,
    )
    for i, sc in enumerate(scenarios):
        rows = list(data[sc])
        for j, m in enumerate(metrics):
            ax = axes[i, j]
            if zero:
                ax.axhline(0.0, color="k", lw=0.8)
            for k, row in enumerate(rows):
                v = data[sc][row].get(m)
                if v is None:
                    continue
                mean, lo, hi, scale, unit = v
                err = [[(mean - lo) * scale], [(hi - mean) * scale]] if math.isfinite(lo) else None
                c = _law_color(row)
                mfc = c if row.endswith("tuned") else "none"
                ax.errorbar([k], [mean * scale], yerr=err, fmt="o", color=c, mfc=mfc, capsize=3)
                ax.set_ylabel(label(unit), fontsize=7)
            ax.set_xticks(
                range(len(rows)),
                [short_label(r) for r in rows],
                rotation=60,
                ha="right",
                fontsize=6,
            )
            ax.tick_params(axis="y", labelsize=6)
            ax.set_title(heading(sc, m), fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    finish_figure(fig)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def comparison_figure(table: dict, metrics: list, path, title: str = "") -> None:
    """Per metric, each row's held-out mean with its 95 % CI, per scenario; tuned rows
    filled, paper-gain rows hollow; a row with no acceptable run is left out.

    ``table[scenario][row][metric] = (mean, lo, hi, scale, unit)`` or None."""
    _interval_grid(table, metrics, path, title, 3.2, str, lambda sc, m: f"{sc}: {m}")


def paired_figure(diffs: dict, metrics: list, path, ref: str, title: str = "") -> None:
    """Per scenario and metric, each row's paired difference to ``ref`` (mean, 95 % CI).

    ``diffs[scenario][row][metric] = (mean, lo, hi, scale, unit)`` or None."""
    _interval_grid(
        diffs,
        metrics,
        path,
        title,
        3.0,
        lambda unit: f"Δ {unit}",
        lambda sc, m: f"{sc}: {m} − {short_label(ref)}",
        zero=True,
    )


def wins_figure(wins: dict, laws: list, path, title: str = "") -> None:
    """``wins[scenario][(a, b)]`` = fraction of held-out draws where a beats b."""
    scenarios = list(wins)
    fig, axes = plt.subplots(1, len(scenarios), figsize=(4.2 * len(scenarios), 3.8), squeeze=False)
    for ax, sc in zip(axes[0], scenarios, strict=True):
        M = np.full((len(laws), len(laws)), np.nan)
        for a in range(len(laws)):
            for b in range(len(laws)):
                v = wins[sc].get((laws[a], laws[b]))
                if v is not None:
                    M[a, b] = v
        ax.imshow(M, vmin=0, vmax=1, cmap="RdBu")
        for a in range(len(laws)):
            for b in range(len(laws)):
                if np.isfinite(M[a, b]):
                    ax.text(b, a, f"{100 * M[a, b]:.0f}%", ha="center", va="center", fontsize=7)
        ax.set_xticks(
            range(len(laws)), [short_label(x) for x in laws], rotation=35, ha="right", fontsize=7
        )
        ax.set_yticks(range(len(laws)), [short_label(x) for x in laws], fontsize=7)
        ax.set_title(f"{sc}: row beats column", fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    finish_figure(fig)
    fig.savefig(path, dpi=110)
    plt.close(fig)
