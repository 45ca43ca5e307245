"""``rapm identify``: joint friction (and inertial base parameters) from a log, or from
an excitation run on a simulated plant with known friction."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import ParameterError
from ._light import command_parser, preset_names

if TYPE_CHECKING:
    from ..mechanism import Mechanism
from ._figargs import add_figure_args, figure_options

#: The series of the torque figure, kept in torques.npz so ``rapm plot`` redraws it.
TORQUE_SERIES = ("t", "tau", "tau_predicted", "measured", "predicted")


def register(sub) -> None:
    p = command_parser(
        sub,
        "identify",
        description="With --log: read a CSV (header t,qa1..qan,tau1..taun; s, rad, N m) or "
        "NPZ log, identify each active joint's Coulomb and viscous friction by least squares "
        "on the task-space balance of eq. (1), and write identified.json, identified.toml "
        "(the mechanism with the identified friction, usable as the controllers' model) and "
        "torques.png into DIR. With --plant: run a documented sum-of-sines excitation "
        "(--excitation) under APD on a simulated plant whose friction is drawn by "
        "--scenario, identify from its log, and also write excitation_log.csv and "
        "report.json (estimates against the truth, and coordination-controller tracking "
        "with the nominal and identified model).",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--log", metavar="FILE", help="CSV or NPZ log to identify from")
    src.add_argument("--plant", choices=("rigid", "mujoco"), help="simulate an excitation run")
    p.add_argument(
        "--mechanism",
        default=None,
        help=f"{preset_names()} or a TOML path (required with --log; shang2009 with "
        "--plant; a point or a platform machine): the nominal model",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument(
        "--inertial", action="store_true", help="also identify the inertial base parameters"
    )
    p.add_argument(
        "--filter",
        default="butterworth",
        choices=("butterworth", "savgol"),
        help="differentiator (default: zero-phase Butterworth)",
    )
    p.add_argument(
        "--cutoff",
        type=float,
        default=None,
        help="Butterworth cut-off [Hz] (10; 20 with --excitation rich)",
    )
    p.add_argument("--window", type=float, default=0.1, help="Savitzky-Golay window [s] (0.1)")
    p.add_argument(
        "--deadband",
        type=float,
        default=None,
        help="drop samples with some |dqa_i| below this [rad/s] (0.05; 0.2 with --excitation rich)",
    )
    p.add_argument(
        "--no-parallel-filter",
        action="store_true",
        help="do not low-pass the torques and the regressor",
    )
    p.add_argument(
        "--torque-timing",
        default=None,
        choices=("sampled", "zoh"),
        help="'sampled': tau[k] is the torque at t[k] (default with --log); 'zoh': the "
        "command held from t[k] to t[k+1] (always used with --plant)",
    )
    p.add_argument(
        "--dt-tolerance",
        type=float,
        default=0.01,
        help="refuse sample intervals off the median by more than this (0.01)",
    )
    p.add_argument(
        "--scenario",
        default="friction",
        help="plant mismatch for --plant (rapm.simulation.scenario; default: friction)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the scenario's draws (0)")
    p.add_argument(
        "--torque-noise",
        type=float,
        default=0.0,
        help="--plant: Gaussian noise added to the logged torques [N m] (0)",
    )
    p.add_argument(
        "--no-compare", action="store_true", help="--plant: skip the tracking comparison"
    )
    p.add_argument(
        "--no-plausibility-check",
        action="store_true",
        help="do not compare the logged torques with the model's inverse dynamics on the "
        "logged motion (units, time shift) before fitting; only for a log you trust",
    )
    p.add_argument(
        "--excitation",
        default="default",
        choices=("default", "rich"),
        help="--plant: the excitation: 'default' (small and slow, enough for friction) or "
        "'rich' (larger, faster, optimised for the inertial base parameters, see "
        "docs/identification.md; implies --cutoff 20 --deadband 0.2 unless given)",
    )
    add_figure_args(p)
    p.set_defaults(func=run)


def _differentiator(args):
    from ..identify import Differentiator

    return Differentiator(method=args.filter, cutoff_hz=args.cutoff, window_s=args.window)


def _write_outputs(
    rd, mech: Mechanism, result, source: str, formats=("png",), dpi=150
) -> Mechanism:
    """identified.json, identified.toml, the torque figure and torques.npz into the
    staged result set ``rd``."""
    import io

    import numpy as np

    from ..identify import IdentificationError, apply_friction
    from ..model.loading import dumps
    from ..plots.identification import fig_torques
    from ..results.output import write_json

    doc = result.to_dict()
    doc["mechanism"] = mech.name
    if mech.task == "platform":
        from ..identify.platform import platform_units

        doc["task"] = "platform"
        doc["units"] = platform_units(mech, result)
        if result.base is not None:
            doc["inertial_base"]["units"] = "see units.inertial_constants (names as in them)"
    doc["source"] = source
    try:
        params = apply_friction(mech.params, result)
        if result.base is not None:
            doc["inertial_base"]["written_to_toml"] = True
    except IdentificationError as exc:
        if result.base is None:
            raise
        # the friction is still good; the inertia cannot be realised physically
        params = apply_friction(mech.params, result, inertia=False)
        doc["inertial_base"]["written_to_toml"] = False
        doc["inertial_base"]["why_not"] = str(exc)
        print(f"note: identified.toml keeps the nominal inertia: {exc}")
    write_json(rd.path("identified.json"), doc)
    params = params.replace(
        name=f"{mech.name}-identified",
        source=f"{mech.params.source}; friction identified by rapm identify from {source}",
    )
    header = (
        f"Mechanism '{mech.name}' with friction identified from {source}\n"
        f"by rapm identify ({result.differentiator}).\n"
        f"condition number {result.condition_number:.4g}, residual RMS "
        f"{result.residual_rms:.4g} N m"
    )
    rd.path("identified.toml").write_text(dumps(params, header=header))
    title = f"{mech.name}: {source}"
    fig_torques(result, rd.path("torques"), title, formats, dpi)
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        **{k: np.asarray(getattr(result, k)) for k in TORQUE_SERIES},
        residual_rms=np.float64(result.residual_rms),
        condition_number_scaled=np.float64(result.condition_number_scaled),
        title=np.array(title),
    )
    rd.path("torques.npz").write_bytes(buf.getvalue())
    return mech.with_params(params)


def _print_table(result, truth=None) -> None:
    print(f"{'parameter':<46} {'estimate':>11} {'stderr':>10}" + ("  truth" if truth else ""))
    for k, name in enumerate(result.names):
        line = f"{name:<46} {result.values[k]:11.5g} {result.stderr[k]:10.3g}"
        if truth is not None and name in truth:
            line += f"  {truth[name]:.5g}"
        print(line)
    print(
        f"condition number {result.condition_number:.4g} (column-normalised "
        f"{result.condition_number_scaled:.4g}); residual RMS {result.residual_rms:.4g} N m; "
        f"{result.samples_used} of {result.samples_total} samples used"
    )


def _finite(name: str, value, lo: float, lo_open: bool, hi: float = math.inf) -> None:
    ok = value is not None and math.isfinite(value) and value <= hi
    ok = ok and (value > lo if lo_open else value >= lo)
    if not ok:
        lo_txt = f"> {lo:g}" if lo_open else f">= {lo:g}"
        hi_txt = "" if hi == math.inf else f" and <= {hi:g}"
        raise ParameterError(name, value, f"must be a finite number {lo_txt}{hi_txt}")


def run(args) -> int:
    from ..results.writing import claim_output

    with claim_output(args.out) as rd:
        return _run(args, rd)


def _run(args, rd) -> int:
    from ..identify import identify_log, read_log
    from ..identify.excitation import identification_settings
    from ..mechanism import load_mechanism

    formats, dpi = figure_options(args)
    if args.log is not None and args.excitation != "default":
        raise ParameterError("--excitation", args.excitation, "applies to --plant only")
    settings = identification_settings(args.excitation)
    if args.cutoff is None:
        args.cutoff = settings["cutoff_hz"]
    if args.deadband is None:
        args.deadband = settings["deadband"]
    _finite("--cutoff", args.cutoff, 0.0, True)
    _finite("--window", args.window, 0.0, True)
    _finite("--deadband", args.deadband, 0.0, False)
    _finite("--dt-tolerance", args.dt_tolerance, 0.0, True, 1.0)
    _finite("--torque-noise", args.torque_noise, 0.0, False)
    if args.seed < 0:
        raise ParameterError("--seed", args.seed, "must be an integer >= 0")
    out = Path(args.out)
    d = _differentiator(args)
    if args.log is not None:
        if args.mechanism is None:
            raise ParameterError("--mechanism", None, "is required with --log")
        if args.no_compare or args.torque_noise:
            raise ParameterError(
                "--no-compare/--torque-noise", args.torque_noise, "apply to --plant only"
            )
        mech = load_mechanism(args.mechanism, task="any")
        _check_log_work(args.log)
        log = read_log(args.log, n=mech.n, dt_tolerance=args.dt_tolerance)
        result = identify_log(
            mech,
            log,
            differentiator=d,
            inertial=args.inertial,
            deadband=args.deadband,
            parallel=not args.no_parallel_filter,
            torque_timing=args.torque_timing or "sampled",
            plausibility=not args.no_plausibility_check,
        )
        _write_outputs(rd, mech, result, str(args.log), formats, dpi)
        files = rd.commit()
        _print_table(result)
        print(f"wrote {', '.join(files)} to {out}/")
        return 0

    from ..identify.closed_loop import run_plant_experiment
    from ..identify.logs import write_log
    from ..results.output import write_json
    from ..simulation.scenario import from_spec

    mech = load_mechanism(args.mechanism or "shang2009", task="any")
    if mech.task == "platform" and args.excitation != "default":
        raise ParameterError(
            "--excitation",
            args.excitation,
            "a platform machine has the default excitation only so far",
        )
    if mech.task == "platform" and args.plant != "rigid":
        raise ParameterError(
            "--plant", args.plant, "a platform machine runs on the rigid plant only so far"
        )
    scenario = from_spec(args.scenario)
    exp = run_plant_experiment(
        mech,
        args.plant,
        scenario,
        args.seed,
        excitation=args.excitation,
        torque_noise=args.torque_noise,
        inertial=args.inertial,
        differentiator=d,
        compare_tracking=not args.no_compare,
        deadband=args.deadband,
        torque_timing=args.torque_timing or "zoh",
    )
    src = f"{args.plant} plant, scenario {scenario.name}, seed {args.seed}"
    _write_outputs(rd, mech, exp.result, src, formats, dpi)
    write_log(rd.path("excitation_log.csv"), exp.log.t, exp.log.qa, exp.log.tau)
    report = {
        "plant": args.plant,
        "excitation_name": args.excitation,
        "scenario": scenario.settings(),
        "seed": args.seed,
        "torque_noise_Nm": args.torque_noise,
        "excitation": exp.excitation.settings(),
        "estimates_vs_truth": exp.comparison(),
        "tracking_trajectory": exp.tracking_trajectory,
        "tracking_coordination_pinv": exp.tracking,
    }
    write_json(rd.path("report.json"), report)
    files = rd.commit()
    n = mech.n
    truth = {f"coulomb{i + 1}": exp.truth_coulomb[i] for i in range(n)}
    truth |= {f"viscous{i + 1}": exp.truth_viscous[i] for i in range(n)}
    _print_table(exp.result, truth)
    c = exp.comparison()
    print(f"largest friction error {c['max_abs_error_percent']:.2f} % of the true value")
    if "inertial_base" in c:
        ib = c["inertial_base"]
        print(
            "inertial base parameters, error against the true plant [%]: "
            + ", ".join(f"{e:+.2f}" for e in ib["error_percent"])
        )
    if exp.tracking:
        tr = exp.tracking_trajectory
        circle = (
            f"the circle about ({tr['center'][0]:g}, {tr['center'][1]:g}) m, r = {tr['radius']:g} m"
        )
        for k, v in exp.tracking.items():
            print(
                f"coordination (S+) on {circle}, {k} model, t >= "
                f"{v['window_start_s']:g} s: RMS task error "
                f"{v['rms_task_error_m'] * 1e6:.2f} um, RMS joint errors "
                + ", ".join(f"{e * 1e3:.4f}" for e in v["rms_tracking_error_rad"])
                + " mrad"
            )
    print(f"wrote {', '.join(files)} to {out}/")
    return 0


def _check_log_work(path) -> None:
    """A log's parsing memory and time grow with its size: refuse the absurd first."""
    import os

    from ..experiments.budget import Estimate, check
    from ..files import check_input_path

    size = os.stat(check_input_path(path, "--log")).st_size
    check("--log", str(path), Estimate(seconds=size / 2e6, bytes=40.0 * size))
