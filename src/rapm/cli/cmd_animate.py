"""``rapm animate RESULTS --out run.mp4|run.gif|run.html``: watch the machine move."""

from __future__ import annotations

from pathlib import Path

from ._light import command_parser


def register(sub) -> None:
    p = command_parser(
        sub,
        "animate",
        description="Reads RESULTS/results.npz (written by rapm reproduce or rapm simulate) "
        "and writes an animation of the mechanism (links, joints, the end-effector's trail "
        "over the desired path) beside the live joint and coordination errors, one column "
        "per controller. The suffix of --out picks the format: .mp4 (H.264, needs the "
        "extra rapm[animate]), .gif (Pillow) or .html (self-contained JavaScript player).",
    )
    p.add_argument("results", help="a results folder (or its results.npz)")
    p.add_argument(
        "--controller",
        action="append",
        default=[],
        metavar="NAME",
        help="a run to show (repeatable; default: every run in the folder)",
    )
    p.add_argument("--out", required=True, help="output file: NAME.mp4, NAME.gif or NAME.html")
    p.add_argument("--fps", default="25", help="frames per second (25)")
    p.add_argument(
        "--speed", default="1", help="playback speed: 1 real time, 0.25 four times slower (1)"
    )
    p.add_argument(
        "--frames", default=None, help="number of frames, evenly over the run (default: from fps)"
    )
    p.add_argument("--dpi", default="100", help="resolution [dots per inch] (100)")
    p.add_argument(
        "--mechanism",
        default=None,
        help="the mechanism to draw (default: the one the results record)",
    )
    p.set_defaults(func=run)


def _num(name, text, kind=float):
    from ..errors import ParameterError

    try:
        return kind(text)
    except ValueError:
        raise ParameterError(
            name, text, f"must be {'an integer' if kind is int else 'a number'}"
        ) from None


def _positive(name, text, kind=float):
    import math

    from ..errors import ParameterError

    v = _num(name, text, kind)
    if not (math.isfinite(v) and v > 0):
        raise ParameterError(name, text, "must be a finite number > 0")
    return v


def run(args) -> int:
    from ..errors import ParameterError
    from ..experiments.budget import check, frames_estimate
    from ..mechanism import load_mechanism
    from ..plots.animation import SUFFIXES, animate, frame_count
    from ..results.load import load_runs
    from ..results.writing import claim_output_file

    out = claim_output_file(args.out, "--out")  # a folder, a device, read-only: refused
    if out.suffix.lower() not in SUFFIXES:
        raise ParameterError("--out", args.out, f"must end in one of {', '.join(SUFFIXES)}")
    fps = _positive("--fps", args.fps)
    speed = _positive("--speed", args.speed)
    dpi = _positive("--dpi", args.dpi)
    frames = None if args.frames is None else _num("--frames", args.frames, int)
    if frames is not None and frames < 2:
        raise ParameterError("--frames", frames, "must be an integer >= 2")
    runs, settings = load_runs(args.results)
    if args.controller:
        bad = [c for c in args.controller if c not in runs]
        if bad:
            raise ParameterError("--controller", bad[0], f"must be one of {sorted(runs)}")
        runs = {c: runs[c] for c in args.controller}
    mech_name = args.mechanism or settings.get("mechanism") or "shang2009"
    mech = load_mechanism(mech_name, task="any")  # a platform: drawn as one
    n = next(iter(runs.values())).qa.shape[1]
    if mech.n != n:
        raise ParameterError("--mechanism", mech_name, f"must have {n} chains like the runs")
    m = next(iter(runs.values())).qe.shape[1]
    if mech.task_dim != m:
        kind = "a platform machine (pose [px, py, phi])" if m == 3 else "a point machine"
        raise ParameterError("--mechanism", mech_name, f"must be {kind}, like the runs")
    T = max(float(r.t[-1]) for r in runs.values())
    count = frame_count(T, fps, frames, speed)
    field, value = ("--frames", frames) if frames is not None else ("--fps / --speed", args.fps)
    if frames is None and speed != 1:
        value = f"{args.fps} / {args.speed}"
    check(
        field if dpi <= 100 else f"{field} at --dpi",
        value if dpi <= 100 else f"{value} at {args.dpi}",
        frames_estimate(count, len(runs), dpi, kept=out.suffix.lower() != ".mp4"),
    )
    count = animate(
        runs,
        mech,
        out,
        fps=fps,
        frames=frames,
        speed=speed,
        dpi=dpi,
        title=settings.get("title", ""),
    )
    print(f"wrote {Path(args.out)} ({count} frames of {', '.join(runs)})")
    return 0
