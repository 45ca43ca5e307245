"""``rapm virtual-robot MECHANISM``: a simulated machine served over UDP in real time."""

from __future__ import annotations

import argparse

from ._light import command_parser


def _pair(kind):
    def parse(s):
        sep = "@" if kind == "freeze" else "="
        try:
            j, v = s.split(sep)
            return int(j), float(v)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{s!r}: expected JOINT{sep}{'TIME' if kind == 'freeze' else 'RAD'}"
            ) from None

    return parse


def _xy(s):
    try:
        v = tuple(float(v) for v in s.split(","))
    except ValueError:
        v = ()
    if len(v) not in (2, 3):
        raise argparse.ArgumentTypeError(
            f"{s!r}: expected X,Y in metres (a platform: X,Y,PHI, PHI in rad)"
        )
    return v


def parse_fault(text: str):
    """``KIND:CHAIN@START[:MAGNITUDE]`` -> a :class:`rapm.faults.Fault`."""
    from ..errors import ParameterError
    from ..faults import Fault

    allowed = "KIND:CHAIN@START[:MAGNITUDE], e.g. actuator_lost:2@0.5"
    kind, sep, rest = text.partition(":")
    chain, at, when = rest.partition("@")
    if not sep or not at:
        raise ParameterError("--fault", text, f"must read {allowed}")
    start, _, magnitude = when.partition(":")
    try:
        values = {"chain": int(chain), "start": float(start)}
        if magnitude:
            values["magnitude"] = float(magnitude)
    except ValueError:
        raise ParameterError("--fault", text, f"must read {allowed}") from None
    return Fault(kind=kind, **values)


def with_faults(scenario, texts, n: int):
    """``scenario`` with the machine faults of the ``--fault`` options added."""
    from dataclasses import replace

    from ..errors import ParameterError

    faults = tuple(parse_fault(t) for t in texts)
    for f in faults:
        if f.chain > n:
            raise ParameterError("--fault", f.chain, f"chain must be in 1..{n}")
    return replace(scenario, faults=(*scenario.faults, *faults)) if faults else scenario


def check_args(args) -> None:
    """Every number of ``rapm virtual-robot`` finite and in its range (before anything
    is built or bound)."""
    import math
    import os

    from ..errors import ParameterError

    def number(field, v, lo, hi, what, lo_open=False, hi_open=False):
        ok = isinstance(v, (int, float)) and math.isfinite(v)
        ok = ok and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
        if not ok:
            raise ParameterError(field, v, what)

    if not 0 <= args.port <= 65535:
        raise ParameterError("--port", args.port, "must be in 0..65535 (0: any free port)")
    for field, v in (("--seed", args.seed), ("--fault-seed", args.fault_seed)):
        if v < 0:
            raise ParameterError(field, v, "must be an integer >= 0")
    number("--period", args.period, 1e-4, 0.1, "must be in [0.0001, 0.1] [s]")
    number("--command-window", args.command_window, 0, 1, "must be in (0, 1)", True, True)
    number("--command-timeout", args.command_timeout, 0, 60_000,
           "must be a time in (0, 60000] [ms]", lo_open=True)  # fmt: skip
    if args.substeps is not None and not 1 <= args.substeps <= 1000:
        raise ParameterError("--substeps", args.substeps, "must be an integer in 1..1000")
    if args.max_idle is not None:
        number("--max-idle", args.max_idle, 0, 1e6, "must be a time in (0, 1e6] [s]", True)
    if args.die_after is not None:
        number("--die-after", args.die_after, 0, 1e6, "must be a time in [0, 1e6] [s]")
    for field in ("drop", "duplicate", "reorder"):
        number("--" + field, getattr(args, field), 0, 1, "must be a probability in [0, 1]")
    for field in ("delay", "jitter"):
        number("--" + field, getattr(args, field), 0, 1000, "must be in [0, 1000] [ms]")
    number("--clock-ppm", args.clock_ppm, -1e5, 1e5, "must be in [-100000, 100000] [ppm]")
    number("--tick-fault-at", args.tick_fault_at, 0, 1e6, "must be a time >= 0 [s]")
    number("--phase-step", args.phase_step, 0, 10, "must be in [0, 10) [T_s]", hi_open=True)
    number("--late", args.late, 0, 1000, "must be in [0, 1000] [ms]")
    if not -(2**31) < args.seq_jump < 2**31:
        raise ParameterError("--seq-jump", args.seq_jump, "must be a 32-bit tick count")
    if args.freeze is not None:
        number("--freeze", args.freeze[1], 0, 1e6, "time must be in [0, 1e6] [s]")
    if args.at is not None and not all(math.isfinite(v) for v in args.at):
        at = ",".join(map(str, args.at))
        raise ParameterError("--at", at, "must be finite numbers X,Y [m] (a platform: X,Y,PHI)")
    if args.offset is not None:
        number("--offset", args.offset[1], -math.pi, math.pi, "angle must be in [-pi, pi] [rad]")
    if args.port:  # in use? (checked again when it binds)
        import socket

        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            probe.bind(("127.0.0.1", args.port))
        except OSError as exc:
            raise ParameterError(
                "--port", args.port, f"cannot serve on 127.0.0.1: {exc.strerror} (in use by "
                "another program? 0 picks a free port)",
            ) from None  # fmt: skip
        finally:
            probe.close()
    if args.cpu is not None:
        allowed = sorted(os.sched_getaffinity(0))
        if args.cpu not in allowed:
            raise ParameterError("--cpu", args.cpu, f"must be one of the CPUs allowed: {allowed}")


def register(sub) -> None:
    p = command_parser(
        sub,
        "virtual_robot",
        description="Runs the true machine of a scenario (rigid or MuJoCo plant) on its own "
        "clock and serves it with the rapm UDP protocol (docs/hardware.md) on 127.0.0.1. "
        "Fault options impair the link (both directions) or the machine.",
    )
    p.add_argument("mechanism", help="preset name or mechanism TOML (the true machine's base)")
    p.add_argument("--plant", choices=("rigid", "mujoco"), default="rigid")
    p.add_argument(
        "--scenario", default="ideal", help="ideal | realistic | ... (docs/scenarios.md)"
    )
    p.add_argument("--seed", type=int, default=0, help="draw of the true machine (0)")
    p.add_argument("--port", type=int, default=9870, help="UDP port (9870; 0 = any free one)")
    p.add_argument("--period", type=float, default=0.002, help="sample period T_s [s] (0.002)")
    p.add_argument("--at", type=_xy,
                   help="start position X,Y [m], on a platform the pose X,Y,PHI [m, m, rad] "
                   "(default: the mechanism's home)")  # fmt: skip
    p.add_argument("--integrator", default="bs3",
                   help="the rigid plant's integrator: bs3 (default) | rk4 | dopri5 | "
                   "semi_implicit")  # fmt: skip
    p.add_argument("--substeps", type=int, default=None,
                   help="steps per sample of the rigid plant's integrator (default: its own; "
                   "rk4 10, bs3 1 trial step)")  # fmt: skip
    p.add_argument("--command-window", type=float, default=0.6,
                   help="fraction of T_s a command may take to arrive and still act in its "
                   "sample (0.6)")  # fmt: skip
    p.add_argument("--command-timeout", type=float, default=10.0, metavar="MS",
                   help="time without a command before the drive faults [ms] (10; at least "
                   "2 samples)")  # fmt: skip
    f = p.add_argument_group("faults")
    f.add_argument("--drop", type=float, default=0.0, help="probability a datagram is lost")
    f.add_argument("--duplicate", type=float, default=0.0, help="probability it is sent twice")
    f.add_argument("--reorder", type=float, default=0.0,
                   help="probability it is swapped with the next one")  # fmt: skip
    f.add_argument("--delay", type=float, default=0.0, help="added delay per datagram [ms]")
    f.add_argument("--jitter", type=float, default=0.0, help="random extra delay, uniform [ms]")
    f.add_argument("--freeze", type=_pair("freeze"), metavar="J@T",
                   help="encoder J repeats its reading from T s after enabling")  # fmt: skip
    f.add_argument("--offset", type=_pair("offset"), metavar="J=RAD",
                   help="encoder J reads RAD too much (a wrong encoder offset)")  # fmt: skip
    f.add_argument("--die-after", type=float, metavar="T",
                   help="exit abruptly T s after enabling (a power cut)")  # fmt: skip
    f.add_argument("--fault-seed", type=int, default=0, help="seed of the link faults (0)")
    f.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="KIND:CHAIN@START[:MAGNITUDE]",
        help="a machine fault of rapm.faults (docs/faults.md), e.g. actuator_lost:2@0.5 or "
        "encoder_bias:1@0.3:0.002; repeat for several",
    )
    f.add_argument("--clock-ppm", type=float, default=0.0,
                   help="its clock runs this many ppm slow (a crystal error)")  # fmt: skip
    f.add_argument("--tick-fault-at", type=float, default=0.0, metavar="T",
                   help="when the tick faults below start, s after enabling (0)")  # fmt: skip
    f.add_argument("--seq-jump", type=int, default=0, metavar="TICKS",
                   help="from --tick-fault-at, STATE seq jumps ahead by TICKS")  # fmt: skip
    f.add_argument("--clock-fault", choices=("freeze", "back"),
                   help="from --tick-fault-at, its time stamps freeze or step 10 periods "
                   "back")  # fmt: skip
    f.add_argument("--late", type=float, default=0.0, metavar="MS",
                   help="from --tick-fault-at, every STATE leaves MS after its tick")  # fmt: skip
    f.add_argument("--phase-step", type=float, default=0.0, metavar="FRACTION",
                   help="at --tick-fault-at, its tick grid moves FRACTION of T_s later once "
                   "(a robot re-basing its timer after a stall)")  # fmt: skip
    p.add_argument("--once", action="store_true", help="exit after the first session ends")
    p.add_argument("--max-idle", type=float, metavar="S", help="exit after S s without a runner")
    p.add_argument("--cpu", type=int, help="pin the robot process to this CPU")
    p.add_argument("--key", metavar="FILE",
                   help="shared key file: authenticate every datagram (HMAC-SHA256, "
                   "docs/hardware.md); the runner needs `rapm run --key` with the same "
                   "file")  # fmt: skip
    p.add_argument("--no-truth", action="store_true",
                   help="do not send the true task state (behave like hardware)")  # fmt: skip
    p.set_defaults(func=run_cmd)


def run_cmd(args) -> int:
    import json
    import math
    import signal
    import sys

    from ..errors import ParameterError
    from ..experiments.run import make_plant
    from ..hardware.faults import LinkFaults, RobotFaults
    from ..hardware.protocol import load_key
    from ..hardware.realtime import realtime
    from ..hardware.virtual import TickFaults, VirtualRobot
    from ..mechanism import load_mechanism
    from ..simulation.scenario import from_spec

    check_args(args)
    nominal = load_mechanism(args.mechanism, task="any")
    m = getattr(nominal, "task_dim", 2)
    if args.at is not None and len(args.at) != m:
        what = "X,Y,PHI [m, m, rad] on a platform" if m == 3 else "X,Y [m] on a point machine"
        raise ParameterError("--at", ",".join(map(str, args.at)), f"must be {what}")
    sc = with_faults(from_spec(args.scenario), args.fault, nominal.n)
    for name, v in (("--freeze", args.freeze), ("--offset", args.offset)):
        if v is not None and not (1 <= v[0] <= nominal.n):
            raise ParameterError(name, v[0], f"joint must be in 1..{nominal.n}")
    key = load_key(args.key) if args.key is not None else None
    true = sc.true_mechanism(nominal, args.seed)
    opts = (
        {"substeps": args.substeps, "integrator": args.integrator} if args.plant == "rigid" else {}
    )
    plant = sc.wrap_plant(make_plant(args.plant, true, **opts))
    at = nominal.home if args.at is None else args.at
    nominal.inverse_kinematics(at)  # raises naming the chain that cannot reach it
    link = LinkFaults(
        drop=args.drop,
        duplicate=args.duplicate,
        reorder=args.reorder,
        delay=args.delay * 1e-3,
        jitter=args.jitter * 1e-3,
    )
    robot = VirtualRobot(
        plant,
        at,
        period=args.period,
        port=args.port,
        delay_samples=sc.delay_samples,
        torque_limit=sc.torque_limit,
        command_window=args.command_window,
        command_timeout=max(2, math.ceil(args.command_timeout * 1e-3 / args.period - 1e-9)),
        truth=not args.no_truth,
        faults_in=link,
        faults_out=link,
        robot_faults=RobotFaults(freeze=args.freeze, offset=args.offset, die_after=args.die_after),
        fault_seed=args.fault_seed,
        name=f"virtual {nominal.name} ({args.plant}, {sc.name}, seed {args.seed})",
        once=args.once,
        max_idle=args.max_idle,
        clock_ppm=args.clock_ppm,
        key=key,
        tick_faults=TickFaults(at=args.tick_fault_at, seq_jump=args.seq_jump,
                               clock=args.clock_fault, phase_step=args.phase_step,
                               late=args.late * 1e-3),
        port_field="--port",
    )  # fmt: skip
    stop = {"sig": None}

    def on_signal(signum, frame):
        stop["sig"] = signum

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    print(
        f"virtual robot {robot.name} on udp://127.0.0.1:{robot.port} "
        f"(T_s = {args.period * 1e3:g} ms, at {list(map(float, at))} "
        f"{'(m, m, rad)' if m == 3 else 'm'})",
        flush=True,
    )
    with realtime(cpu=args.cpu) as setup:
        stats = robot.serve(lambda: stop["sig"] is not None)
    print(json.dumps({"virtual_robot": stats, "realtime": setup.as_dict()}), flush=True)
    sys.stdout.flush()
    return 0
