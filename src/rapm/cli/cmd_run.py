"""``rapm run EXPERIMENT.toml --robot udp://HOST:PORT``: an experiment on a robot, in
real time, through the safety layer."""

from __future__ import annotations

from ._light import command_parser

#: Exit statuses besides 0 (completed) and 2 (refused before enabling / bad input).
EXIT_TRIPPED = 3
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
        "timing.png into DIR. Exit: 0 completed, 2 refused (nothing enabled), 3 safety trip or "
        "robot fault, 130/143 on SIGINT/SIGTERM (torques zero, drives disabled, log complete).",
    )
    p.add_argument("experiment", help="experiment TOML file (see examples/)")
    p.add_argument("--robot", required=True, metavar="URL", help="udp://127.0.0.1:PORT")
    p.add_argument("--log", metavar="LOG.csv", help="per-sample log, flushed as it goes")
    p.add_argument("--out", default="results/run", help="output folder (results/run)")
    p.add_argument("--duration", type=float, help="override the experiment's duration [s]")
    p.add_argument("--safety", metavar="FILE", help="TOML with a [safety] table of limits")
    p.add_argument("--torque-limit", type=float, help="override safety.torque_limit [N m]")
    p.add_argument("--cpu", type=int, help="pin the runner to this CPU")
    p.add_argument("--no-fifo", action="store_true", help="do not try SCHED_FIFO")
    p.add_argument("--no-figures", action="store_true", help="skip the figures (faster exit)")
    p.set_defaults(func=run_cmd)


def run_cmd(args) -> int:
    import signal
    import sys

    from ..control import make_controller
    from ..experiments.run import load_experiment
    from ..hardware.log import SampleLog
    from ..hardware.runner import COMPLETED, INTERRUPTED, RunnerOptions, run_on_robot
    from ..hardware.safety import load_limits
    from ..hardware.udp import UdpRobot
    from ..mechanism import load_mechanism
    from ..results.outpaths import check_output_dir
    from ..trajectories import check_trajectory

    out_dir, _ = check_output_dir(args.out)  # a bad --out is refused before the robot
    if args.log is not None:
        from pathlib import Path

        from ..errors import ParameterError

        log = Path(args.log).resolve()
        if out_dir == log or out_dir in log.parents:
            raise ParameterError(
                "--log",
                args.log,
                f"must not be inside --out {args.out} (a result folder is "
                "replaced whole when the run ends)",
            )
    exp = load_experiment(args.experiment)
    model = load_mechanism(exp.model or exp.mechanism)
    check_trajectory(model, exp.trajectory, exp.sample_time)
    ctl = make_controller(
        exp.controller, model, exp.trajectory, exp.sample_time, **exp.controller_options
    )
    limits = load_limits(args.safety, torque_limit=args.torque_limit)
    robot = UdpRobot(args.robot, exp.sample_time)
    got = {"sig": None}
    names = {signal.SIGINT: "SIGINT", signal.SIGTERM: "SIGTERM"}

    def on_signal(signum, frame):
        got["sig"] = names.get(signum, str(signum))

    old = {s: signal.signal(s, on_signal) for s in names}
    log = SampleLog(args.log, model.n) if args.log else None
    from ..hardware.robot import RobotError

    try:
        hr = run_on_robot(
            robot,
            ctl,
            model,
            exp.trajectory,
            exp.sample_time,
            args.duration or exp.duration,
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
    print(
        f"rapm run: {hr.status}{': ' + hr.reason if hr.reason else ''}; "
        f"{len(hr.result.t)} samples" + (f", log {args.log}" if args.log else ""),
        file=sys.stderr,
        flush=True,
    )
    _write(args, exp, model, hr)
    if hr.status == COMPLETED:
        return 0
    if hr.status == INTERRUPTED:
        return EXIT_SIGNAL.get(got["sig"], 130)
    return EXIT_TRIPPED


def _write(args, exp, model, hr) -> None:
    from pathlib import Path

    from ..hardware.runner import RunnerOptions
    from ..hardware.timing import timing_report
    from ..results.output import write_json
    from ..results.report import metrics_table
    from ..results.writing import claim_output, write_result_set
    from ..simulation.result import metrics

    r = hr.result
    name = r.controller
    rep = timing_report(hr.timing, exp.sample_time, RunnerOptions().miss_budget)
    m = metrics(r, model.P)
    ms = metrics(r, model.P, after=STEADY_AFTER)
    src = "the virtual robot's true plant state" if hr.truth else "least-squares FK of the encoders"
    title = (
        f"{Path(args.experiment).name} on {args.robot}: {name}, T_s = "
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
            f"({100 * rep['missed_fraction']:.3f} %), stale {rep['stale_samples']}; latency "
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
            "note": "the experiment's scenario is not applied by `rapm run`: the robot is "
            "what it is (a virtual robot applies the scenario it was started with)",
        },
        "timing": rep,
        "precheck": hr.precheck,
        "robot": hr.robot,
        "realtime": hr.realtime,
        "link": hr.link,
    }
    experiment = {**exp.settings(), "title": title, "robot": args.robot,
                  "controller_settings": r.settings}  # fmt: skip
    with claim_output(args.out) as rd:  # one whole result set, timing included
        write_json(
            rd.path("timing.json"),
            {"experiment": experiment, "timing": rep, "realtime": hr.realtime},
        )
        if args.no_figures or len(r.t) < 2:
            write_json(rd.path("metrics.json"), {"experiment": experiment, **body})
            rd.path("metrics.md").write_text(text)
            rd.commit()
        else:
            from ..plots.timing import timing_figure

            timing_figure(hr.timing, rep, rd.path("timing.png"), title)
            write_result_set(rd, {name: r}, experiment, body, text)
    print(text)
