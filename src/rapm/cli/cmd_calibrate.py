"""``rapm calibrate``: kinematic calibration from the encoders' inconsistency (and
external points), from a log or on simulated machines against their truth."""

from __future__ import annotations

import argparse

from ._light import command_parser


def register(sub) -> None:
    p = command_parser(
        sub,
        "calibrate",
        description="With --log: read a CSV/NPZ log (t,qa1..qan[,tau..]; only t and qa are "
        "used), fit the geometry that makes the n encoders consistent (and, with --points "
        "t,x,y,sigma, matches the measured end-effector positions), and write "
        "calibrated.toml, calibration.json (parameters, standard errors, the unidentifiable "
        "combinations, residuals before/after) and inconsistency.png into DIR. With "
        "--plant: do the same on simulated machines of --scenario (seeds --seed.. "
        "--seed+N-1) against their known truth; --close-loop then reruns the paper's "
        "experiment with the calibrated models. See docs/calibration.md.",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--log", metavar="LOG", help="CSV or NPZ encoder log")
    src.add_argument("--plant", choices=("rigid", "mujoco"), help="simulate the machine")
    p.add_argument(
        "--points",
        metavar="CSV",
        help="--log: external points t,x,y,sigma (a platform: its frame's origin, and "
        "optionally its angle in columns phi,sigma_phi [rad])",
    )
    p.add_argument(
        "--mechanism",
        default=None,
        help="the nominal model: a preset name or TOML (required with --log; shang2009)",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument(
        "--min-step",
        type=float,
        default=None,
        help="keep a log sample as a pose when some encoder moved this far [rad] (2e-3)",
    )
    p.add_argument(
        "--encoder-sigma",
        type=float,
        default=None,
        help="encoder noise std [rad] (default: estimated from the residual)",
    )
    p.add_argument("--scenario", default=None, help="--plant: plant mismatch (realistic)")
    p.add_argument("--seed", type=int, default=None, help="--plant: first seed (0)")
    p.add_argument("--seeds", type=int, default=None, help="--plant: number of machines (1)")
    p.add_argument(
        "--point-count",
        type=int,
        default=None,
        help="--plant: simulated external points per machine (10; 0: none)",
    )
    p.add_argument(
        "--point-sigma",
        type=float,
        default=None,
        help="--plant: their standard uncertainty per coordinate [m] (20e-6, an estimate)",
    )
    p.add_argument(
        "--close-loop",
        action="store_true",
        help="--plant: rerun the paper's experiment (APD, S^+ coordination) on each machine "
        "with the nominal, self-calibrated and point-calibrated models",
    )
    p.add_argument(
        "--periods",
        type=int,
        default=None,
        help="--plant: periods of the 5 s calibration excitation after its 1 s ramp (2)",
    )
    p.add_argument(
        "--loop-models",
        default=None,
        help="--close-loop: which controllers' models to run (nominal,self,points)",
    )
    p.add_argument("--workers", type=int, default=None, help="--close-loop: batch workers")
    from ._figargs import add_style_arg

    add_style_arg(p)
    p.set_defaults(func=run)


#: Options of the simulated machines (--plant), refused with --log; their defaults.
PLANT_DEFAULTS = {
    "scenario": "realistic",
    "seed": 0,
    "seeds": 1,
    "point_count": 10,
    "point_sigma": 20e-6,
    "periods": 2,
    "loop_models": "nominal,self,points",
}
PLANT_ONLY = (*PLANT_DEFAULTS, "close_loop", "workers")


def run(args: argparse.Namespace) -> int:
    import math
    from pathlib import Path

    from ..errors import ParameterError

    for opt in ("min_step", "encoder_sigma", "point_sigma"):
        v = getattr(args, opt)
        if v is not None and not math.isfinite(v):
            raise ParameterError("--" + opt.replace("_", "-"), v, "must be a finite number")
    if args.workers is not None and not 1 <= args.workers <= 256:
        raise ParameterError("--workers", args.workers, "must be an integer in [1, 256]")
    if args.min_step is not None and not args.min_step > 0:
        raise ParameterError("--min-step", args.min_step, "must be > 0 [rad]")
    if args.encoder_sigma is not None and not args.encoder_sigma > 0:
        raise ParameterError("--encoder-sigma", args.encoder_sigma, "must be > 0 [rad]")
    out = Path(args.out)
    if args.log is not None:
        if args.mechanism is None:
            raise ParameterError("--mechanism", None, "is required with --log")
        for opt in PLANT_ONLY:
            v = getattr(args, opt)
            if v is not None and v is not False:
                raise ParameterError(
                    "--" + opt.replace("_", "-"), v, "applies to --plant only (not with --log)"
                )
        return _run_log(args, out)
    if args.points is not None:
        raise ParameterError("--points", args.points, "applies to --log only")
    if not args.close_loop:
        for opt in ("loop_models", "workers"):
            v = getattr(args, opt)
            if v is not None:
                raise ParameterError(
                    "--" + opt.replace("_", "-"), v, "applies with --close-loop only"
                )
    for opt, default in PLANT_DEFAULTS.items():
        if getattr(args, opt) is None:
            setattr(args, opt, default)
    if args.seeds < 1 or args.seed < 0:
        raise ParameterError("--seeds/--seed", (args.seeds, args.seed), "must be >= 1 / >= 0")
    models = [m.strip() for m in args.loop_models.split(",") if m.strip()]
    if not models or any(m not in ("nominal", "self", "points") for m in models):
        raise ParameterError(
            "--loop-models", args.loop_models, "a comma list of nominal,self,points"
        )
    args.loop_models = models
    if args.periods < 1:
        raise ParameterError("--periods", args.periods, "must be an integer >= 1")
    if not (args.point_count == 0 or 2 <= args.point_count <= MAX_POINTS):
        raise ParameterError(
            "--point-count",
            args.point_count,
            f"must be 0 (none) or an integer in [2, {MAX_POINTS}] (one point cannot fix the "
            "frame's rotation)",
        )
    if not args.point_sigma > 0:
        raise ParameterError("--point-sigma", args.point_sigma, "must be > 0 [m]")
    check_plant_work(args)
    return _run_plant(args, out)


#: Simulated external points per machine, at most (they share one 5 s period).
MAX_POINTS = 1000


def check_plant_work(args):
    """Refuse (:mod:`rapm.experiments.budget`) a simulated calibration too large to finish:
    per machine the excitation (1 s ramp + 5 s per period at 2 ms, on the Python loop or
    MuJoCo) and its fit, counted as one run on the Python loop, and with --close-loop two
    paper runs per model."""
    from ..calibration.design import F0, RAMP
    from ..experiments.budget import check, runs_estimate, samples

    engine = "mujoco" if args.plant == "mujoco" else "python"
    n = samples(RAMP + args.periods / F0, 0.002)
    est = runs_estimate(args.seeds, n, engine=engine, kept=1, workers=1)
    if args.close_loop:
        loops = runs_estimate(
            2 * len(args.loop_models) * args.seeds,
            samples(1.4, 0.002),
            engine="mujoco" if args.plant == "mujoco" else "fast",
            workers=args.workers,
        )
        est = est + loops
    field = "--seeds x --periods" + (" (--close-loop)" if args.close_loop else "")
    return check(field, f"{args.seeds} x {args.periods}", est)


def _min_step(args):
    from ..calibration.data import DEFAULT_MIN_STEP

    return DEFAULT_MIN_STEP if args.min_step is None else args.min_step


def _write_calibration(
    res,
    lc,
    name: str,
    title: str,
    header: str,
    extra: dict,
    figure: bool = True,
    json_name: str | None = None,
    figure_name: str | None = None,
) -> None:
    from ..model.loading import dumps
    from ..plots.calibration import fig_inconsistency
    from ..results.output import atomic_write_text, provenance, write_json

    atomic_write_text(res.path(f"{name}.toml"), dumps(lc.calibration.calibrated, header=header))
    write_json(
        res.path(json_name or f"{name}.json"),
        {**lc.to_dict(), **extra, "provenance": provenance()},
    )
    if not figure:
        return
    fig_inconsistency(
        lc.log.t,
        lc.inconsistency_before,
        lc.inconsistency_after,
        res.path(figure_name or f"{name}_inconsistency.png"),
        title=title,
    )


def _summary_line(lc) -> str:
    c = lc.calibration
    d = lc.to_dict()["rms_inconsistency_along_log_rad"]
    s = (
        f"{c.poses} poses, rank {c.identifiable.shape[1]} of {c.theta.size} "
        f"(cond {c.condition_number:.3g}); RMS inconsistency {d['before']:.3e} -> "
        f"{d['after']:.3e} rad"
    )
    if c.points:
        s += (
            f"; {c.points} points: RMS error {c.rms_point_error_before:.3e} -> "
            f"{c.rms_point_error_after:.3e} m"
        )
    return s


def _run_log(args, out) -> int:
    from ..calibration.data import read_encoder_log, read_points
    from ..calibration.pipeline import calibrate_log
    from ..mechanism import load_mechanism
    from ..results.output import ResultDir

    mech = load_mechanism(args.mechanism, task="any")
    if mech.task == "platform":
        return _run_platform_log(args, out, mech)
    log = read_encoder_log(args.log, mech.n)
    pts = read_points(args.points, log) if args.points else None
    header = (
        f"Mechanism '{mech.name}' with its geometry calibrated by rapm calibrate from "
        f"{args.log}" + (f" and {args.points}" if args.points else "")
    )
    with ResultDir(out) as res:  # checked and locked before the fit
        lc = calibrate_log(mech, log, pts, _min_step(args), args.encoder_sigma)
        settings = {
            "mechanism": args.mechanism,
            "log": args.log,
            "points": args.points,
            "min_step_rad": _min_step(args),
            "encoder_sigma": args.encoder_sigma,
        }
        _write_calibration(
            res,
            lc,
            "calibrated",
            str(args.log),
            header,
            {"settings": settings},
            json_name="calibration.json",
            figure_name="inconsistency.png",
        )
        res.commit()  # the files under their final names: the manifest lists them
    print(_summary_line(lc))
    print(
        f"wrote {out / 'calibrated.toml'}, {out / 'calibration.json'}, {out / 'inconsistency.png'}"
    )
    return 0


def _run_platform_log(args, out, mech) -> int:
    """``--log`` on a platform machine, with optional ``--points`` (t,x,y,sigma and
    optionally phi,sigma_phi; docs/calibration.md, "Platform machines")."""
    from ..calibration.data import read_encoder_log
    from ..calibration.platform_log import calibrate_platform_log, read_pose_points
    from ..results.output import ResultDir

    log = read_encoder_log(args.log, mech.n)
    pts = read_pose_points(args.points, log) if args.points else None
    kept = {None: "encoders only", "position": "positions measured", "pose": "poses measured"}
    what = kept[None if pts is None else pts.measured]
    header = (
        f"Platform machine '{mech.name}' with its geometry calibrated by rapm calibrate "
        f"from {args.log}"
        + (f" and {args.points}" if args.points else "")
        + f" ({what}: the unidentifiable combinations stay at the nominal values)"
    )
    with ResultDir(out) as res:
        lc = calibrate_platform_log(mech, log, _min_step(args), args.encoder_sigma, pts)
        settings = {
            "mechanism": args.mechanism,
            "log": args.log,
            "points": args.points,
            "min_step": _min_step(args),
            "encoder_sigma": args.encoder_sigma,
        }
        _write_calibration(
            res,
            lc,
            "calibrated",
            str(args.log),
            header,
            {"settings": settings},
            json_name="calibration.json",
            figure_name="inconsistency.png",
        )
        res.commit()
    c = lc.calibration
    d = lc.to_dict()["rms_inconsistency_along_log"]
    print(
        f"{c.poses} poses, rank {c.rank} of {c.theta.size}, null space "
        f"{c.unidentifiable.shape[1]} (derived gauge {c.gauge_derived}); RMS inconsistency "
        f"{d['before']:.3e} -> {d['after']:.3e} (rad or m)"
    )
    print(
        f"wrote {out / 'calibrated.toml'}, {out / 'calibration.json'}, {out / 'inconsistency.png'}"
    )
    return 0


def _run_plant(args, out) -> int:
    from ..mechanism import load_mechanism
    from ..results.output import ResultDir
    from ..simulation.scenario import from_spec

    name = args.mechanism or "shang2009"
    nominal = load_mechanism(name, task="any")
    scenario = from_spec(args.scenario)
    if nominal.task == "platform":
        return _run_platform_plant(args, out, name, nominal, scenario)
    seeds = list(range(args.seed, args.seed + args.seeds))
    settings = {
        "mechanism": name,
        "plant": args.plant,
        "scenario": scenario.settings(),
        "seeds": seeds,
        "point_count": args.point_count,
        "point_sigma_m": args.point_sigma,
        "min_step_rad": _min_step(args),
        "loop_models": args.loop_models,
    }
    res = ResultDir(out)  # checked and locked before the first machine is simulated
    try:
        return _plant_study(args, out, res, name, nominal, scenario, settings)
    finally:
        res.close()


def _run_platform_plant(args, out, name, nominal, scenario) -> int:
    """``--plant rigid`` on a platform machine: per seed, the pose excitation under APD on
    the scenario's true machine, calibrated from the encoders alone and with simulated
    pose measurements, against the truth (docs/calibration.md, section 6)."""
    from ..calibration.platform_study import simulated_platform_study
    from ..errors import ParameterError
    from ..model.loading import dumps
    from ..results.output import ResultDir, atomic_write_text, provenance, write_json

    if args.plant != "rigid":
        raise ParameterError(
            "--plant", args.plant, "a platform machine: the rigid plant only so far"
        )
    if args.close_loop:
        raise ParameterError(
            "--close-loop", True, "takes point machines only so far (not a platform machine)"
        )
    settings = {
        "mechanism": name,
        "plant": args.plant,
        "scenario": scenario.settings(),
        "seeds": list(range(args.seed, args.seed + args.seeds)),
        "point_count": args.point_count,
        "point_sigma_m": args.point_sigma,
        "periods": args.periods,
    }
    with ResultDir(out) as res:
        reports = []
        for seed in settings["seeds"]:
            o = simulated_platform_study(
                name, scenario, seed, args.periods, args.point_count, args.point_sigma
            )
            settings["excitation"] = o["excitation"].settings()
            entry = {"seed": seed, **o["report"], "self": o["self"].to_dict()}
            atomic_write_text(
                res.path(f"calibrated_seed{seed}_self.toml"),
                dumps(o["self"].calibration.calibrated, header=f"{name}, seed {seed}: encoders"),
            )
            if o["points"] is not None:
                entry["with_points"] = o["points"].to_dict()
                atomic_write_text(
                    res.path(f"calibrated_seed{seed}_points.toml"),
                    dumps(
                        o["points"].calibration.calibrated,
                        header=f"{name}, seed {seed}: encoders and measured poses",
                    ),
                )
            reports.append(entry)
            rep = o["report"]
            line = (
                f"seed {seed}: encoders: null space {o['self'].calibration.unidentifiable.shape[1]}"
                f" (derived {o['self'].calibration.gauge_derived}), held-out inconsistency "
                f"{rep['self_inconsistency_rms']['nominal']:.3e} -> "
                f"{rep['self_inconsistency_rms']['calibrated']:.3e}"
            )
            if o["points"] is not None:
                pc = rep["points_calibrated"]
                line += (
                    f"; with {rep['points']} poses: held-out pose error "
                    f"{rep['nominal']['position_rms_m'] * 1e3:.4f} mm, "
                    f"{rep['nominal']['angle_rms_rad'] * 1e3:.4f} mrad -> "
                    f"{pc['position_rms_m'] * 1e3:.4f} mm, {pc['angle_rms_rad'] * 1e3:.4f} mrad"
                )
            print(line)
        write_json(
            res.path("study.json"),
            {"settings": settings, "machines": reports, "provenance": provenance()},
        )
        files = res.commit()
    print(f"wrote {', '.join(files)} to {out}/")
    return 0


def _plant_study(args, out, res, name, nominal, scenario, settings) -> int:
    import numpy as np

    from ..calibration import geometry as geo
    from ..calibration.design import calibration_excitation
    from ..calibration.study import (
        calibrate_machine,
        closed_loop,
        coverage_summary,
        plant_refusal,
    )
    from ..identify.logs import write_log
    from ..plots.calibration import fig_parameter_errors
    from ..results.output import provenance, write_json

    excitation = calibration_excitation(nominal, periods=args.periods)
    settings["excitation"] = excitation.settings()
    reports, files, skipped = [], {}, {}
    # --seeds counts machines the plant can simulate: with MuJoCo, some friction draws
    # are too stiff for its explicit RK4 at the default step (recorded, not hidden)
    usable, seed = [], args.seed
    while len(usable) < args.seeds and seed < args.seed + 10 * args.seeds:
        why = plant_refusal(args.plant, name, scenario, seed)
        if why is None:
            usable.append(seed)
        else:
            skipped[seed] = why
        seed += 1
    seeds = usable
    settings["seeds"] = seeds
    settings["skipped_seeds"] = skipped
    for s_, why in skipped.items():
        print(f"seed {s_} skipped: the {args.plant} plant refuses it: {why}")
    staged = {}  # the calibrated files, read by the closed loop before the commit
    for j, seed in enumerate(seeds):
        r = calibrate_machine(
            name, scenario, seed, args.plant, args.point_count, args.point_sigma, excitation
        )
        rep = r["report"]
        reports.append(rep)
        tag = f"seed{seed}"
        hdr = f"{name}: {args.plant} plant, scenario {scenario.name}, seed {seed}"
        models = {"nominal": None}
        for key in ("self", "points"):
            if key not in r:
                continue
            lc = r[key]
            fname = f"{tag}_{key}"
            _write_calibration(
                res,
                lc,
                fname,
                f"{hdr} ({key})",
                f"{hdr}: calibrated ({key}) by rapm calibrate",
                {"truth": rep[key]["truth"], "settings": settings},
                figure=j == 0,
            )
            models[key] = str((out / f"{fname}.toml").resolve())
            staged[models[key]] = str(res.path(f"{fname}.toml"))
            print(f"seed {seed} {key:6s}: {_summary_line(lc)}")
            if j > 0:  # figures of the first machine only (the rest: JSON)
                continue
            tr = rep[key]["truth"]
            t0 = np.asarray(lc.calibration.theta0)
            t_true = np.asarray(tr["true_parameters"])
            fig_parameter_errors(
                geo.names(nominal.n),
                t0 - t_true,
                np.asarray(tr["parameter_errors_after_gauge"]),
                lc.calibration.stderr,
                res.path(f"{fname}_parameter_errors.png"),
                title=f"{hdr} ({key}; the truth moved along the gauge)"
                if key == "self"
                else f"{hdr} ({key})",
            )
        files[seed] = {k: v for k, v in models.items() if k in args.loop_models}
        if j == 0:
            sim = r["sim"]
            write_log(res.path("excitation_log.csv"), sim.log.t, sim.log.qa, sim.tau)
            if "point_data" in r:
                pts = r["point_data"]
                block = np.column_stack([sim.log.t[pts.index], pts.xy, pts.sigma])
                np.savetxt(
                    res.path("points.csv"),
                    block,
                    delimiter=",",
                    header="t,x,y,sigma",
                    comments="",
                    fmt="%.17g",
                )
    summary = {
        "settings": settings,
        "self": coverage_summary(reports, "self"),
        "points": coverage_summary(reports, "points"),
        "per_seed": reports,
        "provenance": provenance(),
    }
    cl = None
    if args.close_loop:  # on the staged calibrated files; the results name their final paths
        run_files = {
            seed: {k: (None if v is None else staged[v]) for k, v in fs.items()}
            for seed, fs in files.items()
        }
        cl = closed_loop(name, scenario, args.plant, run_files, workers=args.workers)
        summary["closed_loop"] = cl
        write_json(res.path("closed_loop.json"), {"settings": settings, "model_files": files, **cl})
    write_json(res.path("calibration.json"), summary)
    res.commit()  # every file in place and in the manifest, or none
    if cl is not None:
        _print_closed_loop(cl)
    for key in ("self", "points"):
        s = summary[key]
        if s:
            print(
                f"{key}: {s['seeds']} seed(s), coverage {100 * s['coverage_95']:.1f} % of "
                f"{s['combinations_pooled']} combinations within 1.96 se; chi2 pass "
                f"{100 * s['chi2_95_pass_fraction']:.0f} %; inconsistency ratio median "
                f"{s['inconsistency_ratio_median']:.1f}x "
                f"(min {s['inconsistency_ratio_min']:.1f}x); "
                f"static task error {1e3 * s['static_task_error_rms_m']['nominal']['mean']:.3f} -> "
                f"{1e3 * s['static_task_error_rms_m']['calibrated']['mean']:.4f} mm"
            )
    print(f"wrote {out / 'calibration.json'}" + (", closed_loop.json" if args.close_loop else ""))
    return 0


def _print_closed_loop(cl: dict) -> None:
    print(f"closed loop (paper's circle, t >= {cl['window_start_s']} s; mean ± std over seeds):")
    print(
        f"  {'model':8s} {'controller':18s} {'e_a [1e-3 rad]':>16s} {'eps_a [1e-3 rad]':>17s} "
        f"{'task [mm]':>14s} {'inconsistency [1e-3 rad]':>25s}"
    )
    for model in ("nominal", "self", "points"):
        for ctl, cell in cl.get(model, {}).items():
            s = cell["summary"]

            def f(k, scale, s=s):
                return f"{s[k]['mean'] * scale:7.4f} ± {s[k]['std'] * scale:6.4f}"

            print(
                f"  {model:8s} {ctl:18s} {f('rms_joint_error_rad', 1e3):>16s} "
                f"{f('rms_coordination_error_rad', 1e3):>17s} {f('rms_task_error_m', 1e3):>14s} "
                f"{f('rms_encoder_inconsistency_rad', 1e3):>25s}"
            )
