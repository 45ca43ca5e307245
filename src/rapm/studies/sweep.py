"""Sweeps: a grid of controller options x scenarios x seeds, aggregated per cell.

A :class:`Sweep` is the frozen record of one sweep: a base :class:`~.run.Experiment`
(mechanism, trajectory, controller kind, fixed options, sample time...), a grid of
controller options whose Cartesian product gives the *combinations*
(``{"R": [0, 10, 30], "Kd": [105, 210]}`` -> 6), a list of scenarios and a number of
seeds. The grid may also vary the controller itself: the name ``kind`` takes controller
kinds (``kind=apd,mypkg.laws:MyLaw``: any registered name, ``module:Class`` or a
variant's row name such as ``coordination_pinv``, :func:`rapm.control.registry.variant`);
a cell whose kind is not the base experiment's starts from that law's defaults (the
base's ``controller_options`` belong to its own law), and the other grid options apply
to every kind (each combination is checked by building its controller). A *cell* is
one combination on one scenario; it runs ``seeds`` experiments
whose plant draws come from :func:`.batch.seeded` with the sweep's ``root_seed``. Every
cell uses the same seeds (common random numbers: the cells differ in the gains and the
scenario, not in the draw of the plant), so a difference between two cells is not
seed noise.

:func:`run_sweep` runs every run of every cell in one :func:`.batch.run_batch` (all
cores, threads) and :func:`aggregate` turns the per-run metrics into per-cell figures:
the fraction of stable runs, the count of each verdict (``n_ok``, ``n_saturated``,
``n_chattering``...: :data:`VERDICT_COUNTS`) and, over the **stable** runs only, mean / std (sample,
``ddof=1``; NaN with fewer than 2 stable runs) / min / max of each of
:data:`RUN_METRICS`, computed over ``t >= after``. A cell with no stable run has NaN
aggregates. Cells are ordered combination-major (the grid's first parameter varying
slowest, as :func:`itertools.product`), scenario-minor. On a deterministic scenario
(:func:`is_deterministic`: ``ideal``, or quantization/delay/saturation alone) every
seed gives the same plant, so its cells run one seed, not ``seeds`` (their std is NaN:
there is no spread to estimate);
:attr:`Sweep.deterministic_scenarios` names them.

On a cluster, ``run_sweep(sweep, executor="dask" | "ray", address=...)``, or run the
same list of runs anywhere and aggregate here::

    from rapm.experiments.executors import map_runs
    exps = [e for _, e in sweep.experiments()]     # [(cell index, Experiment), ...]
    rows = map_runs(exps, "dask", client, after=sweep.after)   # or "ray"
    cells = aggregate(sweep, rows)

This module is pure: no printing, no files (``rapm sweep`` writes them).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ..control.registry import make_controller, variant
from ..errors import ParameterError
from ..experiments.batch import run_batch, seeded
from ..experiments.run import Experiment
from ..mechanism import load_mechanism
from ..simulation.scenario import Scenario, from_spec

#: The grid name that varies the controller kind instead of an option.
KIND = "kind"

#: Per-run scalars a sweep aggregates (all over ``t >= after``): the mean over joints of
#: the RMS joint tracking and coordination errors, the RMS and max task error, the
#: largest peak torque of any joint, and the control energy ``int tau^T tau dt``.
RUN_METRICS = (
    "mean_rms_tracking_error_rad",
    "mean_rms_coordination_error_rad",
    "rms_task_error_m",
    "max_task_error_m",
    "max_peak_torque_Nm",
    "control_energy",
    "rms_internal_torque_Nm",
)

#: Verdicts counted per cell (:mod:`rapm.simulation.verdicts`): ``n_ok``, ``n_diverged``...
VERDICT_COUNTS = (
    "ok",
    "diverged",
    "stopped_safely",
    "saturated",
    "chattering",
    "poor_tracking",
    "infeasible_torque",
    "fault_detected",
    "reconfigured",
)


def verdict_flags(m: dict) -> dict:
    """``{name: bool}`` of :data:`VERDICT_COUNTS` for one run's metrics dict."""
    v = m.get("verdicts") or {}
    out = {k: bool(v.get(k, False)) for k in VERDICT_COUNTS if k in v}
    out["ok"] = bool(m.get("ok", v.get("ok", False)))
    out["fault_detected"] = v.get("fault_detected_at_s") is not None
    out["reconfigured"] = v.get("reconfigured_at_s") is not None
    return {k: out.get(k, False) for k in VERDICT_COUNTS}


#: The statistics of each of :data:`RUN_METRICS` over a cell's stable runs.
STATS = ("mean", "std", "min", "max")

DEFAULT_AFTER = 0.3


def is_deterministic(scenario: Scenario) -> bool:
    """True when ``scenario`` draws nothing from the seed (no parameter, friction or
    calibration error): every seed gives the same plant, so one run per cell says all
    that ``seeds`` runs would (quantization, delay, saturation and a Stribeck peak are
    deterministic)."""
    return (
        scenario.parameter_error == 0
        and scenario.friction_error == 0
        and scenario.base_error == 0
        and scenario.length_error == 0
    )


def run_scalars(m: dict) -> dict:
    """The :data:`RUN_METRICS` of one run's metrics dict (NaN where it has none)."""

    def mean(v):
        return float(np.mean(v)) if v is not None else math.nan

    def num(v):
        return float(v) if v is not None else math.nan

    return {
        "mean_rms_tracking_error_rad": mean(m.get("rms_tracking_error_rad")),
        "mean_rms_coordination_error_rad": mean(m.get("rms_coordination_error_rad")),
        "rms_task_error_m": num(m.get("rms_task_error_m")),
        "max_task_error_m": num(m.get("max_task_error_m")),
        "max_peak_torque_Nm": (
            float(np.max(m["peak_torque_Nm"])) if m.get("peak_torque_Nm") is not None else math.nan
        ),
        "control_energy": num(m.get("control_energy")),
        "rms_internal_torque_Nm": num(m.get("rms_internal_torque_Nm")),
    }


def _stats(values: list[float]) -> dict:
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return dict.fromkeys(STATS, math.nan)
    return {
        "mean": float(np.mean(a)),
        "std": float(np.std(a, ddof=1)) if a.size > 1 else math.nan,
        "min": float(np.min(a)),
        "max": float(np.max(a)),
    }


def _check_value(name: str, v):
    if isinstance(v, str):
        if not v:
            raise ParameterError(f"grid.{name}", v, "values must be non-empty")
        return v
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ParameterError(f"grid.{name}", v, "values must be numbers or strings")
    if not math.isfinite(float(v)):
        raise ParameterError(f"grid.{name}", v, "values must be finite numbers")
    return float(v) if isinstance(v, (float, np.floating)) else int(v)


def _normalise_grid(grid) -> tuple[tuple[str, tuple], ...]:
    items = grid.items() if isinstance(grid, Mapping) else grid
    out, seen = [], set()
    for item in items:
        try:
            name, values = item
        except (TypeError, ValueError):
            raise ParameterError("grid", item, "must map option names to lists of values") from None
        if not isinstance(name, str) or not name:
            raise ParameterError("grid", name, "option names must be non-empty strings")
        if name in seen:
            raise ParameterError(f"grid.{name}", values, "is given twice")
        seen.add(name)
        if isinstance(values, (str, bytes)) or not isinstance(values, Sequence):
            raise ParameterError(f"grid.{name}", values, "must be a list of values")
        if len(values) == 0:
            raise ParameterError(f"grid.{name}", values, "must have at least one value")
        vals = tuple(_check_value(name, v) for v in values)
        if len(set(vals)) != len(vals):
            raise ParameterError(f"grid.{name}", list(values), "has a repeated value")
        out.append((name, vals))
    return tuple(out)


@dataclass(frozen=True)
class Sweep:
    """Every setting of one sweep; validated on construction.

    ``grid`` maps controller option names to lists of values (numbers or strings); it
    overrides or extends ``base.controller_options``, and every combination is checked
    by building its controller once (an unknown option or a bad value raises the
    :class:`~rapm.errors.ParameterError` that names it). ``scenarios`` are specs of
    :func:`rapm.simulation.scenario.from_spec` or :class:`Scenario` objects; empty means
    the base experiment's own. ``seeds`` runs per cell, drawn as
    ``seeded(cell_experiment, seeds, root_seed)``. ``after`` [s] starts the metrics
    window. Stored normalised: ``grid`` as a tuple of ``(name, values)`` pairs,
    ``scenarios`` as a tuple of :class:`Scenario`.
    """

    base: Experiment
    grid: tuple = ()
    scenarios: tuple = ()
    seeds: int = 1
    root_seed: int = 0
    after: float = DEFAULT_AFTER
    _seeds: tuple = field(default=(), init=False, repr=False, compare=False)

    def __post_init__(self):
        if not isinstance(self.base, Experiment):
            raise ParameterError("base", type(self.base).__name__, "must be an Experiment")
        set_ = object.__setattr__  # frozen: normalise in place once
        set_(self, "grid", _normalise_grid(self.grid))
        specs = (self.scenarios,) if isinstance(self.scenarios, (str, Scenario)) else self.scenarios
        scs = []
        for s in specs or (self.base.scenario,):
            if isinstance(s, Scenario):
                scs.append(s)
            else:  # a spec keeps the experiment's faults (an experiment file's [[fault]])
                bs = self.base.scenario
                scs.append(
                    replace(from_spec(s), faults=bs.faults, fault_tolerance=bs.fault_tolerance)
                )  # from_spec raises naming a bad spec
        names = [s.name for s in scs]
        dup = next((n for n in names if names.count(n) > 1), None)
        if dup is not None:
            raise ParameterError("scenarios", names, f"scenario {dup!r} is given twice")
        set_(self, "scenarios", tuple(scs))
        for name, v in (("seeds", self.seeds), ("root_seed", self.root_seed)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise ParameterError(name, v, "must be an integer")
        if self.seeds < 1:
            raise ParameterError("seeds", self.seeds, "must be an integer >= 1")
        if self.root_seed < 0:
            raise ParameterError("root_seed", self.root_seed, "must be an integer >= 0")
        set_(self, "seeds", int(self.seeds))
        set_(self, "root_seed", int(self.root_seed))
        T = self.base.duration or self.base.trajectory.duration
        a = self.after
        if isinstance(a, bool) or not isinstance(a, (int, float)) or not (0 <= a < T):
            raise ParameterError("after", a, f"must be a number in [0, {T:g}) [s] (the duration)")
        set_(self, "after", float(a))
        for name, vals in self.grid:
            if name == KIND and not all(isinstance(v, str) for v in vals):
                raise ParameterError(
                    f"grid.{KIND}", list(vals), "must be controller names or 'module:Class'"
                )
        b = self.base
        model = load_mechanism(b.model or b.mechanism, task="any")
        for opts in self.combinations():
            kind, options = self.controller_of(opts)
            make_controller(kind, model, b.trajectory, b.sample_time, **options)
        set_(self, "_seeds", tuple(e.seed for e in seeded(b, self.seeds, self.root_seed)))

    # ------------------------------------------------------------------ layout
    @property
    def parameters(self) -> list[str]:
        """The grid's option names, in order."""
        return [name for name, _ in self.grid]

    def combinations(self) -> list[dict]:
        """The Cartesian product of the grid: one options dict per combination."""
        names = self.parameters
        return [dict(zip(names, vals, strict=True)) for vals in itertools.product(*self.values())]

    def values(self) -> list[tuple]:
        return [vals for _, vals in self.grid]

    def cells(self) -> list[tuple[dict, Scenario]]:
        """``(options, scenario)`` per cell, combination-major."""
        return [(opts, sc) for opts in self.combinations() for sc in self.scenarios]

    @property
    def seed_values(self) -> list[int]:
        """The plant seeds every cell runs (from ``SeedSequence(root_seed)``)."""
        return list(self._seeds)

    def cell_seeds(self, scenario: Scenario) -> list[int]:
        """The seeds a cell on ``scenario`` runs: all of them, or only the first on a
        deterministic scenario (:func:`is_deterministic`)."""
        return list(self._seeds[:1] if is_deterministic(scenario) else self._seeds)

    @property
    def deterministic_scenarios(self) -> list[str]:
        """The names of the scenarios whose cells run once (they draw nothing)."""
        return [s.name for s in self.scenarios if is_deterministic(s)]

    @property
    def n_runs(self) -> int:
        return sum(len(self.cell_seeds(sc)) for _, sc in self.cells())

    def controller_of(self, options: dict) -> tuple[str, dict]:
        """``(kind, controller options)`` of the combination ``options``: the grid's
        ``kind`` (a variant adds its options) or the base's, and the base's options only
        for the base's own kind, the other grid options on top."""
        b = self.base
        opts = {k: v for k, v in options.items() if k != KIND}
        if KIND not in options:
            return b.controller, {**b.controller_options, **opts}
        kind, fixed = variant(options[KIND])
        own = dict(b.controller_options) if kind == b.controller else {}
        return kind, {**own, **fixed, **opts}

    def cell_experiment(self, options: dict, scenario: Scenario) -> Experiment:
        kind, opts = self.controller_of(options)
        return replace(self.base, scenario=scenario, controller=kind, controller_options=opts)

    def experiments(self) -> list[tuple[int, Experiment]]:
        """Every run as ``(cell index, Experiment)``, cell by cell, seeds within."""
        out = []
        for c, (opts, sc) in enumerate(self.cells()):
            cell = self.cell_experiment(opts, sc)
            out.extend((c, replace(cell, seed=s)) for s in self.cell_seeds(sc))
        return out

    def settings(self) -> dict:
        return {
            "base_experiment": self.base.settings(),
            "grid": {name: list(vals) for name, vals in self.grid},
            "scenarios": [s.settings() for s in self.scenarios],
            "seeds": self.seeds,
            "root_seed": self.root_seed,
            "seed_values": self.seed_values,
            "deterministic_scenarios": self.deterministic_scenarios,
            "runs_per_cell": "seeds, or 1 on a deterministic scenario (it draws nothing)",
            "after_s": self.after,
            "n_cells": len(self.cells()),
            "n_runs": self.n_runs,
            "std": "sample standard deviation (ddof=1) over the stable runs of a cell",
        }


@dataclass
class SweepResult:
    """The per-cell aggregates (and, if asked, the per-run rows) of a sweep."""

    sweep: Sweep
    cells: list[dict]
    runs: list[dict] | None = None
    records: list[dict] | None = None  # the per-run metrics dicts, as run (if kept)

    @property
    def columns(self) -> list[str]:
        """The keys of a cell, in table order."""
        return cell_columns(self.sweep)

    @property
    def run_columns(self) -> list[str]:
        return run_columns(self.sweep)


def cell_columns(sweep: Sweep) -> list[str]:
    head = [*sweep.parameters, "scenario", "n_runs", "n_stable", "stable_fraction"]
    head += [f"n_{v}" for v in VERDICT_COUNTS]
    return head + [f"{m}_{s}" for m in RUN_METRICS for s in STATS] + ["first_failure"]


def run_columns(sweep: Sweep) -> list[str]:
    head = ["cell", *sweep.parameters, "scenario", "index", "seed", "stable", "failure"]
    return [*head, "ok", "verdict", *RUN_METRICS]


def aggregate(sweep: Sweep, rows: Sequence[dict], keep_runs: bool = False) -> SweepResult:
    """Per-cell aggregates of ``rows``: the metrics dicts of ``sweep.experiments()``, in
    that order (what :func:`.batch.run_batch` or ``run_one`` per run return)."""
    runs = sweep.experiments()
    if len(rows) != len(runs):
        raise ParameterError("rows", len(rows), f"must be one per run of the sweep ({len(runs)})")
    cells_layout = sweep.cells()
    per_cell: list[list[tuple[dict, dict]]] = [[] for _ in cells_layout]
    run_rows = []
    for i, ((c, exp), m) in enumerate(zip(runs, rows, strict=True)):
        if m.get("seed", exp.seed) != exp.seed:
            raise ParameterError(f"rows[{i}].seed", m.get("seed"), f"must be {exp.seed}")
        s = run_scalars(m)
        per_cell[c].append((m, s))
        if keep_runs:
            opts, sc = cells_layout[c]
            run_rows.append(
                {
                    "cell": c,
                    **opts,
                    "scenario": sc.name,
                    "index": i,
                    "seed": exp.seed,
                    "stable": bool(m["stable"]),
                    "failure": m.get("failure", ""),
                    "ok": bool(m.get("ok", False)),
                    "verdict": m.get("verdict", ""),
                    **s,
                }
            )
    cells = []
    for (opts, sc), members in zip(cells_layout, per_cell, strict=True):
        stable = [s for m, s in members if m["stable"]]
        fails = [m.get("failure", "") for m, _ in members if not m["stable"]]
        cell = {
            **opts,
            "scenario": sc.name,
            "n_runs": len(members),
            "n_stable": len(stable),
            "stable_fraction": len(stable) / len(members),
        }
        flags = [verdict_flags(m) for m, _ in members]
        cell.update({f"n_{k}": sum(f[k] for f in flags) for k in VERDICT_COUNTS})
        for name in RUN_METRICS:
            st = _stats([s[name] for s in stable])
            cell.update({f"{name}_{k}": st[k] for k in STATS})
        cell["first_failure"] = fails[0] if fails else ""
        cells.append(cell)
    return SweepResult(sweep, cells, run_rows if keep_runs else None, list(rows))


def run_sweep(
    sweep: Sweep,
    workers: int | None = None,
    progress: Callable[[int], object] | None = None,
    keep_runs: bool = False,
    executor: str | None = None,
    address=None,
) -> SweepResult:
    """Run every run of ``sweep`` with :func:`.batch.run_batch` (threads, ``workers``
    default all cores; ``progress`` is called with the number of runs finished) and
    return the per-cell aggregates; ``keep_runs`` also keeps one row per run.
    ``executor``/``address``: run them on ``"local"``, ``"dask"`` or ``"ray"``
    (:mod:`.executors`)."""
    exps = [e for _, e in sweep.experiments()]
    rows = run_batch(
        exps,
        workers=workers,
        after=sweep.after,
        progress=progress,
        executor=executor,
        address=address,
    )
    return aggregate(sweep, rows, keep_runs=keep_runs)
