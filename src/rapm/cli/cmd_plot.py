"""``rapm plot DIR``: re-draw the figures of a results folder without rerunning it."""

from __future__ import annotations

import json
from pathlib import Path

from ._figargs import add_figure_args, figure_options
from ._light import command_parser


def register(sub) -> None:
    p = command_parser(
        sub,
        "plot",
        description="Reads what rapm reproduce, simulate, sweep, stability or identify wrote "
        "into DIR (results.npz; runs.parquet and sweep.json; stability.json; torques.npz) and "
        "draws its figures again, in the --format and --dpi asked for, into --out (default: "
        "DIR itself).",
    )
    p.add_argument("dir", help="a results folder")
    p.add_argument("--out", default=None, help="where to write the figures (default: DIR)")
    add_figure_args(p)
    p.set_defaults(func=run)


#: The files ``rapm plot`` reads (checked against the folder's manifest first).
DATA_FILES = ("results.npz", "runs.parquet", "sweep.json", "stability.json", "torques.npz")


def _json(path: Path) -> dict:
    from ..results.load import ResultsFolderError

    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ResultsFolderError(f"{path}: not readable JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise ResultsFolderError(f"{path}: not a rapm result (a JSON object expected)")
    return doc


def redraw(d: Path, out: Path, formats, dpi) -> list[str]:
    """Every figure the folder ``d`` can give, into ``out``; the file names."""
    import numpy as np

    names: list[str] = []
    if (d / "results.npz").is_file():
        from ..plots.paper import paper_figures
        from ..results.load import load_runs

        runs, settings = load_runs(d)
        names += paper_figures(runs, out, settings.get("title", ""), formats, dpi)
    if (d / "sweep.json").is_file():
        from ..plots.sweep import sweep_figures
        from ..results.tables import load_results

        doc = _json(d / "sweep.json")
        df = load_results(d)
        params = list((doc.get("settings") or {}).get("grid") or {})
        names += sweep_figures(df, params, out, doc.get("title", ""), formats, dpi)
    if (d / "stability.json").is_file():
        from ..plots.stability import stability_figure
        from ..studies.stability import StabilityMap

        doc = _json(d / "stability.json")
        maps = list(doc["maps"])
        sm = StabilityMap(
            doc["R"],
            doc["Ts"],
            maps,
            {m: np.array(doc["maps"][m]["stable"], dtype=bool) for m in maps},
            {m: np.array(doc["maps"][m]["rms_tracking_error_rad"], dtype=float) for m in maps},
            {m: doc["maps"][m]["failure"] for m in maps},
            doc.get("experiment", {}),
        )
        names += stability_figure(sm, out / "stability", doc.get("title", ""), formats, dpi)
    if (d / "torques.npz").is_file():
        from types import SimpleNamespace

        from ..plots.identification import fig_torques
        from ..results.load import BROKEN, ResultsFolderError

        try:
            with np.load(d / "torques.npz", allow_pickle=False) as z:
                res = SimpleNamespace(**{k: z[k] for k in z.files})
        except BROKEN as exc:
            raise ResultsFolderError(
                f"{d / 'torques.npz'}: not readable ({type(exc).__name__}: {exc})"
            ) from None
        res.n = res.tau.shape[1]
        res.residual_rms = float(res.residual_rms)
        res.condition_number_scaled = float(res.condition_number_scaled)
        names += fig_torques(res, out / "torques", str(res.title), formats, dpi)
    return names


def run(args) -> int:
    from ..errors import ParameterError

    formats, dpi = figure_options(args)
    d = Path(args.dir)
    if not d.is_dir():
        raise ParameterError("DIR", args.dir, "must be a results folder")
    from ..results.outpaths import check_figure_dir
    from ..results.resultset import verify_listed

    verify_listed(d, [n for n in DATA_FILES if (d / n).exists()])
    out = check_figure_dir(args.out if args.out else str(d), "--out" if args.out else "DIR")
    names = redraw(d, out, formats, dpi)
    if not names:
        raise ParameterError(
            "DIR",
            args.dir,
            "holds no results.npz, sweep.json + runs.parquet, stability.json or torques.npz "
            "(results of rapm reproduce, simulate, sweep, stability or identify)",
        )
    print(f"wrote {', '.join(names)} to {out}/")
    return 0
