"""``rapm simulate EXPERIMENT.toml``: one controller, one plant, one trajectory."""

from __future__ import annotations

from pathlib import Path

from ._figargs import add_figure_args, figure_options
from ._light import command_parser

STEADY_AFTER = 0.3


def register(sub) -> None:
    p = command_parser(
        sub,
        "simulate",
        description="Runs the experiment of FILE ([experiment] mechanism, duration, "
        "sample_time, scenario, seed, plant; [trajectory] kind and parameters; [controller] "
        "kind (apd, coordination, computed_torque, pd, an installed law's name, or "
        "'package.module:ClassName') and its parameters) and writes "
        "fig3-5.png, results.npz, metrics.json and metrics.md into DIR.",
    )
    p.add_argument("experiment", help="experiment TOML file (see examples/)")
    p.add_argument("--out", default="results", help="output folder (default: results)")
    p.add_argument(
        "--fair",
        action="store_true",
        help="apply the paper's fairness rule: scale the law's gains (--fair-params) down "
        "together until its peak torque is no larger than the reference's on the same plant",
    )
    p.add_argument(
        "--fair-params",
        default=None,
        metavar="NAMES",
        help="comma-separated gains to scale with --fair (default: the law's fair_gains)",
    )
    p.add_argument(
        "--fair-reference",
        default="apd",
        help="the reference run of --fair (default: apd, APD at the paper's gains)",
    )
    add_figure_args(p)
    p.set_defaults(func=run_cmd)


def _fair(args, exp, model):
    """``(experiment, notes)``: ``exp`` with its gains scaled by the fairness rule."""
    from dataclasses import replace

    from ..control.registry import resolve
    from ..errors import ParameterError
    from ..studies.fair import match_peak_torque, reference_run

    if args.fair_params:
        names = [n.strip() for n in args.fair_params.split(",") if n.strip()]
    else:
        names = list(getattr(resolve(exp.controller), "fair_gains", ()))
        if not names:
            raise ParameterError(
                "--fair-params",
                None,
                f"'{exp.controller}' declares no fair_gains: name the gains to scale",
            )
    ref, peak = reference_run(exp, args.fair_reference, model)
    scale, opts = match_peak_torque(exp, names, peak, model, max_scale=FAIR_MAX_SCALE)
    notes = {
        "rule": f"peak torque <= {args.fair_reference}'s ({peak:.4g} N m) on the same plant, "
        f"gains scaled down or up (at most x{FAIR_MAX_SCALE:g}) to the largest that holds",
        "reference": args.fair_reference,
        "reference_run": f"reference_{args.fair_reference}",
        "peak_limit_Nm": peak,
        "scaled": names,
        "gain_scale": scale,
        "direction": "raised" if scale > 1 else ("kept" if scale == 1 else "lowered"),
    }
    return replace(exp, controller_options=opts), notes, ref


#: How far ``--fair`` may raise a law's gains (a law far below its share: x64).
FAIR_MAX_SCALE = 64.0


def run_cmd(args) -> int:
    from ..results.writing import claim_output

    with claim_output(args.out) as rd:
        return _run(args, rd)


def _run(args, rd) -> int:
    from ..errors import ParameterError
    from ..experiments.run import load_experiment, run
    from ..mechanism import load_mechanism
    from ..results.report import metrics_table
    from ..results.writing import write_result_set
    from ..simulation.result import metrics
    from ._progress import progress

    formats, dpi = figure_options(args)
    exp = load_experiment(args.experiment)  # checks the work too
    model = load_mechanism(exp.model or exp.mechanism, task="any")
    if args.fair and model.task != "point":
        raise ParameterError("--fair", True, "is for point machines only so far")
    fair = ref = None
    if args.fair:
        exp, fair, ref = _fair(args, exp, model)
    T = exp.duration or exp.trajectory.duration
    with progress(round(T / exp.sample_time) + 1, "simulate", "sample") as update:
        r = run(exp, model, progress=update)
    name = r.controller
    P = model.P if model.task == "point" else None  # the internal torque: point machines
    m = metrics(r, P)
    ms = metrics(r, P, after=STEADY_AFTER)
    runs, mets, steady = {name: r}, {name: m}, {name: ms}
    if ref is not None:  # the baseline of the fairness rule, in the same output
        key = fair["reference_run"]
        runs[key] = ref
        mets[key] = metrics(ref, P)
        steady[key] = metrics(ref, P, after=STEADY_AFTER)
    title = (
        f"{Path(args.experiment).name}: {exp.mechanism}, {exp.trajectory.kind}, {name}, "
        f"T_s = {exp.sample_time * 1e3:g} ms, scenario {exp.scenario.name}, "
        f"plant {exp.plant}, seed {exp.seed}"
    )
    text = (
        "\n".join(
            [
                f"# {title}",
                "",
                metrics_table(mets),
                "",
                f"After t ≥ {STEADY_AFTER} s:",
                "",
                metrics_table(steady),
                "",
                *(
                    [
                        "Orientation error (platform angle phi, wrapped): RMS "
                        f"{m['rms_orientation_error_rad'] * 1e3:.3g} mrad, max "
                        f"{m['max_orientation_error_rad'] * 1e3:.3g} mrad (whole run); RMS "
                        f"{ms['rms_orientation_error_rad'] * 1e3:.3g} mrad, max "
                        f"{ms['max_orientation_error_rad'] * 1e3:.3g} mrad (t ≥ {STEADY_AFTER} s)"
                        "; the task error columns are the position's.",
                        "",
                    ]
                    if "rms_orientation_error_rad" in m and "rms_orientation_error_rad" in ms
                    else []
                ),
                f"Verdict: {m['verdict']} (whole run); {ms['verdict']} (t ≥ {STEADY_AFTER} s).",
                "",
                *([f"UNSTABLE: {r.failure}"] if not r.stable else []),
                *(
                    [
                        f"Fairness rule: {fair['rule']}: {', '.join(fair['scaled'])} "
                        f"{fair['direction']} (x{fair['gain_scale']:.4g}); the baseline is the "
                        f"row {fair['reference_run']}."
                    ]
                    if fair
                    else []
                ),
            ]
        )
        + "\n"
    )
    files = write_result_set(
        rd,
        runs,
        {
            **r.settings["experiment"],
            "title": title,
            "controller_settings": r.settings["controller"],
        },
        {
            "controllers": mets,
            "controllers_steady_state": steady,
            **({"fair": fair} if fair else {}),
        },
        text,
        formats,
        dpi,
    )
    print(text)
    print(f"wrote {', '.join(files)} to {args.out}/")
    return 0 if r.stable else 1
