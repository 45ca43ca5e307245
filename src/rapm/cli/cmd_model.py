"""``rapm model``: summarise a mechanism, run its physics checks, or export its file."""

from __future__ import annotations

from ._light import command_parser, preset_names


def _platform_preset_names() -> list[str]:
    """The platform presets (``presets/platform/``), without importing the model package."""
    from importlib import resources

    folder = resources.files("rapm") / "model" / "presets" / "platform"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def register(sub) -> None:
    p = command_parser(
        sub,
        "model",
        description="Load a mechanism (preset name or TOML path), run check_mechanism on "
        "it, and tabulate its kinematics and dynamics along a circle about a centre (for a "
        "platform machine: a circle of the platform's origin at constant phi).",
    )
    p.add_argument(
        "mechanism",
        nargs="?",
        default="shang2009",
        help=f"{preset_names()}, platforms {_platform_preset_names()}, or a path",
    )
    p.add_argument(
        "--center",
        nargs="+",
        type=float,
        metavar="X Y [PHI]",
        default=None,
        help="circle centre [m]; a platform also takes its angle PHI [rad] (default: the "
        "mechanism's home)",
    )
    p.add_argument("--radius", type=float, default=0.04, help="circle radius [m] (0.04)")
    p.add_argument("--points", type=int, default=8, help="points round the circle (8)")
    p.add_argument("--dump", action="store_true", help="print the validated mechanism TOML")
    p.set_defaults(func=run)


def run(args) -> int:
    import math

    import numpy as np

    from ..check import check_mechanism
    from ..errors import ParameterError
    from ..experiments.budget import Estimate, check
    from ..mechanism import load_mechanism
    from ..model.loading import dumps

    m = load_mechanism(args.mechanism, task="any")
    if not (isinstance(args.points, int) and args.points >= 1):
        raise ParameterError("--points", args.points, "must be an integer >= 1")
    check("--points", args.points, Estimate(seconds=args.points * 1e-4, bytes=0.0))
    if not (math.isfinite(args.radius) and args.radius > 0):
        raise ParameterError("--radius", args.radius, "must be a finite number > 0 [m]")
    platform = m.task == "platform"
    sizes = (2, 3) if platform else (2,)
    if args.center is not None and (
        len(args.center) not in sizes or not all(math.isfinite(v) for v in args.center)
    ):
        want = (
            "must be 2 finite numbers X Y [m], or 3 with the platform's angle PHI [rad]"
            if platform
            else "must be 2 finite numbers [m]"
        )
        raise ParameterError("--center", args.center, want)
    if args.dump:
        print(dumps(m.params), end="")
        return 0
    if platform:
        return _run_platform(m, args)
    c = m.home if args.center is None else np.array(args.center)
    rows = []  # computed first: a circle the machine cannot follow is refused before the checks
    for th in np.linspace(0.0, 2 * np.pi, args.points, endpoint=False):
        qe = c + args.radius * np.array([np.cos(th), np.sin(th)])
        qa = m.inverse_kinematics(qe)
        Me, _ = m.task_dynamics(qe, np.zeros(2))
        ev = np.linalg.eigvalsh(Me)
        rows.append(
            f"  {np.degrees(th):5.0f}  {qe[0]:.4f}  {qe[1]:.4f}  "
            + " ".join(f"{v:8.2f}" for v in np.degrees(qa))
            + f"  {m.condition_number(qe):6.3f}  {np.min(m.transmission(qe)):7.3f}"
            + f"   {ev[0]:.3f} {ev[1]:.3f}"
        )
    print(m.summary())
    print(check_mechanism(m))
    print(f"\nalong the circle centre ({c[0]:.4g}, {c[1]:.4g}) m, radius {args.radius} m:")
    head = "  angle   x [m]    y [m]    qa [deg]" + " " * (9 * m.n - 8)
    print(head + "cond(S)  min|sin|  eig(Me) [kg]")
    print("\n".join(rows))
    return 0


def _run_platform(m, args) -> int:
    """The table of a platform machine: the origin on a circle at constant phi."""
    import numpy as np

    from ..check import check_mechanism

    c = m.home.copy()
    if args.center is not None:
        c[: len(args.center)] = args.center
    units = ["deg" if k == "RRR" else "mm" for k in m.kinds]
    rows = []  # computed first: a circle the machine cannot follow is refused before the checks
    for th in np.linspace(0.0, 2 * np.pi, args.points, endpoint=False):
        qe = c + args.radius * np.array([np.cos(th), np.sin(th), 0.0])
        qa = m.inverse_kinematics(qe)
        shown = [np.degrees(v) if u == "deg" else 1e3 * v for v, u in zip(qa, units, strict=True)]
        Me, _ = m.task_dynamics(qe, np.zeros(3))
        ev = np.linalg.eigvalsh(Me)
        rows.append(
            f"  {np.degrees(th):5.0f}  {qe[0]:.4f}  {qe[1]:.4f}  {qe[2]:7.4f}  "
            + " ".join(f"{v:8.2f}" for v in shown)
            + f"  {m.condition_number(qe):7.3f}  {m.scaled_condition_number(qe):7.3f}"
            + f"  {np.min(m.transmission(qe)):7.3f}   "
            + " ".join(f"{v:.4g}" for v in ev)
        )
    print(m.summary())
    print(check_mechanism(m))
    print(
        f"\nalong the circle of the platform origin, centre ({c[0]:.4g}, {c[1]:.4g}) m, "
        f"radius {args.radius} m, phi = {c[2]:.4g} rad:"
    )
    qa_head = f"qa [{'/'.join(sorted(set(units)))}]"
    head = f"  angle   x [m]    y [m]    phi [rad] {qa_head:<{9 * m.n}}"
    print(head + f"cond(S)  cond_L(S)  min tr.  eig(Me) (L = {m.characteristic_length():.4g} m)")
    print("\n".join(rows))
    return 0
