"""``rapm run EXPERIMENT.toml --robot udp://HOST:PORT``: an experiment on a robot, in
real time, through the safety layer."""

from __future__ import annotations

from ._light import command_parser

#: Exit statuses besides 0 (completed) and 2 (refused before enabling / bad input).
EXIT_TRIPPED = 3
#: The run completed, but its timing exceeded a documented bound (docs/hardware.md).
EXIT_TIMING = 4
EXIT_SIGNAL = {"SIGINT": 130, "SIGTERM": 143}
STEADY_AFTER = 0.3


def register(sub) -> None:
    p = command_parser(
        sub,
        "run",
        description="Builds the experiment's controller, checks the robot's readings against "
        "the mechanism file, enables the drives and runs the law every T_s through the safety "
        "layer. Every sample is logged (--log: the CSV `rapm identify --log` reads, plus rt_ "
        "timing columns). Writes the simulation's figures and metrics plus timing.json and "
        "timing.png into DIR. Exit: 0 completed, 4 completed with its timing beyond a documented "
        "bound, 2 refused (nothing enabled), 3 safety trip or robot fault, 130/143 on "
        "SIGINT/SIGTERM (torques zero, drives disabled, log complete).",
    )
    p.add_argument("experiment", help="experiment TOML file (see examples/)")
    p.add_argument("--robot", required=True, metavar="ROBOT",
                   help="udp://HOST:PORT, or package.module:Class (a Python Robot adapter, "
                   "docs/hardware.md)")  # fmt: skip
    p.add_argument("--log", metavar="LOG.csv", help="per-sample log, flushed as it goes")
    p.add_argument("--out", default="results/run", help="output folder (results/run)")
    p.add_argument("--duration", type=float, help="override the experiment's duration [s]")
    p.add_argument("--safety", metavar="FILE", help="TOML with a [safety] table of limits")
    p.add_argument("--torque-limit", type=float, help="override safety.torque_limit [N m]")
    p.add_argument("--cpu", type=int, help="pin the runner to this CPU")
    p.add_argument("--no-fifo", action="store_true", help="do not try SCHED_FIFO")
    p.add_argument("--no-figures", action="store_true", help="skip the figures (faster exit)")
    p.add_argument("--key", metavar="FILE",
                   help="shared key file: authenticate every datagram with the robot "
                   "(HMAC-SHA256, docs/hardware.md); never the key itself")  # fmt: skip
    p.set_defaults(func=run_cmd)


def check_log_path(text, out_dir, inputs=()):
    """The absolute path of ``--log`` after every check that needs no robot: not a
    folder, device (``/dev/full``) or read-only file, in a writable folder, not inside
    ``--out`` (replaced whole at the end), not one of the input files. Nothing is
    created (a refused run leaves no log)."""
    import os
    import stat

    from ..errors import OutputPathError
    from ..results.outpaths import check_output_file

    log = check_output_file(text, "--log")
    if out_dir == log or out_dir in log.parents:
        raise OutputPathError(
            "--log", text, "must not be inside --out (a result folder is replaced whole "
            "when the run ends)",
        )  # fmt: skip
    for f in inputs:
        if f is not None and log.exists() and os.path.exists(f) and os.path.samefile(f, log):
            raise OutputPathError("--log", text, f"is the input file {f}; give a new file name")
    if log.exists():
        mode = log.stat().st_mode
        if not mode & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH) or not os.access(log, os.W_OK):
            raise OutputPathError("--log", text, "is a read-only file")
        try:  # opened for writing without changing it: a read-only file system says so
            with open(log, "r+b"):
                pass
        except OSError as exc:
            raise OutputPathError("--log", text, f"cannot be written: {exc.strerror}") from None
    else:
        folder = log.parent
        while not folder.exists():
            folder = folder.parent
        probe = folder / f".{log.name}.probe-{os.getpid()}"
        try:  # a probe file, removed at once (a read-only file system, a full quota)
            os.close(os.open(probe, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600))
            os.unlink(probe)
        except OSError as exc:
            raise OutputPathError(
                "--log", text, f"cannot be created in {folder}: {exc.strerror}"
            ) from None
    return log


def check_args(args) -> None:
    """Every argument of ``rapm run`` that can be checked without the robot."""
    import math
    import os

    from ..errors import ParameterError

    for name in ("duration", "torque_limit"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v > 0):
            raise ParameterError(
                "--" + name.replace("_", "-"), v,
                "must be a finite number > 0 " + ("[s]" if name == "duration" else "[N m]"),
            )  # fmt: skip
    if args.cpu is not None:
        try:
            allowed = sorted(os.sched_getaffinity(0))
        except (AttributeError, OSError):  # pragma: no cover - not Linux
            allowed = list(range(os.cpu_count() or 1))
        if args.cpu not in allowed:
            raise ParameterError(
                "--cpu", args.cpu, f"must be one of the CPUs this process may use: {allowed}"
            )


def check_experiment(exp) -> None:
    """What `rapm run` would silently ignore in an experiment file is refused."""
    from ..errors import ParameterError

    sc = exp.scenario
    if sc.faults:
        raise ParameterError(
            "fault", [f.kind for f in sc.faults],
            "[[fault]] tables are not applied by `rapm run` (the robot is what it is); remove "
            "them, or start `rapm virtual-robot` with --fault KIND:CHAIN@START",
        )  # fmt: skip
    if sc.fault_tolerance != "off":
        raise ParameterError(
            "experiment.fault_tolerance", sc.fault_tolerance,
            "is not applied by `rapm run`; remove it (only 'off' runs on a robot)",
        )  # fmt: skip


def check_duration(T: float, sample_time: float, n: int, field: str) -> None:
    """A run of ``T`` [s] takes ``T`` of wall time and buffers every sample: bounded as
    every command's work is (docs/guarantees.md)."""
    from ..experiments.budget import Estimate, check, samples

    N = samples(T, sample_time)
    # the safety layer's reference table and the run's buffers: ~ (12 + 8 n) doubles a sample
    check(field, T, Estimate(seconds=T, bytes=N * 8 * (24 + 10 * n)))


def run_cmd(args) -> int:
    import signal
    import sys
    from pathlib import Path

    from ..control import make_controller
    from ..experiments.run import load_experiment
    from ..hardware.adapters import open_robot, parse_robot
    from ..hardware.log import SampleLog
    from ..hardware.runner import COMPLETED, INTERRUPTED, RunnerOptions, run_on_robot
    from ..hardware.safety import load_limits
    from ..mechanism import load_mechanism
    from ..results.outpaths import check_output_dir
    from ..trajectories import check_trajectory

    # everything checked before the robot is contacted or a file written
    spec = parse_robot(args.robot)
    out_dir, _ = check_output_dir(args.out)  # a bad --out is refused before the robot
    check_args(args)
    log_path = (
        check_log_path(args.log, out_dir, (args.experiment, args.safety, args.key))
        if args.log is not None
        else None
    )
    exp = load_experiment(args.experiment)
    check_experiment(exp)
    model = load_mechanism(exp.model or exp.mechanism, task="any")
    check_trajectory(model, exp.trajectory, exp.sample_time)
    T = args.duration if args.duration is not None else exp.duration
    if T is None:
        T = exp.trajectory.duration
    field = "--duration" if args.duration is not None else "experiment.duration"
    check_duration(T, exp.sample_time, model.n, field)
    limits = load_limits(args.safety, torque_limit=args.torque_limit)
    key = None
    if args.key is not None:
        from ..errors import ParameterError
        from ..hardware.protocol import load_key

        if spec.kind != "udp":
            raise ParameterError("--key", args.key, "authenticates the UDP link: only with udp://")
        key = load_key(args.key)
    ctl = make_controller(
        exp.controller, model, exp.trajectory, exp.sample_time, **exp.controller_options
    )
    robot = open_robot(spec, exp.sample_time, **({"key": key} if key is not None else {}))
    got = {"sig": None}
    names = {signal.SIGINT: "SIGINT", signal.SIGTERM: "SIGTERM"}

    def on_signal(signum, frame):
        got["sig"] = names.get(signum, str(signum))

    old = {s: signal.signal(s, on_signal) for s in names}
    log = SampleLog(log_path, model.n) if log_path is not None else None  # created at ENABLE
    from ..hardware.robot import RobotError

    try:
        hr = run_on_robot(
            robot,
            ctl,
            model,
            exp.trajectory,
            exp.sample_time,
            T,
            limits,
            log=log,
            stop=lambda: got["sig"],
            options=RunnerOptions(cpu=args.cpu, fifo=not args.no_fifo),
        )
    except RobotError as exc:
        if got["sig"] is None:
            raise
        print(f"rapm run: {exc}", file=sys.stderr)
        return EXIT_SIGNAL.get(got["sig"], 130)
    finally:
        if log is not None:
            log.close()
        for s, h in old.items():
            signal.signal(s, h)
    rep = hr.timing_report()
    verdict = hr.verdict()
    status = hr.status
    if status == COMPLETED and not verdict["within_bounds"]:
        status = "completed, timing out of bounds: " + "; ".join(verdict["exceeded"])
    print(
        f"rapm run: {status}{': ' + hr.reason if hr.reason else ''}; "
        f"{len(hr.result.t)} samples, missed deadlines {rep['missed_deadlines']}, stale "
        f"{rep['stale_samples']}, slips {rep['slips']}, late link {rep['late_link_samples']}, "
        f"robot ticks missing {rep['robot_ticks_missing']}, robot overruns "
        f"{rep['robot_overruns']}" + (f", log {args.log}" if args.log else ""),
        file=sys.stderr,
        flush=True,
    )
    text = write_run(args.out, exp, model, hr, Path(args.experiment).name, args.robot,
                     figures=not args.no_figures)  # fmt: skip
    print(text)
    if hr.status == COMPLETED:
        return 0 if verdict["within_bounds"] else EXIT_TIMING
    if hr.status == INTERRUPTED:
        return EXIT_SIGNAL.get(got["sig"], 130)
    return EXIT_TRIPPED


def write_run(
    out,
    exp,
    model,
    hr,
    experiment_name: str = "experiment",
    robot_name: str = "robot",
    figures: bool = True,
) -> str:
    """Write the result set of a hardware run ``hr`` (from
    :func:`~rapm.hardware.runner.run_on_robot`) into the folder ``out``, as ``rapm run``
    does: ``metrics.json``, ``metrics.md``, ``timing.json`` and, with ``figures``,
    ``fig3-5.png``, ``timing.png`` and ``results.npz``. ``exp`` is the
    :class:`~rapm.experiments.run.Experiment` record (its settings are recorded),
    ``model`` the nominal mechanism. Returns the text of ``metrics.md``."""
    from ..results.outpaths import check_output_dir
    from ..results.output import write_json
    from ..results.report import metrics_table
    from ..results.writing import claim_output, write_result_set
    from ..simulation.result import metrics

    check_output_dir(out)
    rep = hr.timing_report()
    verdict = hr.verdict()
    r = hr.result
    name = r.controller
    P = model.P if getattr(model, "task", "point") == "point" else None  # a platform has none
    m = metrics(r, P)
    ms = metrics(r, P, after=STEADY_AFTER)
    src = "the virtual robot's true plant state" if hr.truth else "least-squares FK of the encoders"
    title = (
        f"{experiment_name} on {robot_name}: {name}, T_s = "
        f"{exp.sample_time * 1e3:g} ms, {hr.status}"
    )
    L = rep["latency_us"]
    text = "\n".join(
        [
            f"# {title}",
            "",
            f"Status: {hr.status}{' — ' + hr.reason if hr.reason else ''}. Task error from {src}.",
            "",
            metrics_table({name: m}),
            "",
            f"After t ≥ {STEADY_AFTER} s:",
            "",
            metrics_table({name: ms}),
            "",
            f"Timing: {rep['samples']} samples, missed deadlines {rep['missed_deadlines']} "
            f"({100 * rep['missed_fraction']:.3f} %), stale {rep['stale_samples']}, slips "
            f"{rep['slips']}, late link {rep['late_link_samples']}, robot ticks missing "
            f"{rep['robot_ticks_missing']}, robot overruns {rep['robot_overruns']}; timing "
            + (
                "within its bounds"
                if verdict["within_bounds"]
                else "OUT OF BOUNDS: " + "; ".join(verdict["exceeded"])
            )
            + f"; latency "
            f"p50 {L.get('p50', float('nan')):.0f} us, p99 {L.get('p99', float('nan')):.0f} us, "
            f"max {L.get('max', float('nan')):.0f} us (budget {rep['miss_budget_us']:.0f} us). "
            f"Real-time setup: {hr.realtime}.",
            "",
        ]
    )
    body = {
        "controllers": {name: m},
        "controllers_steady_state": {name: ms},
        "run": {
            "status": hr.status,
            "reason": hr.reason,
            "task_error_from": src,
            "timing_within_bounds": verdict["within_bounds"],
            "timing_exceeded": verdict["exceeded"],
            "note": "the experiment's scenario is not applied by `rapm run`: the robot is "
            "what it is (a virtual robot applies the scenario it was started with)",
        },
        "timing": rep,
        "precheck": hr.precheck,
        "robot": hr.robot,
        "realtime": hr.realtime,
        "link": hr.link,
    }
    experiment = {**exp.settings(), "title": title, "robot": robot_name,
                  "controller_settings": r.settings}  # fmt: skip
    with claim_output(out) as rd:  # one whole result set, timing included
        write_json(
            rd.path("timing.json"),
            {"experiment": experiment, "timing": rep, "realtime": hr.realtime},
        )
        if not figures or len(r.t) < 2:
            write_json(rd.path("metrics.json"), {"experiment": experiment, **body})
            rd.path("metrics.md").write_text(text)
            rd.commit()
        else:
            from ..plots.timing import timing_figure

            timing_figure(hr.timing, rep, rd.path("timing.png"), title)
            write_result_set(rd, {name: r}, experiment, body, text)
    return text
