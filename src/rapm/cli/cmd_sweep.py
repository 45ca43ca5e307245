"""``rapm sweep EXPERIMENT.toml --grid NAME=v1,v2``: gains x scenarios x seeds, per cell."""

from __future__ import annotations

import csv
import io
import math
import sys
from pathlib import Path

from tqdm import tqdm

from .. import __version__
from ..errors import ParameterError
from ..experiments.output import ResultDir, provenance, write_json
from ..experiments.run import load_experiment
from ..experiments.sweep import DEFAULT_AFTER, Sweep, SweepResult, run_sweep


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


def _int(name: str, text: str, lo: int) -> int:
    try:
        v = int(text)
    except ValueError:
        raise ParameterError(name, text, f"must be an integer >= {lo}") from None
    if v < lo:
        raise ParameterError(name, v, f"must be an integer >= {lo}")
    return v


def _float(name: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ParameterError(name, text, "must be a number [s]") from None
    return v


def register(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="sweep controller options x scenarios x seeds and aggregate per cell",
        description="Runs the experiment of FILE for every combination of the --grid values "
        "(Cartesian product; they override or extend the file's [controller] options), on "
        "each --scenario, with --seeds plant draws per cell (seeded from the file's seed), "
        "on all cores, and writes sweep.csv, sweep.json and sweep.md (and runs.csv with "
        "--runs) into DIR. Per cell: the fraction of stable runs and mean/std/min/max over "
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
        "anything else a string, e.g. --grid R=0,10,30 --grid map=transpose,pinv",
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
    p.add_argument("--workers", default=None, metavar="W", help="threads (default: all cores)")
    p.add_argument("--runs", action="store_true", help="also write runs.csv, one row per run")
    p.add_argument("--out", default="results", help="output folder (default: results)")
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


def sweep_table(res: SweepResult) -> str:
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
    grid = parse_grid(args.grid)
    seeds = _int("--seeds", args.seeds, 1)
    after = _float("--after", args.after)
    workers = None if args.workers is None else _int("--workers", args.workers, 1)
    exp = load_experiment(args.experiment)
    sweep = Sweep(exp, grid, tuple(args.scenario), seeds=seeds, root_seed=exp.seed, after=after)
    with tqdm(
        total=sweep.n_runs,
        unit="run",
        desc="sweep",
        disable=None,
        file=sys.stderr,
        leave=False,
    ) as bar:
        res = run_sweep(sweep, workers=workers, progress=bar.update, keep_runs=args.runs)
    grid_text = (
        " ".join(f"{n}={','.join(_label(v) for v in vs)}" for n, vs in sweep.grid) or "(none)"
    )
    title = (
        f"{Path(args.experiment).name}: {exp.controller}, grid {grid_text}, "
        f"{sweep.seeds} seeds per cell (root seed {sweep.root_seed}), metrics after "
        f"{sweep.after:g} s"
    )
    text = (
        f"# Sweep: {title}\n\n"
        + sweep_table(res)
        + "\n\nmean ± sample std over the stable runs of each cell; — : no stable run "
        "(or one, for the std).\n"
    )
    with ResultDir(Path(args.out)) as rd:
        rd.path("sweep.csv").write_text(_csv(res.columns, res.cells))
        if res.runs is not None:
            rd.path("runs.csv").write_text(_csv(res.run_columns, res.runs))
        rd.path("sweep.md").write_text(text)
        write_json(
            rd.path("sweep.json"),
            {
                "command": "rapm sweep",
                "experiment_file": str(args.experiment),
                "rapm_version": __version__,
                "settings": {**sweep.settings(), "workers": workers},
                "provenance": provenance(),
                "columns": res.columns,
                "cells": res.cells,
            },
        )
        files = rd.commit()
    print(text)
    print(f"wrote {', '.join(files)} to {args.out}/")
    return 0
