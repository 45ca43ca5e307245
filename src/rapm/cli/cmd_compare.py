"""``rapm compare``: every law tuned under the same budget, compared on held-out draws."""

from __future__ import annotations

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
        "(an interrupted comparison continues from them). --protocol benchmark runs "
        "the benchmark of docs/benchmark.md: every built-in single-trial law (plus "
        "--laws) on ideal, realistic, friction-mismatch and sensor-noise.",
    )
    p.add_argument(
        "--protocol",
        default=None,
        metavar="NAME",
        help="a named protocol's defaults: 'benchmark' (scenarios ideal, realistic, "
        "friction-mismatch, sensor-noise; every built-in law that runs a single trial, "
        "--laws added to them; --seeds 5 --heldout 12 --trials 60; the budget "
        "peak_torque<=apd-paper measured once on ideal, one number for every scenario); "
        "flags given override",
    )
    p.add_argument(
        "--scenario",
        action="append",
        default=[],
        metavar="S",
        help="repeatable (default: ideal and realistic; the protocol's with --protocol)",
    )
    p.add_argument(
        "--laws",
        default=None,
        help="comma list of laws: registered names or module:Class (a law with variants "
        "gives one row each; NAME_VARIANT one; 'builtin' every built-in single-trial "
        "law), each tuned over its search_space (default: every built-in law that "
        "declares one; with --protocol: added to the protocol's laws)",
    )
    p.add_argument(
        "--budget",
        default=None,
        metavar="METRIC<=REF",
        help="METRIC<=a number, base or a law's named reference NAME-REFERENCE (default: "
        "the study's, the peak torque of the paper's baseline at its gains); 'none' for "
        "no budget",
    )
    p.add_argument(
        "--experiment",
        default=None,
        metavar="FILE",
        help="base experiment (trajectory, sample time, plant...; its controller "
        "is ignored); default: the paper's",
    )
    add_common(p, "90", "10")
    # None: not given, so the protocol's size or the plain default (PLAIN) applies
    p.set_defaults(seeds=None, heldout=None, trials=None)
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=run_cmd)


#: The sizes without a protocol (the defaults ``rapm compare`` always had).
PLAIN = {"seeds": "10", "heldout": "20", "trials": "90"}


def spec_from_args(args):
    """The :class:`~rapm.studies.compare.CompareSpec` of the command line: a
    ``--protocol``'s scenarios, laws (``--laws`` added) and sizes, any flag given
    overriding; refused in one line naming the flag before any work."""
    from ..errors import ParameterError
    from ..experiments.run import Experiment, load_experiment
    from ..studies.compare import DEFAULT_BUDGET, CompareSpec, protocol
    from ..studies.tuning import Budget
    from .cmd_tune import _float, _int

    proto = None if args.protocol is None else protocol(args.protocol)
    base = Experiment() if args.experiment is None else load_experiment(args.experiment)
    laws = () if args.laws is None else tuple(x.strip() for x in args.laws.split(","))
    if args.laws is not None and not all(laws):
        raise ParameterError("--laws", args.laws, "must be a comma list of law names")
    if proto is not None:
        laws = (*proto.laws, *laws)
    scenarios = tuple(args.scenario) or (proto.scenarios if proto else ("ideal", "realistic"))

    def size(name):
        v = getattr(args, name)
        return v if v is not None else (getattr(proto, name) if proto else PLAIN[name])

    budget = DEFAULT_BUDGET if args.budget is None else args.budget
    # the protocol's default budget is measured once, where the protocol says
    budget_on = proto.budget_on if (proto is not None and args.budget is None) else ""
    return CompareSpec(
        base=base,
        scenarios=scenarios,
        laws=laws,
        objective=args.objective,
        statistic=args.statistic,
        budget=None if budget == "none" else Budget.parse(budget),
        seeds=_int("--seeds", size("seeds"), 1),
        heldout=_int("--heldout", size("heldout"), 2),
        trials=_int("--trials", size("trials"), 1),
        optimiser=args.optimiser,
        root_seed=base.seed,
        after=_float("--after", args.after),
        margin=_float("--margin", args.margin),
        protocol=args.protocol or "",
        budget_on=budget_on,
    )


def run_cmd(args) -> int:
    from tqdm import tqdm

    from ..results.compare_report import compare_md
    from ..studies.compare import run_compare
    from .cmd_tune import _int, runner_for

    spec = spec_from_args(args)
    from ..results.writing import claim_output

    workers = None if args.workers is None else _int("--workers", args.workers, 1)
    spec.check_work()  # bounded work: refused before anything is written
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


def write_compare(rd, res, cmd: str, workers) -> list[str]:
    """Write the comparison into the result set ``rd``: ``compare.md``, ``compare.json``
    (:mod:`rapm.results.compare_report`), the tuned experiment files and the figures;
    returns the files committed."""
    from dataclasses import replace

    from .. import __version__
    from ..plots.tuning import comparison_figure, paired_figure, wins_figure
    from ..results.compare_report import compare_md, compare_summary, figure_tables
    from ..results.output import provenance, write_json
    from ..studies.tune import TuneResult, experiment_toml

    s = res.spec
    figs = figure_tables(res)
    table, wins, diffs, ref_row = figs["table"], figs["wins"], figs["diffs"], figs["ref_row"]
    laws_tuned = figs["laws_tuned"]
    for sc in s.scenarios:
        for law, tr in res.tuned[sc.name].items():
            if isinstance(tr, TuneResult):
                exp = replace(tr.spec.base, controller_options=tr.tuned_options)
                rd.path(f"tuned-{sc.name}-{law}.toml").write_text(
                    experiment_toml(exp, f"Tuned by rapm {__version__}: {cmd}")
                )
    comparison_figure(
        table,
        list(res.COMPARED),
        rd.path("comparison.png"),
        "held-out draws, mean and 95 % bootstrap interval; budget "
        + (s.budget.text() if s.budget else "none"),
    )
    if diffs:
        paired_figure(
            diffs,
            list(res.COMPARED),
            rd.path("paired.png"),
            ref_row,
            f"held-out draws: paired difference to {ref_row}, mean and 95 % CI (Student t)",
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
            "budget_note": res.budget_note or None,
            "wall_s": res.wall_s,
            "scenarios": compare_summary(res),
        },
    )
    return rd.commit()
