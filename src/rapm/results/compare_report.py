"""The report of a tuned comparison (:mod:`rapm.studies.compare`): the Markdown text
(:func:`compare_md`), the JSON summary (:func:`compare_summary`) and the figures'
tables (:func:`figure_tables`), for ``rapm compare`` or any other front end.

Intervals as the study computes them: a held-out mean with its bootstrap percentile
interval (never negative for these non-negative figures), a paired difference with its
Student-t interval; a budget holds up to the budget's relative tolerance; a law with no
feasible candidate is listed as such in every table, never left out silently.

It reads a :class:`rapm.studies.compare.CompareResult` through its own methods
(``res.COMPARED``, ``unit``, ``paired_difference`` are attributes of it), so this module
imports nothing from ``studies/`` (which writes its files through this room).
"""

from __future__ import annotations

import math


def _tuned(tr) -> bool:
    """A law's tuning succeeded (a failed one is the reason, a string)."""
    return not isinstance(tr, str)


def _ci(v, scale) -> str:
    m, lo, hi = v
    if not math.isfinite(m):
        return "—"
    if not math.isfinite(lo):
        return f"{m * scale:.4g}"
    return f"{m * scale:.4g} [{lo * scale:.4g}, {hi * scale:.4g}]"


def compare_md(res, cmd: str) -> str:
    """The comparison's Markdown report (``compare.md``): the settings, per scenario the
    tuned gains (a law with no feasible candidate says so), the held-out table, the
    paired differences to :meth:`~.CompareResult.reference_row` and the win fractions.
    ``cmd`` is the command line it came from."""
    s = res.spec
    proto = s.settings()["protocol"] if getattr(s, "protocol", "") else None
    L = [
        "# Tuned comparison: every law at its best under the same budget",
        "",
        f"`{cmd}`",
        "",
    ]
    if proto:
        L += [
            f"Protocol `{proto['name']}`: scenarios "
            + ", ".join(f"`{x.name}`" for x in s.scenarios)
            + "; laws "
            + ", ".join(f"`{law}`" for law in s.laws)
            + ".",
            "",
        ]
    for law, why in s.skipped().items():
        L += [f"Not in this comparison: `{law}` — {why}.", ""]
    L += [
        f"- each law tuned by `{s.optimiser}` for {s.trials} trials × {s.seeds} training draws "
        f"(the same draws for every law): minimise the {s.statistic} of `{s.objective}` "
        f"(t ≥ {s.after:g} s) subject to "
        + (
            "no budget"
            if s.budget is None
            else f"`{s.budget.text()}` (the same statistic of "
            "the whole-run figure, on the same draws)"
        )
        + (
            f", its limit tightened by {100 * s.margin:g} % on the training draws"
            if s.margin
            else ""
        )
        + "; an unstable run makes a candidate infeasible"
        + (f"; the budget: {res.budget_note}" if getattr(res, "budget_note", "") else ""),
        f"- compared on {s.heldout} held-out draws (disjoint from the training draws, the same "
        "for every law); per metric: mean over the acceptable held-out draws [95 % expanded "
        "percentile bootstrap interval of the mean, within the draws' range]; paired differences: "
        "mean [95 % CI, Student t]",
        f"- {res.runs} runs in {res.wall_s:.0f} s by this invocation"
        + (f" ({res.resumed} study entries resumed from DIR/studies/)" if res.resumed else "")
        + " on this machine's cores",
        "",
    ]
    for sc in s.scenarios:
        name = sc.name
        n_train, n_held = s.draws(sc)
        note = (
            [
                f"Scenario `{name}` draws nothing (every seed gives the same plant): one "
                "training and one held-out draw, no confidence intervals; a 'fraction of draws' "
                "is 0 or 100 %.",
                "",
            ]
            if (n_train, n_held) == (1, 1)
            else [f"{n_train} training draws, {n_held} held-out draws.", ""]
        )
        L += [f"## Scenario `{name}`", "", *note]
        L += [
            "### Tuned gains",
            "",
            "| law | tuned gains | training objective | trials feasible |",
            "|---|---|---|---|",
        ]
        scale_o, unit_o = res.unit(s.objective)
        for law in s.laws:
            tr = res.tuned[name][law]
            if _tuned(tr):
                g = ", ".join(f"{k} = {v:.4g}" for k, v in tr.best.params.items())
                L.append(
                    f"| {law} | {g} | {tr.best.objective * scale_o:.4g} {unit_o} | "
                    f"{sum(c.feasible for c in tr.history)}/{len(tr.history)} |"
                )
            else:
                L.append(f"| {law} | **none feasible**: {tr} | — | 0 |")
        lim = res.limits.get(name)
        L += ["", "### Held-out draws", ""]
        if lim is not None:
            L += [
                f"Budget limit on the held-out draws: {s.budget.metric} {s.statistic} ≤ {lim:.4g}.",
                "",
            ]
        head = [
            "row",
            "acceptable",
            *[f"{m} ({res.unit(m)[1]})" for m in res.COMPARED],
            "budget holds",
            "bad verdicts (draws)",
        ]
        L += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        tab = res.table(name)
        bad = res.verdicts(name)
        for row, d in tab.items():
            holds = res.budget_holds(name, row)
            verdicts = ", ".join(f"{v} {c}/{d['n']}" for v, c in bad.get(row, {}).items())
            L.append(
                "| "
                + " | ".join(
                    [
                        row,
                        f"{d['n_ok']}/{d['n']}",
                        *[_ci(d[m], res.unit(m)[0]) for m in res.COMPARED],
                        "—" if holds is None else ("yes" if holds else "**no**"),
                        verdicts or "none",
                    ]
                )
                + " |"
            )
        for law in res.infeasible(name):
            cells = ["—"] * len(res.COMPARED)
            L.append(f"| {law} tuned | **none feasible** | " + " | ".join(cells) + " | — | — |")
        tuned_rows = [r for r in tab if r.endswith("tuned")]
        ref_row = res.reference_row(name)
        if ref_row is not None:
            L += [
                "",
                f"### Paired difference to `{ref_row}` on the same held-out draws "
                "(row − it; mean [95 % CI]; negative: the row is lower)",
                "",
                "| row | draws | "
                + " | ".join(f"{m} ({res.unit(m)[1]})" for m in res.COMPARED)
                + " |",
                "|" + "---|" * (len(res.COMPARED) + 2),
            ]
            for row in tab:
                if row == ref_row:
                    continue
                cells = []
                n = 0
                for m in res.COMPARED:
                    *v, n = res.paired_difference(
                        res.heldout[name][row], res.heldout[name][ref_row], m
                    )
                    cells.append(_ci(tuple(v), res.unit(m)[0]))
                L.append(f"| {row} | {n} | " + " | ".join(cells) + " |")
        L += [
            "",
            "### Fraction of held-out draws on which the row beats the column (tuned laws)",
            "",
        ]
        infeasible = res.infeasible(name)
        if infeasible:
            L += [
                "Not in these tables (no candidate met the budget on the training draws): "
                + "; ".join(f"`{law}`: {why}" for law, why in infeasible.items()),
                "",
            ]
        for m in res.COMPARED:
            w = res.wins(name, m)
            if not tuned_rows:
                break
            L += [
                f"`{m}`:",
                "",
                "| | " + " | ".join(tuned_rows) + " |",
                "|" + "---|" * (len(tuned_rows) + 1),
            ]
            for a in tuned_rows:
                cells = ["—" if a == b else f"{100 * w[(a, b)]:.0f} %" for b in tuned_rows]
                L.append(f"| {a} | " + " | ".join(cells) + " |")
            L.append("")
    L += ["![comparison](comparison.png)", "", "![paired](paired.png)", "", "![wins](wins.png)"]
    return "\n".join(L) + "\n"


def compare_summary(res) -> dict:
    """The comparison as JSON-ready data: per scenario the tunings (a failed one as
    ``{"infeasible": why}``), the held-out rows (a failed law's tuned row as
    ``{"infeasible": why}``; every other with ``bad_verdicts``: verdict -> draws), the
    budget limit and the win fractions."""
    s = res.spec
    summary = {}
    for sc in s.scenarios:
        name = sc.name
        tab = res.table(name)
        summary[name] = {
            "tuned": {
                law: (tr.summary() if _tuned(tr) else {"infeasible": tr})
                for law, tr in res.tuned[name].items()
            },
            "heldout": {
                **{
                    row: {
                        "n_ok": d["n_ok"],
                        "n": d["n"],
                        **{
                            m: dict(zip(("mean", "ci_lo", "ci_hi"), d[m], strict=True))
                            for m in res.COMPARED
                        },
                        "budget_holds": res.budget_holds(name, row),
                        "bad_verdicts": res.verdicts(name).get(row, {}),
                    }
                    for row, d in tab.items()
                },
                **{
                    f"{law} tuned": {"infeasible": why} for law, why in res.infeasible(name).items()
                },
            },
            "heldout_budget_limit": res.limits.get(name),
            "skipped": s.skipped(),
            "reference_row": res.reference_row(name),
            "wins": {
                m: {f"{a} vs {b}": v for (a, b), v in res.wins(name, m).items()}
                for m in res.COMPARED
            },
        }
    return summary


def figure_tables(res) -> dict:
    """What the comparison's figures draw: ``table[scenario][row][metric] = (mean, lo,
    hi, scale, unit)`` (None without an acceptable draw), ``wins[scenario]`` on the
    objective, ``laws_tuned`` (the laws tuned on every scenario), ``diffs`` the paired
    differences to ``ref_row`` (:meth:`~.CompareResult.reference_row`)."""
    s = res.spec
    table = {}
    wins = {}
    for sc in s.scenarios:
        name = sc.name
        table[name] = {
            row: {
                m: (*d[m], *res.unit(m)) if math.isfinite(d[m][0]) else None for m in res.COMPARED
            }
            for row, d in res.table(name).items()
        }
        wins[name] = res.wins(name, s.objective)
    laws_tuned = [
        f"{law} tuned"
        for law in s.laws
        if all(_tuned(res.tuned[sc.name][law]) for sc in s.scenarios)
    ]
    diffs = {}
    refs = {sc.name: res.reference_row(sc.name) for sc in s.scenarios}
    ref_row = next((r for r in refs.values() if r is not None), None)
    for sc in s.scenarios:
        rows = res.heldout[sc.name]
        if ref_row is None or refs[sc.name] != ref_row:
            continue
        diffs[sc.name] = {}
        for row in rows:
            if row == ref_row:
                continue
            diffs[sc.name][row] = {}
            for m in res.COMPARED:
                mean, lo, hi, n = res.paired_difference(rows[row], rows[ref_row], m)
                diffs[sc.name][row][m] = (mean, lo, hi, *res.unit(m)) if n else None
    return {
        "table": table,
        "wins": wins,
        "laws_tuned": laws_tuned,
        "diffs": diffs,
        "ref_row": ref_row,
    }
