"""``rapm compare``: every law tuned under the same budget, compared on held-out draws."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

from ._light import command_parser


def register(sub) -> None:
    from .cmd_tune import add_common

    p = command_parser(
        sub,
        "compare",
        description="For each --scenario, tunes every law's gains (rapm tune, the same "
        "objective, budget, training draws, optimiser and trial budget for all), then runs "
        "every tuned law and every law at its paper gains on the same held-out draws. "
        "Writes compare.md (per metric mean and 95%% CI, the fraction of draws where each "
        "beats each, whether the budget holds), comparison.png, wins.png, the tuned "
        "experiment files and compare.json into DIR; the studies go to DIR/studies/ "
        "(an interrupted comparison continues from them).",
    )
    p.add_argument(
        "--scenario",
        action="append",
        default=[],
        metavar="S",
        help="repeatable (default: ideal and realistic)",
    )
    p.add_argument(
        "--laws",
        default=None,
        help="comma list (default: apd,coordination_pinv,coordination_transpose,computed_torque)",
    )
    p.add_argument(
        "--budget",
        default="peak_torque<=apd-paper",
        metavar="METRIC<=REF",
        help="default peak_torque<=apd-paper; 'none' for no budget",
    )
    p.add_argument(
        "--experiment",
        default=None,
        metavar="FILE",
        help="base experiment (trajectory, sample time, plant...; its controller "
        "is ignored); default: the paper's",
    )
    add_common(p, "90", "10")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=run_cmd)


def run_cmd(args) -> int:
    from tqdm import tqdm

    from ..experiments.run import Experiment, load_experiment
    from ..studies.compare import LAWS, CompareSpec, run_compare
    from ..studies.tuning import Budget
    from .cmd_tune import _float, _int, runner_for

    base = Experiment() if args.experiment is None else load_experiment(args.experiment)
    laws = tuple(LAWS) if args.laws is None else tuple(x.strip() for x in args.laws.split(","))
    spec = CompareSpec(
        base=base,
        scenarios=tuple(args.scenario) or ("ideal", "realistic"),
        laws=laws,
        objective=args.objective,
        statistic=args.statistic,
        budget=None if args.budget == "none" else Budget.parse(args.budget),
        seeds=_int("--seeds", args.seeds, 1),
        heldout=_int("--heldout", args.heldout, 2),
        trials=_int("--trials", args.trials, 1),
        optimiser=args.optimiser,
        root_seed=base.seed,
        after=_float("--after", args.after),
        margin=_float("--margin", args.margin),
    )
    from ..results.writing import claim_output

    workers = None if args.workers is None else _int("--workers", args.workers, 1)
    out = Path(args.out)
    with (
        claim_output(args.out) as rd,
        tqdm(
            total=len(spec.scenarios) * len(spec.laws),
            unit="law",
            desc="compare",
            disable=None,
            file=sys.stderr,
            leave=False,
        ) as bar,
    ):
        res = run_compare(
            spec, out / "studies", runner_for(workers), on_law=lambda s, law: bar.update(1)
        )
        cmd = "rapm " + " ".join(sys.argv[1:]) if len(sys.argv) > 1 else "rapm compare"
        if (out / "studies").is_dir():  # the studies go in with the results
            os.replace(out / "studies", rd.path("studies"))
        files = write_compare(rd, res, cmd, workers)
    print(compare_md(res, cmd))
    print(f"wrote {', '.join(files)} to {out}/")
    return 0


def _ci(v, scale) -> str:
    m, lo, hi = v
    if not math.isfinite(m):
        return "—"
    if not math.isfinite(lo):
        return f"{m * scale:.4g}"
    return f"{m * scale:.4g} [{lo * scale:.4g}, {hi * scale:.4g}]"


def compare_md(res, cmd: str) -> str:
    from ..studies.compare import COMPARED, paired_difference, unit
    from ..studies.tune import TuneResult

    s = res.spec
    L = [
        "# Tuned comparison: every law at its best under the same budget",
        "",
        f"`{cmd}`",
        "",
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
        + "; an unstable run makes a candidate infeasible",
        f"- compared on {s.heldout} held-out draws (disjoint from the training draws, the same "
        "for every law); per metric: mean over the acceptable held-out draws [95 % CI of the "
        "mean, Student t]",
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
        scale_o, unit_o = unit(s.objective)
        for law in s.laws:
            tr = res.tuned[name][law]
            if isinstance(tr, TuneResult):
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
        head = ["row", "acceptable", *[f"{m} ({unit(m)[1]})" for m in COMPARED], "budget holds"]
        L += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        tab = res.table(name)
        for row, d in tab.items():
            holds = res.budget_holds(name, row)
            L.append(
                "| "
                + " | ".join(
                    [
                        row,
                        f"{d['n_ok']}/{d['n']}",
                        *[_ci(d[m], unit(m)[0]) for m in COMPARED],
                        "—" if holds is None else ("yes" if holds else "**no**"),
                    ]
                )
                + " |"
            )
        tuned_rows = [r for r in tab if r.endswith("tuned")]
        ref_row = "apd tuned" if "apd tuned" in tab else (tuned_rows[0] if tuned_rows else None)
        if ref_row is not None:
            L += [
                "",
                f"### Paired difference to `{ref_row}` on the same held-out draws "
                "(row − it; mean [95 % CI]; negative: the row is lower)",
                "",
                "| row | draws | " + " | ".join(f"{m} ({unit(m)[1]})" for m in COMPARED) + " |",
                "|" + "---|" * (len(COMPARED) + 2),
            ]
            for row in tab:
                if row == ref_row:
                    continue
                cells = []
                n = 0
                for m in COMPARED:
                    *v, n = paired_difference(res.heldout[name][row], res.heldout[name][ref_row], m)
                    cells.append(_ci(tuple(v), unit(m)[0]))
                L.append(f"| {row} | {n} | " + " | ".join(cells) + " |")
        L += [
            "",
            "### Fraction of held-out draws on which the row beats the column (tuned laws)",
            "",
        ]
        for m in COMPARED:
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


def write_compare(rd: Path, res, cmd: str, workers) -> list[str]:
    from dataclasses import replace

    from .. import __version__
    from ..plots.tuning import comparison_figure, paired_figure, wins_figure
    from ..results.output import provenance, write_json
    from ..studies.compare import COMPARED, paired_difference, unit
    from ..studies.tune import TuneResult, experiment_toml

    s = res.spec
    table = {}
    wins = {}
    summary = {}
    for sc in s.scenarios:
        name = sc.name
        tab = res.table(name)
        table[name] = {
            row: {m: (*d[m], *unit(m)) if math.isfinite(d[m][0]) else None for m in COMPARED}
            for row, d in tab.items()
        }
        wins[name] = res.wins(name, s.objective)
        summary[name] = {
            "tuned": {
                law: (tr.summary() if isinstance(tr, TuneResult) else {"infeasible": tr})
                for law, tr in res.tuned[name].items()
            },
            "heldout": {
                row: {
                    "n_ok": d["n_ok"],
                    "n": d["n"],
                    **{
                        m: dict(zip(("mean", "ci_lo", "ci_hi"), d[m], strict=True))
                        for m in COMPARED
                    },
                    "budget_holds": res.budget_holds(name, row),
                }
                for row, d in tab.items()
            },
            "heldout_budget_limit": res.limits.get(name),
            "wins": {
                m: {f"{a} vs {b}": v for (a, b), v in res.wins(name, m).items()} for m in COMPARED
            },
        }
    laws_tuned = [
        f"{law} tuned"
        for law in s.laws
        if all(isinstance(res.tuned[sc.name][law], TuneResult) for sc in s.scenarios)
    ]
    diffs = {}
    ref_row = "apd tuned"
    for sc in s.scenarios:
        rows = res.heldout[sc.name]
        if ref_row not in rows:
            continue
        diffs[sc.name] = {}
        for row in rows:
            if row == ref_row:
                continue
            diffs[sc.name][row] = {}
            for m in COMPARED:
                mean, lo, hi, n = paired_difference(rows[row], rows[ref_row], m)
                diffs[sc.name][row][m] = (mean, lo, hi, *unit(m)) if n else None
    for sc in s.scenarios:
        for law, tr in res.tuned[sc.name].items():
            if isinstance(tr, TuneResult):
                exp = replace(tr.spec.base, controller_options=tr.tuned_options)
                rd.path(f"tuned-{sc.name}-{law}.toml").write_text(
                    experiment_toml(exp, f"Tuned by rapm {__version__}: {cmd}")
                )
    comparison_figure(
        table,
        list(COMPARED),
        rd.path("comparison.png"),
        f"held-out draws, mean and 95 % CI; budget {s.budget.text() if s.budget else 'none'}",
    )
    if diffs:
        paired_figure(
            diffs,
            list(COMPARED),
            rd.path("paired.png"),
            ref_row,
            "held-out draws: paired difference to tuned APD, mean and 95 % CI",
        )
    wins_figure(wins, laws_tuned, rd.path("wins.png"), f"fraction of held-out draws, {s.objective}")
    rd.path("compare.md").write_text(compare_md(res, cmd))
    write_json(
        rd.path("compare.json"),
        {
            "command": cmd,
            "rapm_version": __version__,
            "settings": {**s.settings(), "workers": workers},
            "provenance": provenance(),
            "runs": res.runs,
            "resumed": res.resumed,
            "wall_s": res.wall_s,
            "scenarios": summary,
        },
    )
    return rd.commit()
