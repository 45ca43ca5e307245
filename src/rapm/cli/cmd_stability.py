"""``rapm stability``: where the coordination controller is stable, over R and T_s."""

from __future__ import annotations

from ..errors import ParameterError
from ._figargs import add_figure_args, figure_options
from ._light import STABILITY_R as DEFAULT_R
from ._light import STABILITY_TS as DEFAULT_TS
from ._light import command_parser


def _floats(name, text):

    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ParameterError(name, text, "must be a comma-separated list of numbers") from None
    if not vals or any(not (0 <= v < float("inf")) for v in vals):
        raise ParameterError(name, text, "must be a non-empty list of finite numbers >= 0")
    return vals


def register(sub) -> None:
    p = command_parser(
        sub,
        "stability",
        description="Runs the coordination controller on the paper's circle (on another "
        "--mechanism: the same circle about its home point, halved until it fits) for every "
        "(R, T_s) and each task-space map of the coordination error, and writes stability.png, "
        "stability.md and stability.json into DIR.",
    )
    p.add_argument("--out", default="results", help="output folder (default: results)")
    p.add_argument(
        "--R", default=",".join(f"{v:g}" for v in DEFAULT_R), help="comma list of coupling gains R"
    )
    p.add_argument(
        "--Ts",
        default=",".join(f"{v * 1e3:g}" for v in DEFAULT_TS),
        help="comma list of sample times in ms",
    )
    p.add_argument("--map", default="both", choices=("both", "transpose", "pinv"))
    p.add_argument("--scenario", default="ideal", help="plant scenario (ideal)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--mechanism", default="shang2009", help="preset or mechanism TOML (shang2009)")
    add_figure_args(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..results.writing import claim_output

    with claim_output(args.out) as rd:
        return _run(args, rd)


def _run(args, rd) -> int:
    from ..experiments.budget import Estimate, check, runs_estimate, samples
    from ..mechanism import load_mechanism
    from ..plots.stability import stability_figure
    from ..results.output import provenance, write_json
    from ..simulation.scenario import from_spec
    from ..studies.stability import stability_map, stability_table
    from ._progress import progress

    formats, dpi = figure_options(args)
    mech = load_mechanism(args.mechanism, task="any")  # a bad file fails here, in one line
    R = _floats("--R", args.R)
    Ts = [v * 1e-3 for v in _floats("--Ts", args.Ts)]
    if any(not (0 < t <= 0.1) for t in Ts):
        raise ParameterError("--Ts", args.Ts, "sample times must be in (0, 100] ms")
    if args.seed < 0:
        raise ParameterError("--seed", args.seed, "must be an integer >= 0")
    maps = ("transpose", "pinv") if args.map == "both" else (args.map,)
    sc = from_spec(args.scenario)
    est = Estimate(0.0, 0.0)
    for ts in Ts:
        est = est + runs_estimate(len(R) * len(maps), samples(1.4, ts))
    check("--R x --Ts", f"{len(R)} x {len(Ts)} values", est)
    with progress(len(R) * len(Ts) * len(maps), "stability", "run") as update:
        sm = stability_map(
            R,
            Ts,
            maps,
            scenario=sc,
            seed=args.seed,
            mechanism=args.mechanism,
            progress=update,
        )
    tr = sm.settings["trajectory"]
    circle = (
        "paper circle"
        if args.mechanism == "shang2009"
        else f"circle about ({tr['center'][0]:g}, {tr['center'][1]:g}) m, r = {tr['radius']:g} m"
        + (f", φ = {tr['center'][2]:g} rad held" if len(tr["center"]) == 3 else "")
    )
    title = (
        f"coordination controller, {mech.name}, {circle}, P = 100, Kd = 210, "
        f"scenario {sc.name}, seed {args.seed}"
    )
    text = f"# Stability map: {title}\n\n" + stability_table(sm)
    stability_figure(sm, rd.path("stability"), title, formats, dpi)
    rd.path("stability.md").write_text(text)
    write_json(
        rd.path("stability.json"),
        {
            "title": title,
            "experiment": sm.settings,
            "provenance": provenance(),
            "R": sm.R,
            "Ts": sm.Ts,
            "maps": {
                m: {
                    "stable": sm.stable[m],
                    "rms_tracking_error_rad": sm.rms_error[m],
                    "failure": sm.failure[m],
                    **(
                        {"rms_orientation_error_rad": sm.rms_orientation_error[m]}
                        if mech.task_dim == 3
                        else {}
                    ),
                }
                for m in sm.maps
            },
        },
    )
    files = rd.commit()
    print(text)
    print(f"wrote {', '.join(files)} to {args.out}/")
    return 0
