"""``rapm tune EXPERIMENT.toml --params R,P,Kd``: a law at its best under a budget."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from ._light import command_parser

STUDY = "study.jsonl"


def parse_params(text: str) -> tuple:
    from ..errors import ParameterError

    names = tuple(p.strip() for p in text.split(","))
    if not text.strip() or any(not p for p in names):
        raise ParameterError("--params", text, "must be a comma list of option names, e.g. R,P,Kd")
    return names


def parse_bounds(items: list[str]) -> dict:
    """``["R=0:60,P=20:300"]`` -> ``{"R": (0.0, 60.0), "P": (20.0, 300.0)}``."""
    from ..errors import ParameterError

    out = {}
    for item in items:
        for part in item.split(","):
            name, sep, rng = part.partition("=")
            lo, sep2, hi = rng.partition(":")
            try:
                if not (sep and sep2 and name.strip()):
                    raise ValueError
                b = (float(lo), float(hi))
            except ValueError:
                raise ParameterError(
                    "--bounds", part, "must be NAME=LO:HI[,NAME=LO:HI...], e.g. R=0:60"
                ) from None
            if name.strip() in out:
                raise ParameterError(
                    "--bounds", part, f"gives {name.strip()} twice; give each name once"
                )
            out[name.strip()] = b
    return out


def default_bounds(kind: str, options: dict, name: str):
    """The law's own bounds of ``name`` (its ``search_space``), else a decade either
    side of the file's value (or the law's default)."""
    from ..control.registry import resolve
    from ..errors import ParameterError
    from ..studies.tuning import law_default

    space = getattr(resolve(kind), "search_space", None) or {}
    if name in space:
        return tuple(float(x) for x in space[name])
    v = options.get(name)
    if v is None:
        v = law_default(kind, name)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
        raise ParameterError(
            "--bounds", name, f"give --bounds {name}=LO:HI (no positive value to centre on)"
        )
    return (float(v) / 10.0, float(v) * 10.0)


def _int(name, text, lo):
    from ..errors import ParameterError

    try:
        v = int(text)
    except ValueError:
        raise ParameterError(name, text, f"must be an integer >= {lo}") from None
    if v < lo:
        raise ParameterError(name, v, f"must be an integer >= {lo}")
    return v


def _float(name, text):
    from ..errors import ParameterError

    try:
        return float(text)
    except ValueError:
        raise ParameterError(name, text, "must be a number") from None


def add_common(p, trials_default: str, seeds_default: str) -> None:
    p.add_argument(
        "--objective",
        default="rms_e_a",
        help="the metric to minimise: rms_e_a, "
        "max_e_a, rms_eps_a, max_eps_a, rms_task_error, max_task_error, rms_torque, "
        "peak_torque, energy, on a platform rms_orientation_error, max_orientation_error "
        "(the task errors are then the position's) (or a metrics key) (default rms_e_a)",
    )
    p.add_argument(
        "--statistic",
        default="mean",
        help="over draws, for objective and budget alike: mean or qP, e.g. q0.9",
    )
    p.add_argument(
        "--seeds",
        default=seeds_default,
        metavar="N",
        help=f"training plant draws (default {seeds_default})",
    )
    p.add_argument("--heldout", default="20", metavar="H", help="held-out draws (default 20)")
    p.add_argument(
        "--trials",
        default=trials_default,
        metavar="T",
        help=f"candidates the optimiser may evaluate (default {trials_default})",
    )
    p.add_argument(
        "--optimiser",
        default="de-nm",
        help="de-nm (default), de, nelder-mead, sobol, grid, tpe, cmaes",
    )
    p.add_argument(
        "--margin",
        default="0",
        metavar="M",
        help="tighten the budget limit by a fraction M on the training draws",
    )
    p.add_argument(
        "--after",
        default="0.3",
        metavar="T",
        help="objective window start [s] (default 0.3; the budget: whole run)",
    )
    p.add_argument("--workers", default=None, metavar="W", help="threads (default: all cores)")


def register(sub) -> None:
    p = command_parser(
        sub,
        "tune",
        description="Minimises the --statistic of --objective over --seeds plant draws (the "
        "same draws for every candidate) subject to the same statistic of the --budget "
        "metric (whole run) being <= REF (a number, base, or a law's named reference run "
        "NAME-REFERENCE on the same draws, e.g. apd-paper), with unstable or "
        "badly rated runs infeasible. Writes tuned.toml, the study (study.jsonl: an "
        "interrupted tuning continues from it), history.csv, sensitivity.csv, report.md, "
        "figures and tune.json into DIR.",
    )
    p.add_argument("experiment", help="experiment TOML file (see examples/)")
    p.add_argument("--params", required=True, help="options to tune, e.g. R,P,Kd")
    p.add_argument(
        "--bounds",
        action="append",
        default=[],
        metavar="NAME=LO:HI,...",
        help="search box (LO > 0: log-uniform; LO = 0: linear); default the law's "
        "search_space, else a decade either side of the file's value",
    )
    p.add_argument(
        "--budget",
        default=None,
        metavar="METRIC<=REF",
        help="e.g. peak_torque<=apd-paper or energy<=2.5",
    )
    p.add_argument(
        "--scenario", default=None, metavar="S", help="plant scenario (default: the file's)"
    )
    add_common(p, "120", "10")
    p.add_argument("--out", required=True, help="output folder")
    from ._figargs import add_style_arg

    add_style_arg(p)
    p.set_defaults(func=run_cmd)


def tuning_runs(n_params: int, trials: int, seeds: int, heldout: int) -> int:
    """The runs of a tuning (:func:`rapm.studies.tune.run_tuning`): every trial, the
    budget's reference and the start point on the training draws, 4 sensitivity probes
    per parameter, the optimum and the reference on the held-out draws."""
    from ..studies.tune import FACTORS

    return seeds * (trials + 2 + len(FACTORS) * n_params) + 2 * heldout


def check_tuning_work(exp, n_params, trials, seeds, heldout, field=None, value=None):
    """Refuse (:mod:`rapm.experiments.budget`) a tuning too large to finish, before its
    draws are even listed."""
    from ..experiments.budget import check_experiment_work

    return check_experiment_work(
        exp,
        tuning_runs(n_params, trials, seeds, heldout),
        field or "--trials x --seeds (+ --heldout)",
        value or f"{trials} x {seeds} (+ {heldout})",
        records=seeds + heldout,
    )


def make_spec(args, exp):
    from dataclasses import replace

    from ..errors import ParameterError
    from ..simulation.scenario import from_spec
    from ..studies.tuning import Budget, TuneSpec

    params = parse_params(args.params)
    given = parse_bounds(args.bounds)
    seeds = _int("--seeds", args.seeds, 1)
    heldout = _int("--heldout", args.heldout, 0)
    trials = _int("--trials", args.trials, 1)
    check_tuning_work(exp, len(params), trials, seeds, heldout)
    extra = sorted(set(given) - set(params))
    if extra:
        raise ParameterError("--bounds", extra[0], f"is not in --params {','.join(params)}")
    if args.scenario is not None:
        exp = replace(exp, scenario=from_spec(args.scenario))
    # the law must know every name before bounds are derived from its defaults
    from ..mechanism import load_mechanism
    from ..studies.tuning import make_controller

    model = load_mechanism(exp.model or exp.mechanism, task="any")
    probe = {}
    for p in params:  # an unknown option (or a law without it) fails here, naming it
        v = exp.controller_options.get(p)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            v = math.sqrt(given[p][0] * given[p][1]) if p in given else 1.0
        probe[p] = v
    make_controller(
        exp.controller,
        model,
        exp.trajectory,
        exp.sample_time,
        **{**exp.controller_options, **probe},
    )
    bounds = tuple(
        given[p] if p in given else default_bounds(exp.controller, exp.controller_options, p)
        for p in params
    )
    return TuneSpec(
        exp,
        params,
        bounds,
        objective=args.objective,
        statistic=args.statistic,
        budget=None if args.budget is None else Budget.parse(args.budget),
        margin=_float("--margin", args.margin),
        seeds=seeds,
        heldout=heldout,
        root_seed=exp.seed,
        after=_float("--after", args.after),
        trials=trials,
        optimiser=args.optimiser,
    )


def runner_for(workers):
    if workers is None:
        return None
    from ..experiments.batch import run_batch

    def run(exps, **kw):
        return run_batch(exps, workers=workers, **kw)

    return run


def run_cmd(args) -> int:
    from tqdm import tqdm

    from ..experiments.run import load_experiment
    from ..results.writing import claim_output
    from ..studies.tune import run_tuning
    from ..studies.tuning import TuningError

    exp = load_experiment(args.experiment)
    spec = make_spec(args, exp)
    workers = None if args.workers is None else _int("--workers", args.workers, 1)
    out = Path(args.out)
    existed = out.exists()
    with claim_output(args.out) as rd:  # checked and locked before any run
        study = out / STUDY  # the journal: appended trial by trial, resumable
        fresh = not study.exists()
        try:
            with tqdm(
                total=spec.trials,
                unit="trial",
                desc="tune",
                disable=None,
                file=sys.stderr,
                leave=False,
            ) as bar:
                res = run_tuning(spec, study, runner_for(workers), on_trials=bar.update)
        except TuningError:
            if fresh and study.exists():  # nothing of a failed fresh tuning stays behind
                study.unlink()
                if not existed and out.is_dir() and not any(out.iterdir()):
                    out.rmdir()
            raise
        files = write_tuning(rd, study, res, args)
    print(short_summary(res))
    flat = flat_objective(res)
    if flat is not None:
        print(f"rapm tune: note: {flat}", file=sys.stderr)
    print(f"wrote {', '.join(files)} to {out}/ (study: {STUDY})")
    return 0


def flat_objective(res, rel: float = 1e-9) -> str | None:
    """A sentence when the objective did not change over the feasible candidates (to
    ``rel`` of its size): the "tuned" point is then whatever the optimiser met first
    (often the start point), not an optimum; None otherwise."""
    vals = [c.objective for c in res.history if c.feasible and math.isfinite(c.objective)]
    if len(vals) < 2:
        return None
    lo, hi = min(vals), max(vals)
    if hi - lo > rel * max(abs(lo), abs(hi), 1e-300):
        return None
    s = res.spec
    start = res.start is not None and res.start.params == res.best.params
    return (
        f"the objective {s.statistic} {s.objective} is flat: all {len(vals)} feasible "
        f"candidates gave {lo:.6g}; the tuned point "
        + ("is the start point" if start else "is the first one met")
        + f", not an optimum (do --params {','.join(s.params)} act on {s.objective}?)"
    )


def short_summary(res) -> str:
    from ..studies.tuning import SCALARS

    s = res.spec
    _, _, scale, unit = SCALARS[s.objective]
    opts = ", ".join(f"{k} = {v:.4g}" for k, v in res.best.params.items())
    best = res.best.objective * scale
    line = f"{s.base.controller}: {opts}; {s.statistic} {s.objective} {best:.4g} {unit}"
    if res.heldout is not None:
        line += f" (held-out {res.heldout.objective * scale:.4g})"
    if s.budget is not None:
        line += f"; {s.budget.metric} {res.best.budget:.4g} <= {res.limit:.4g}"
        if res.heldout is not None and math.isfinite(res.heldout_limit):
            from ..studies.tuning import within_budget

            ok = within_budget(res.heldout.budget, res.heldout_limit)
            line += f" (held-out {res.heldout.budget:.4g} vs {res.heldout_limit:.4g}: " + (
                "holds)" if ok else "EXCEEDED)"
            )
    return line


def write_tuning(rd, study: Path, res, args) -> list[str]:
    from dataclasses import replace

    from .. import __version__
    from ..plots.tuning import heldout_figure, history_figure, sensitivity_figure
    from ..results.output import provenance, write_json
    from ..studies.tune import experiment_toml
    from ..studies.tune_report import history_csv, report_md, sensitivity_csv
    from ..studies.tuning import SCALARS, platform_gain_note

    s = res.spec
    _, _, scale, unit = SCALARS[s.objective]
    cmd = "rapm tune " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else "rapm tune"
    tuned = replace(s.base, controller_options=res.tuned_options)
    header = (
        f"Tuned by rapm {__version__}: {cmd}\n"
        f"{s.statistic} {s.objective} over {s.seeds} draws of scenario {s.base.scenario.name}"
        + (f", budget {s.budget.text()}" if s.budget else "")
    )
    import shutil

    shutil.copyfile(study, rd.path(STUDY))  # the study goes in with the results
    rd.path("tuned.toml").write_text(experiment_toml(tuned, header))
    rd.path("history.csv").write_text(history_csv(res))
    rd.path("sensitivity.csv").write_text(sensitivity_csv(res))
    history_figure(res, rd.path("history.png"), scale, unit)
    if res.sensitivity:
        sensitivity_figure(res, rd.path("sensitivity.png"), scale, unit)
    if res.heldout is not None:
        heldout_figure(res, rd.path("heldout.png"), scale, unit)
    rd.path("report.md").write_text(report_md(res, cmd))
    write_json(
        rd.path("tune.json"),
        {
            "command": cmd,
            "experiment_file": str(args.experiment),
            "rapm_version": __version__,
            "settings": {**s.settings(), "workers": args.workers},
            "provenance": provenance(),
            **res.summary(),
            "flat_objective": flat_objective(res),
            "platform_gains": platform_gain_note(s.base.model or s.base.mechanism),
        },
    )
    return rd.commit()
