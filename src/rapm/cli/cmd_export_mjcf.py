"""``rapm export-mjcf``: write a mechanism as a MuJoCo MJCF file.

The file is compiled by MuJoCo before it is written, and checked to be assembled at
its keyframe, so it opens closed in MuJoCo's own viewer
(``python -m mujoco.viewer --mjcf FILE.xml``).
"""

from __future__ import annotations

from ._light import command_parser, preset_names


def register(sub) -> None:
    p = command_parser(
        sub,
        "export_mjcf",
        description="Generate the MJCF of a mechanism (preset name or TOML path): one hinge "
        "chain per RR chain, loops closed by connect equalities, an assembled keyframe, one "
        "motor per active joint. Needs the optional extra: pip install 'rapm[mujoco]'.",
    )
    p.add_argument("mechanism", help=f"{preset_names()} or a path to a mechanism TOML file")
    p.add_argument("-o", "--output", required=True, metavar="FILE.xml", help="file to write")
    p.add_argument(
        "--at",
        nargs="+",
        type=float,
        metavar="X Y [PHI]",
        default=None,
        help="assembled configuration of the keyframe: X Y [m] for a point machine, "
        "X Y PHI [m, m, rad] for a platform (default: the home)",
    )
    p.add_argument("--timestep", type=float, default=2e-4, help="MuJoCo time step [s] (2e-4)")
    p.add_argument(
        "--integrator",
        default="RK4",
        choices=("Euler", "implicit", "implicitfast", "RK4"),
        help="(RK4)",
    )
    p.add_argument(
        "--closure-timeconst",
        type=float,
        default=None,
        metavar="S",
        help="solref time constant of the loop closures [s] (default 2 x timestep, "
        "the stiffest MuJoCo accepts; MuJoCo's own default is 0.02)",
    )
    p.add_argument("--closure-dampratio", type=float, default=1.0, help="solref damping ratio (1)")
    p.add_argument(
        "--closure-solimp",
        nargs=5,
        type=float,
        default=None,
        metavar=("DMIN", "DMAX", "WIDTH", "MID", "POWER"),
        help="solimp of the closures (default 0.9999 0.9999 0.001 0.5 2)",
    )
    p.add_argument(
        "--friction",
        choices=("native", "none"),
        default=None,
        help="joint friction in the file: MuJoCo's damping (viscous) + frictionloss "
        "(Coulomb) on each actuated joint, or none (default native)",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    from ..mechanism import load_mechanism
    from ..results.output import atomic_write_text
    from ..results.writing import claim_output_file

    out = claim_output_file(args.output, "--output")
    from ..errors import ParameterError
    from ..mujoco import MjcfOptions, compile_mechanism

    m = load_mechanism(args.mechanism, task="any")
    if args.at is not None and len(args.at) != m.task_dim:
        want = "X Y [m]" if m.task_dim == 2 else "X Y PHI [m, m, rad]"
        raise ParameterError("--at", args.at, f"must be {m.task_dim} numbers for {m.name}: {want}")
    friction = args.friction or "native"
    opts = {
        "timestep": args.timestep,
        "integrator": args.integrator,
        "closure_timeconst": args.closure_timeconst,
        "closure_dampratio": args.closure_dampratio,
    }
    if args.closure_solimp is not None:
        opts["closure_solimp"] = tuple(args.closure_solimp)
    options = MjcfOptions(**opts)
    model, xml = compile_mechanism(m, options, qe=args.at, joint_friction=friction)
    try:
        atomic_write_text(out, xml)
    except OSError as exc:
        from ..errors import OutputPathError

        raise OutputPathError("--output", args.output, exc.strerror or str(exc)) from None
    print(
        f"wrote {args.output}: {m.name}, {m.n} chains, {model.nq} joints, {model.neq} loop "
        f"closures, {model.nu} motors; keyframe 'assembled'"
    )
    return 0
