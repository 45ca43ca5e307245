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
        x, y = (float(v) for v in s.split(","))
        return x, y
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r}: expected X,Y in metres") from None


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
    p.add_argument("--at", type=_xy, help="start position X,Y [m] (default: the mechanism's home)")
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
    p.add_argument("--once", action="store_true", help="exit after the first session ends")
    p.add_argument("--max-idle", type=float, metavar="S", help="exit after S s without a runner")
    p.add_argument("--cpu", type=int, help="pin the robot process to this CPU")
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
    from ..hardware.realtime import realtime
    from ..hardware.virtual import VirtualRobot
    from ..mechanism import load_mechanism
    from ..simulation.scenario import from_spec

    nominal = load_mechanism(args.mechanism)
    sc = with_faults(from_spec(args.scenario), args.fault, nominal.n)
    if not (0 < args.period <= 0.1):
        raise ParameterError("--period", args.period, "must be in (0, 0.1] [s]")
    if not (0 < args.command_window < 1):
        raise ParameterError("--command-window", args.command_window, "must be in (0, 1)")
    for name, v in (("--freeze", args.freeze), ("--offset", args.offset)):
        if v is not None and not (1 <= v[0] <= nominal.n):
            raise ParameterError(name, v[0], f"joint must be in 1..{nominal.n}")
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
    )
    stop = {"sig": None}

    def on_signal(signum, frame):
        stop["sig"] = signum

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    print(
        f"virtual robot {robot.name} on udp://127.0.0.1:{robot.port} "
        f"(T_s = {args.period * 1e3:g} ms, at {list(map(float, at))} m)",
        flush=True,
    )
    with realtime(cpu=args.cpu) as setup:
        stats = robot.serve(lambda: stop["sig"] is not None)
    print(json.dumps({"virtual_robot": stats, "realtime": setup.as_dict()}), flush=True)
    sys.stdout.flush()
    return 0
