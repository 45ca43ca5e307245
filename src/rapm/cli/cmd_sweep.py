"""``rapm sweep EXPERIMENT.toml --grid NAME=v1,v2``: gains x scenarios x seeds, per cell."""

from __future__ import annotations

import csv
import io
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from .. import __version__
from ..errors import ParameterError
from ._light import SWEEP_AFTER as DEFAULT_AFTER
from ._light import command_parser
from .cmd_tune import _int

if TYPE_CHECKING:
    pass

from ._figargs import add_figure_args, figure_options

EXECUTORS = ("local", "dask", "ray")
#: Tries again a run that raised, at most (a run that raises 10 times will raise again).
MAX_RETRIES = 10


def parse_grid(items: list[str]) -> dict:
    """``["R=0,10,30", "map=transpose,pinv"]`` -> ``{"R": [0.0, 10.0, 30.0], "map": [...]}``;
    a value that parses as a number is a float, anything else a string."""
    grid: dict[str, list] = {}
    for text in items:
        name, sep, rest = text.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ParameterError("--grid", text, "must be NAME=v1,v2,... (e.g. R=0,10,30)")
        if name in grid:
            raise ParameterError("--grid", text, f"option {name!r} is given twice")
        raw = [v.strip() for v in rest.split(",")]
        if not rest.strip() or any(not v for v in raw):
            raise ParameterError("--grid", text, "needs a non-empty comma list of values")
        vals = []
        for v in raw:
            try:
                x = float(v)
            except ValueError:
                vals.append(v)
                continue
            if not math.isfinite(x):
                raise ParameterError("--grid", text, "numbers must be finite")
            vals.append(x)
        grid[name] = vals
    return grid


def _float(name: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ParameterError(name, text, "must be a number [s]") from None
    if not math.isfinite(v) or v < 0:
        raise ParameterError(name, text, "must be a finite number >= 0 [s]")
    return v


def register(sub) -> None:
    p = command_parser(
        sub,
        "sweep",
        description="Runs the experiment of FILE for every combination of the --grid values "
        "(Cartesian product; they override or extend the file's [controller] options), on "
        "each --scenario, with --seeds plant draws per cell (seeded from the file's seed), "
        "on all cores (or on a Dask or Ray cluster: --executor, --address), and writes "
        "sweep.csv, sweep.json, sweep.md, runs.parquet (one row per run: settings, seed, "
        "verdict, metrics), sweep_heatmap and sweep_distributions figures (and runs.csv "
        "with --runs) into DIR. A deterministic scenario (ideal) runs one seed per cell. "
        "Per cell: the fraction of stable runs and mean/std/min/max over "
        "the stable runs of the RMS tracking, coordination and task errors, the max task "
        "error, the peak torque and the control energy, after --after seconds.",
    )
    p.add_argument("experiment", help="experiment TOML file (see examples/)")
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="NAME=v1,v2,...",
        help="a controller option and its values (repeatable); numbers are floats, "
        "anything else a string, e.g. --grid R=0,10,30 --grid map=transpose,pinv; "
        "kind=NAME,... varies the controller itself (registered names, module:Class or "
        "a variant such as coordination_pinv; a kind other than the file's starts from "
        "its own defaults)",
    )
    p.add_argument(
        "--scenario",
        action="append",
        default=[],
        metavar="S",
        help="plant scenario (repeatable; default: the file's): ideal, realistic, "
        "realistic-PART or a comma list of parts",
    )
    p.add_argument("--seeds", default="10", metavar="N", help="runs per cell (default 10)")
    p.add_argument(
        "--after",
        default=str(DEFAULT_AFTER),
        metavar="T",
        help=f"metrics window start [s] (default {DEFAULT_AFTER})",
    )
    p.add_argument(
        "--workers",
        default=None,
        metavar="W",
        help="local threads, or workers of a local Dask/Ray cluster (default: all cores)",
    )
    p.add_argument(
        "--executor",
        default="local",
        choices=EXECUTORS,
        help="where the runs go: local threads, Dask or Ray (extras rapm[dask], rapm[ray]; "
        "see docs/cluster.md) (default: local)",
    )
    p.add_argument(
        "--address",
        default=None,
        metavar="A",
        help="the cluster to use: a Dask scheduler (tcp://host:8786) or a Ray address "
        "(auto, ray://host:10001); default: start a local one",
    )
    p.add_argument(
        "--retries", default="1", metavar="K", help="tries again a run that raised (default 1)"
    )
    p.add_argument("--runs", action="store_true", help="also write runs.csv, one row per run")
    p.add_argument("--out", default="results", help="output folder (default: results)")
    add_figure_args(p)
    p.set_defaults(func=run_cmd)


def _cell(x) -> str:
    if isinstance(x, float):
        return "" if not math.isfinite(x) else repr(x)
    return str(x)


def _csv(columns: list[str], rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_cell(r[c]) for c in columns])
    return buf.getvalue()


def _label(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _f(x, scale=1.0, fmt="{:.3f}"):
    return "—" if not math.isfinite(x) else fmt.format(x * scale)


def _ms(cell: dict, name: str, scale: float, fmt: str) -> str:
    m, s = cell[f"{name}_mean"], cell[f"{name}_std"]
    if not math.isfinite(m):
        return "—"
    return _f(m, scale, fmt) + ("" if not math.isfinite(s) else " ± " + _f(s, scale, fmt))


def _verdict_counts(c: dict) -> str:
    """``"ok 3/5, saturated 2, chattering 2"``: the cell's verdict counts."""
    n = c["n_runs"]
    words = [f"ok {c.get('n_ok', 0)}/{n}"]
    for k in ("diverged", "stopped_safely", "saturated", "chattering", "poor_tracking"):
        if c.get(f"n_{k}"):
            words.append(f"{k.replace('_', ' ')} {c[f'n_{k}']}")
    for k in ("fault_detected", "reconfigured"):
        if c.get(f"n_{k}"):
            words.append(f"{k.replace('_', ' ')} {c[f'n_{k}']}")
    return ", ".join(words)


def sweep_table(res) -> str:
    """The per-cell markdown table (mean ± std over the stable runs)."""
    params = res.sweep.parameters
    head = [
        *params,
        "scenario",
        "stable",
        "verdicts",
        "RMS e_a (10⁻³ rad)",
        "RMS ε_a (10⁻³ rad)",
        "RMS task err (mm)",
        "max task err (mm)",
        "peak τ (N·m)",
        "∫τᵀτ dt",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for c in res.cells:
        vals = [_label(c[p]) for p in params]
        lines.append(
            "| "
            + " | ".join(
                [
                    *vals,
                    c["scenario"],
                    f"{c['n_stable']}/{c['n_runs']}",
                    _verdict_counts(c),
                    _ms(c, "mean_rms_tracking_error_rad", 1e3, "{:.3f}"),
                    _ms(c, "mean_rms_coordination_error_rad", 1e3, "{:.3f}"),
                    _ms(c, "rms_task_error_m", 1e3, "{:.3f}"),
                    _ms(c, "max_task_error_m", 1e3, "{:.3f}"),
                    _ms(c, "max_peak_torque_Nm", 1, "{:.2f}"),
                    _ms(c, "control_energy", 1, "{:.3g}"),
                ]
            )
            + " |"
        )
    return "\n".join(lines)


def run_cmd(args) -> int:
    from ..results.writing import claim_output

    with claim_output(args.out) as rd:
        return _run(args, rd)


def _run(args, rd) -> int:
    from ..experiments.budget import check_experiment_work
    from ..experiments.executors import map_runs
    from ..experiments.run import load_experiment
    from ..plots.sweep import sweep_figures
    from ..results.output import provenance, write_json
    from ..results.tables import TABLE, runs_frame, write_table
    from ..studies.sweep import Sweep, aggregate, run_scalars
    from ._progress import progress

    grid = parse_grid(args.grid)
    seeds = _int("--seeds", args.seeds, 1)
    after = _float("--after", args.after)
    workers = None if args.workers is None else _int("--workers", args.workers, 1)
    retries = _int("--retries", args.retries, 0)
    if retries > MAX_RETRIES:
        raise ParameterError(
            "--retries", retries, f"must be an integer in [0, {MAX_RETRIES}] (tries per run)"
        )
    formats, dpi = figure_options(args)
    if args.address is not None and args.executor == "local":
        raise ParameterError("--address", args.address, "needs --executor dask or ray")
    if workers is not None and workers > 256:
        raise ParameterError("--workers", workers, "must be an integer in [1, 256]")
    exp = load_experiment(args.experiment)
    from ._cluster import check_address

    check_address(args.executor, args.address)  # before the work: quickly, in one line
    cells = math.prod(len(v) for v in grid.values()) * max(1, len(args.scenario))
    check_experiment_work(
        exp, cells * seeds, "--seeds x --grid x --scenario", f"{seeds} x {cells} cells"
    )
    sweep = Sweep(exp, grid, tuple(args.scenario), seeds=seeds, root_seed=exp.seed, after=after)
    notes = [
        f"scenario {name} is deterministic (it draws nothing from the seed): one run per "
        f"cell instead of {sweep.seeds}, whose std is undefined"
        for name in sweep.deterministic_scenarios
        if sweep.seeds > 1
    ]
    for n in notes:
        print(f"rapm sweep: note: {n}", file=sys.stderr)
    runs = sweep.experiments()
    with progress(sweep.n_runs, f"sweep ({args.executor})", "run") as update:
        rows = map_runs(
            [e for _, e in runs],
            args.executor,
            args.address,
            workers=workers,
            retries=retries,
            progress=update,
            after=sweep.after,
        )
    res = aggregate(sweep, rows, keep_runs=args.runs)
    errors = [r for r in rows if r.get("error")]
    if errors:
        print(
            f"rapm sweep: {len(errors)} run(s) raised and are recorded as failed "
            f"(column 'error' of {TABLE}); first: {errors[0]['failure']}",
            file=sys.stderr,
        )
    grid_text = (
        " ".join(f"{n}={','.join(_label(v) for v in vs)}" for n, vs in sweep.grid) or "(none)"
    )
    title = (
        f"{Path(args.experiment).name}: "
        + ("" if "kind" in sweep.parameters else f"{exp.controller}, ")
        + f"grid {grid_text}, "
        f"{sweep.seeds} seeds per cell (root seed {sweep.root_seed}), metrics after "
        f"{sweep.after:g} s"
    )
    text = (
        f"# Sweep: {title}\n\n"
        + sweep_table(res)
        + "\n\nmean ± sample std over the stable runs of each cell; — : no stable run "
        "(or one, for the std).\n" + "".join(f"\nNote: {n}.\n" for n in notes)
    )
    settings = {
        **sweep.settings(),
        "workers": workers,
        "executor": args.executor,
        "address": args.address,
        "retries": retries,
    }
    layout = sweep.cells()

    def kind_column(c):  # a grid over the kind: the value as given (e.g. a variant's name)
        opts = layout[c][0]
        return {"controller.kind": opts["kind"]} if "kind" in opts else {}

    df = runs_frame(
        [e.settings() for _, e in runs],
        rows,
        [
            {"cell": c, **kind_column(c), **run_scalars(m)}
            for (c, _), m in zip(runs, rows, strict=True)
        ],
    )
    rd.path("sweep.csv").write_text(_csv(res.columns, res.cells))
    if res.runs is not None:
        rd.path("runs.csv").write_text(_csv(res.run_columns, res.runs))
    rd.path("sweep.md").write_text(text)
    write_table(
        rd.path(TABLE),
        df,
        {"command": "rapm sweep", "settings": settings, "provenance": provenance()},
    )
    sweep_figures(df, sweep.parameters, rd.tmp, title, formats, dpi)
    write_json(
        rd.path("sweep.json"),
        {
            "command": "rapm sweep",
            "experiment_file": str(args.experiment),
            "rapm_version": __version__,
            "title": title,
            "settings": settings,
            "provenance": provenance(),
            "notes": notes,
            "columns": res.columns,
            "cells": res.cells,
        },
    )
    files = rd.commit()
    print(text)
    print(f"wrote {', '.join(files)} to {args.out}/")
    if rows and len(errors) == len(rows):  # nothing was measured: not a result
        print(
            f"rapm sweep: every one of the {len(rows)} runs raised (recorded in {TABLE}); "
            "exit status 1",
            file=sys.stderr,
        )
        return 1
    return 0
