"""Text outputs of a tuning: the history and sensitivity tables (CSV) and the report."""

from __future__ import annotations

import csv
import io
import math

from .tuning import SCALARS, platform_gain_note


def _f(x) -> str:
    return "" if x is None or not math.isfinite(x) else repr(float(x))


def history_csv(res) -> str:
    params = list(res.spec.params)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(
        [
            "trial",
            *params,
            "feasible",
            "n_ok",
            "n",
            "objective",
            "budget",
            "limit",
            "value",
            "failure",
        ]
    )
    for i, c in enumerate(res.history):
        w.writerow(
            [
                i + 1,
                *(_f(c.params[p]) for p in params),
                c.feasible,
                c.n_ok,
                c.n,
                _f(c.objective),
                _f(c.budget),
                _f(c.limit),
                _f(c.value),
                c.failure,
            ]
        )
    return buf.getvalue()


def sensitivity_csv(res) -> str:
    params = list(res.spec.params)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["param", "probe", *params, "feasible", "objective", "objective_ratio", "budget"])
    for p, f, c in res.sensitivity:
        ratio = c.objective / res.best.objective if c.feasible else math.nan
        w.writerow(
            [
                p,
                f,
                *(_f(c.params[q]) for q in params),
                c.feasible,
                _f(c.objective),
                _f(ratio),
                _f(c.budget),
            ]
        )
    return buf.getvalue()


def _v(x, scale, fmt="{:.4g}") -> str:
    return "—" if x is None or not math.isfinite(x) else fmt.format(x * scale)


def report_md(res, command: str) -> str:
    s = res.spec
    _, _, scale, unit = SCALARS[s.objective]
    bud = s.budget
    L = [
        f"# Tuning: {s.base.controller}, {', '.join(s.params)}",
        "",
        f"`{command}`",
        "",
        f"- objective: {s.statistic} over plant draws of `{s.objective}` ({unit}), "
        f"window t ≥ {s.after:g} s",
        f"- budget: {'none' if bud is None else f'`{bud.text()}`'} "
        + (
            ""
            if bud is None
            else f"(the same statistic, whole run; limit {res.limit:.4g}"
            f"{f' after a margin of {s.margin:g}' if s.margin else ''})"
        ),
        f"- scenario `{s.base.scenario.name}`, {s.seeds} training draws, {s.heldout} held-out "
        f"draws (disjoint; root seed {s.root_seed}); unstable or badly rated runs infeasible",
        f"- optimiser `{s.optimiser}` (seed {s.optimiser_seed}), {len(res.history)} trials "
        f"× {s.seeds} draws, {sum(c.feasible for c in res.history)} feasible; best within 1 % "
        f"from trial {res.convergence_trial}; {res.runs} runs in {res.wall_s:.1f} s this "
        f"invocation ({res.resumed} study entries resumed)",
    ]
    note = platform_gain_note(s.base.model or s.base.mechanism)
    if note is not None:
        L.append(f"- {note}")
    L += [
        "",
        "| parameter | low | high | scale | start | tuned |",
        "|---|---|---|---|---|---|",
    ]
    start = s.start()
    for p, (lo, hi), lg in zip(s.params, s.bounds, s.log_scaled(), strict=True):
        L.append(
            f"| {p} | {lo:g} | {hi:g} | {'log' if lg else 'linear'} | {start[p]:.4g} | "
            f"**{res.best.params[p]:.4g}** |"
        )
    L += [
        "",
        "| point | draws | acceptable | objective | budget | limit |",
        "|---|---|---|---|---|---|",
    ]

    def row(name, c, draws, limit):
        if c is None:
            return
        L.append(
            f"| {name} | {draws} | {c.n_ok}/{c.n} | {_v(c.objective, scale)} | "
            f"{_v(c.budget, 1.0)} | {_v(limit, 1.0)} |"
        )

    row("tuned", res.best, "training", res.limit)
    row("start (file's values)", res.start, "training", res.limit)
    row(f"reference {bud.ref if bud else ''}", res.reference, "training", math.nan)
    row("tuned", res.heldout, "held-out", res.heldout_limit)
    row(f"reference {bud.ref if bud else ''}", res.heldout_reference, "held-out", math.nan)
    b = res.beats()
    if b is not None:
        L += [
            "",
            f"On {len(res.heldout.objective_draws)} held-out draws the tuned point's "
            f"objective beats the reference's on {100 * b:.0f} % of draws.",
        ]
    if res.heldout is not None and math.isfinite(res.heldout_limit):
        holds = res.heldout.budget <= res.heldout_limit
        L += [
            "",
            f"Budget on the held-out draws: {res.heldout.budget:.4g} vs limit "
            f"{res.heldout_limit:.4g}: **{'holds' if holds else 'EXCEEDED'}**.",
        ]
    if res.sensitivity:
        L += [
            "",
            "## Sensitivity around the optimum (training draws, one parameter at a time)",
            "",
            "| parameter | probe | value | objective / optimum | budget |",
            "|---|---|---|---|---|",
        ]
        for p, f, c in res.sensitivity:
            ratio = f"{c.objective / res.best.objective:.3f}" if c.feasible else "infeasible"
            probe = f"×{f:g}" if s.log_scaled()[s.params.index(p)] else f"{f:+g} range"
            L.append(f"| {p} | {probe} | {c.params[p]:.4g} | {ratio} | {_v(c.budget, 1.0)} |")
    L += ["", "![history](history.png)"]
    if res.sensitivity:
        L.append("![sensitivity](sensitivity.png)")
    if res.heldout is not None:
        L.append("![held-out draws](heldout.png)")
    return "\n".join(L) + "\n"
