"""``rapm reproduce``: the paper's experiment, its figures and the numbers it never printed."""

from __future__ import annotations

from pathlib import Path

from ..errors import ParameterError
from ._figargs import add_figure_args, figure_options
from ._light import SCENARIO_PARTS, command_parser


def register(sub) -> None:
    p = command_parser(
        sub,
        "reproduce",
        description="Runs APD (eq. 24), coordination with eps_e = S^T eps_a (eq. 8) and with "
        "eps_e = S^+ eps_a on the paper's 0.2 m/s circle at T_s = 2 ms (a platform machine: "
        "on its own circle about its home pose), writes fig3-6.png (a platform: and fig7, "
        "its angle), results.npz, metrics.json and metrics.md into DIR, and prints the "
        "table.",
    )
    p.add_argument("--out", default="results", help="output folder (default: results)")
    p.add_argument(
        "--scenario",
        default="ideal",
        help="ideal | realistic | realistic-PART | comma list of "
        f"{', '.join(SCENARIO_PARTS)} (default: ideal)",
    )
    p.add_argument("--plant", default="rigid", choices=("rigid", "mujoco"))
    p.add_argument("--seed", type=int, default=0, help="seed of the scenario's draws (0)")
    p.add_argument("--sample-time", type=float, default=0.002, help="T_s [s] (0.002)")
    p.add_argument("--mechanism", default="shang2009", help="preset or TOML (shang2009)")
    p.add_argument(
        "--ramp",
        type=float,
        default=0.0,
        metavar="SECONDS",
        help="start the circle with a smooth speed ramp of this length instead of the "
        "printed velocity step (0)",
    )
    p.add_argument(
        "--phi-amplitude",
        type=float,
        default=0.0,
        metavar="RAD",
        help="a platform machine only: swing its angle by this much [rad] once per "
        "revolution of its circle (0: held at the home pose's)",
    )
    p.add_argument(
        "--fair",
        action="store_true",
        help="add coordination_pinv_fair: P and Kd scaled down until its peak torque is no "
        "larger than APD's (the paper's fairness rule)",
    )
    p.add_argument(
        "--seeds",
        type=int,
        default=0,
        metavar="N",
        help="also summarise N plant draws (seeds 0..N-1) of the scenario",
    )
    p.add_argument(
        "--no-ablation", action="store_true", help="skip the one-effect-at-a-time ablation"
    )
    add_figure_args(p)
    p.set_defaults(func=run)


def check_work(args):
    """The estimated time and memory of ``rapm reproduce`` with ``args``, refused if it
    exceeds the limits (:mod:`rapm.experiments.budget`)."""
    from ..experiments.budget import check, runs_estimate, samples
    from ..simulation.scenario import PARTS
    from ..studies.reproduce import PAPER_CONTROLLERS

    n_runs = len(PAPER_CONTROLLERS) * (1 + (0 if args.no_ablation else len(PARTS) + 1))
    n_runs += 14 if args.fair else 0  # the fairness bisection
    steps = samples(1.4, args.sample_time)
    engine = "mujoco" if args.plant == "mujoco" else "fast"
    main = runs_estimate(n_runs, steps, engine=engine, kept=n_runs)
    check("--sample-time", args.sample_time, main)
    study = runs_estimate(
        args.seeds * len(PAPER_CONTROLLERS), steps, engine=engine, records=args.seeds * 3
    )
    check("--seeds", args.seeds, main + study)
    return n_runs, steps


def run(args) -> int:
    from ..results.writing import claim_output

    with claim_output(args.out) as rd:
        return _run(args, rd)


def _run(args, rd) -> int:
    from ..results.report import ablation_table, fairness_notes, metrics_table, platform_table
    from ..results.writing import write_result_set
    from ..simulation.scenario import PARTS, from_spec
    from ..studies.reproduce import PAPER_CONTROLLERS, reproduce, seed_study, seed_table
    from ..studies.tuning import platform_gain_note
    from ._progress import progress

    formats, dpi = figure_options(args)
    scenario = from_spec(args.scenario)
    if not (args.ramp >= 0 and args.ramp < 1.4):
        raise ParameterError("--ramp", args.ramp, "must be in [0, 1.4) s")
    if args.seeds < 0:
        raise ParameterError("--seeds", args.seeds, "must be an integer >= 0")
    if not (0 < args.sample_time <= 0.1):
        raise ParameterError("--sample-time", args.sample_time, "must be in (0, 0.1] s")
    if args.seed < 0:
        raise ParameterError("--seed", args.seed, "must be an integer >= 0")
    from ..mechanism import load_mechanism
    from ..studies.reproduce import study_circle

    model = load_mechanism(args.mechanism, task="any")
    try:  # a swing on a point machine, or one out of reach: refused before any run
        circle = study_circle(model, args.sample_time, args.ramp, args.phi_amplitude)
    except ParameterError as exc:
        if exc.field == "phi_amplitude":
            raise ParameterError("--phi-amplitude", args.phi_amplitude, exc.allowed) from None
        raise
    check_work(args)
    n_runs = len(PAPER_CONTROLLERS) * (1 + (0 if args.no_ablation else len(PARTS) + 1))
    steps = round(1.4 / args.sample_time) + 1
    with progress(n_runs * steps, "reproduce", "sample") as update:
        rep = reproduce(
            scenario,
            plant=args.plant,
            seed=args.seed,
            sample_time=args.sample_time,
            mechanism=args.mechanism,
            ablation=not args.no_ablation,
            progress=update,
            ramp=args.ramp,
            fair=args.fair,
            phi_amplitude=args.phi_amplitude,
        )
    platform = model.task_dim == 3
    where = (
        f"its circle about home {[round(float(v), 4) for v in circle.center]} "
        f"(r = {circle.radius:g} m, {circle.speed:g} m/s"
        + (f", φ swing ±{args.phi_amplitude:g} rad" if args.phi_amplitude else ", φ held")
        + ")"
        if platform
        else "paper circle 0.2 m/s"
    )
    title = (
        f"{args.mechanism}, {where}"
        + (f" (ramp {args.ramp:g} s)" if args.ramp else "")
        + f", T_s = {args.sample_time * 1e3:g} ms, "
        f"scenario {scenario.name}, plant {args.plant}, seed {args.seed}"
    )
    md = [
        f"# Reproduction: {title}",
        "",
        "Whole run (0–1.4 s); values per joint separated by '/':",
        "",
        metrics_table(rep.metrics),
        "",
        f"After the start-up transient (t ≥ {rep.experiment['steady_state_after_s']} s):",
        "",
        metrics_table(rep.steady),
    ]
    if platform:
        md += [
            "",
            "The platform's position and orientation errors apart (t ≥ "
            f"{rep.experiment['steady_state_after_s']} s; whole run in brackets):",
            "",
            platform_table(rep.steady, rep.metrics),
            "",
            platform_gain_note(args.mechanism),
        ]
    md += [
        "",
        "Torque used, against APD (the paper's fairness rule):",
        *fairness_notes(rep.metrics),
    ]
    fair = rep.experiment["controllers"].get("coordination_pinv_fair")
    if fair:
        md.append(
            f"- coordination_pinv_fair: P = {fair['P']:.4g}, Kd = {fair['Kd']:.4g} (the paper's "
            f"gains × {fair['gain_scale']:.3f}), R = {fair['R']:g}: the largest scale whose "
            "peak torque is no larger than APD's on this plant."
        )
    if rep.ablation:
        md += [
            "",
            "Ablation: the ideal plant with one realistic effect at a time (same seed):",
            "",
            ablation_table(rep.ablation),
        ]
    study = None
    if args.seeds:
        with progress(args.seeds * len(PAPER_CONTROLLERS), "seeds", "run") as update:
            study = seed_study(
                scenario,
                args.seeds,
                plant=args.plant,
                sample_time=args.sample_time,
                mechanism=args.mechanism,
                progress=update,
                ramp=args.ramp,
                phi_amplitude=args.phi_amplitude,
            )
        md += ["", f"Seed study, scenario {scenario.name}:", "", seed_table(study)]
    text = "\n".join(md) + "\n"
    out = Path(args.out)
    files = write_result_set(
        rd,
        rep.runs,
        {**rep.experiment, "title": title},
        {
            "controllers": rep.metrics,
            "controllers_steady_state": rep.steady,
            "ablation": rep.ablation,
            "seed_study": study,
        },
        text,
        formats,
        dpi,
    )
    print(text)
    print(f"wrote {', '.join(files)} to {out}/")
    return 0
