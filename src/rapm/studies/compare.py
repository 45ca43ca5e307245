"""The tuned comparison: every law tuned under the same budget on the same draws,
then compared on held-out draws.

For each scenario and each law of :data:`LAWS` (APD, the coordination controller with
both maps, computed torque), :func:`.tune.run_tuning` tunes the law's gains with the
same objective, statistic, budget, training draws, optimiser and trial budget. Every
tuned law, and every law at its paper (or default) gains for context, then runs on the
same held-out draws, and :func:`compare_laws` reports per metric the mean over the
acceptable held-out draws with a 95 % confidence interval of the mean (Student t), the
paired fraction of held-out draws on which each tuned law beats each other (an
unacceptable run loses to an acceptable one; two unacceptable runs tie), and whether the
budget holds on the held-out draws. A law for which no candidate met the budget is
reported as such, never dropped silently.

Pure: no printing; the studies go where ``study_dir`` says (``rapm compare``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..experiments.batch import run_batch
from ..experiments.run import Experiment
from ..simulation.scenario import Scenario, from_spec
from .tune import TuneResult, run_tuning
from .tuning import (
    SCALARS,
    Budget,
    TuneSpec,
    TuningError,
    acceptable,
    run_draws,
    scalar,
    statistic,
)

#: name -> (kind, paper/default options, tuned params, bounds). The box is the same for
#: both coordination maps, a decade or more either side of the paper's gains.
LAWS = {
    "apd": ("apd", {"Kp": 35000.0, "Kv": 300.0}, ("Kp", "Kv"), ((1e3, 1e6), (10.0, 3000.0))),
    "coordination_pinv": (
        "coordination",
        {"R": 30.0, "P": 100.0, "Kd": 210.0, "map": "pinv"},
        ("R", "P", "Kd"),
        ((0.1, 300.0), (10.0, 1000.0), (20.0, 2000.0)),
    ),
    "coordination_transpose": (
        "coordination",
        {"R": 30.0, "P": 100.0, "Kd": 210.0, "map": "transpose"},
        ("R", "P", "Kd"),
        ((0.1, 300.0), (10.0, 1000.0), (20.0, 2000.0)),
    ),
    "computed_torque": (
        "computed_torque",
        {},
        ("Kp", "Kv"),
        ((1e3, 1e6), (10.0, 3000.0)),
    ),
}

#: The metrics compared on the held-out draws.
COMPARED = ("rms_e_a", "rms_eps_a", "rms_task_error", "max_task_error", "peak_torque", "energy")


def deterministic(scenario: Scenario) -> bool:
    """Whether every seed gives the same plant (no parameter, friction or calibration
    error is drawn)."""
    return not any(
        getattr(scenario, f)
        for f in ("parameter_error", "friction_error", "base_error", "length_error")
    )


@dataclass(frozen=True)
class CompareSpec:
    base: Experiment = field(default_factory=Experiment)
    scenarios: tuple = ("ideal", "realistic")
    laws: tuple = tuple(LAWS)
    objective: str = "rms_e_a"
    statistic: str = "mean"
    budget: Budget | None = field(default_factory=lambda: Budget("peak_torque", "apd-paper"))
    seeds: int = 10
    heldout: int = 30
    trials: int = 90
    optimiser: str = "de-nm"
    root_seed: int = 0
    after: float = 0.3
    margin: float = 0.0

    def __post_init__(self):
        from ..errors import ParameterError

        bad = [law for law in self.laws if law not in LAWS]
        if bad or not self.laws:
            raise ParameterError("laws", bad[0] if bad else "", f"must be among {list(LAWS)}")
        scs = tuple(s if isinstance(s, Scenario) else from_spec(s) for s in self.scenarios)
        object.__setattr__(self, "scenarios", scs)
        for law in self.laws:  # validates everything once, before any run
            self.tune_spec(law, scs[0])

    def draws(self, scenario: Scenario) -> tuple[int, int]:
        """``(training, held-out)`` draws on ``scenario``: one each where the scenario
        draws nothing (every seed gives the same plant, e.g. ``ideal``)."""
        return (1, 1) if deterministic(scenario) else (self.seeds, self.heldout)

    def tune_spec(self, law: str, scenario: Scenario) -> TuneSpec:
        kind, opts, params, bounds = LAWS[law]
        base = replace(self.base, controller=kind, controller_options=dict(opts), scenario=scenario)
        seeds, heldout = self.draws(scenario)
        return TuneSpec(
            base,
            params,
            bounds,
            objective=self.objective,
            statistic=self.statistic,
            budget=self.budget,
            seeds=seeds,
            heldout=heldout,
            root_seed=self.root_seed,
            after=self.after,
            trials=self.trials,
            optimiser=self.optimiser,
            margin=self.margin,
        )

    def settings(self) -> dict:
        return {
            "base_experiment": self.base.settings(),
            "scenarios": [s.name for s in self.scenarios],
            "laws": {
                law: {
                    "kind": LAWS[law][0],
                    "paper_options": LAWS[law][1],
                    "params": list(LAWS[law][2]),
                    "bounds": [list(b) for b in LAWS[law][3]],
                }
                for law in self.laws
            },
            "objective": self.objective,
            "statistic": self.statistic,
            "budget": None if self.budget is None else self.budget.text(),
            "seeds": self.seeds,
            "heldout": self.heldout,
            "trials": self.trials,
            "optimiser": self.optimiser,
            "root_seed": self.root_seed,
            "after_s": self.after,
            "margin": self.margin,
        }


@dataclass
class LawRows:
    """One law's held-out draws: per metric the per-draw values, and which are acceptable."""

    ok: list
    values: dict  # metric -> list per draw


def _rows_of(rows) -> LawRows:
    ok = [acceptable(m) for m, _ in rows]
    vals = {}
    for name in COMPARED:
        window_whole = name in ("peak_torque", "energy", "rms_torque")  # budget-type: whole run
        vals[name] = [scalar(w if (window_whole and w is not None) else m, name) for m, w in rows]
    return LawRows(ok, vals)


def mean_ci(values: Sequence[float], level: float = 0.95):
    """``(mean, lo, hi)``: the mean and a Student-t confidence interval of it."""
    from scipy import stats

    a = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
    if a.size == 0:
        return (math.nan, math.nan, math.nan)
    m = float(np.mean(a))
    if a.size < 2:
        return (m, math.nan, math.nan)
    h = float(stats.t.ppf(0.5 + level / 2, a.size - 1) * np.std(a, ddof=1) / math.sqrt(a.size))
    return (m, m - h, m + h)


def beats(a: LawRows, b: LawRows, metric: str) -> float:
    """Fraction of draws on which ``a`` is better (lower) than ``b`` on ``metric``."""
    x = np.where(a.ok, a.values[metric], np.inf)
    y = np.where(b.ok, b.values[metric], np.inf)
    return float(np.mean(x < y))


def paired_difference(a: LawRows, b: LawRows, metric: str):
    """``(mean, lo, hi, n)`` of ``a - b`` on ``metric`` over the draws where both are
    acceptable: the paired comparison, free of the draw-to-draw spread both share."""
    d = [
        x - y
        for x, y, ga, gb in zip(a.values[metric], b.values[metric], a.ok, b.ok, strict=True)
        if ga and gb
    ]
    return (*mean_ci(d), len(d))


@dataclass
class CompareResult:
    spec: CompareSpec
    tuned: dict = field(default_factory=dict)  # scenario -> law -> TuneResult | str (failure)
    heldout: dict = field(default_factory=dict)  # scenario -> row name -> LawRows
    limits: dict = field(default_factory=dict)  # scenario -> held-out budget limit
    runs: int = 0  # runs made by this invocation
    resumed: int = 0  # study entries answered from existing studies
    wall_s: float = 0.0

    def table(self, scenario: str) -> dict:
        """row -> metric -> (mean, lo, hi) over the acceptable held-out draws, and
        ``"n_ok"``."""
        out = {}
        for row, lr in self.heldout[scenario].items():
            d = {"n_ok": sum(lr.ok), "n": len(lr.ok)}
            for m in COMPARED:
                d[m] = mean_ci([v for v, g in zip(lr.values[m], lr.ok, strict=True) if g])
            out[row] = d
        return out

    def wins(self, scenario: str, metric: str) -> dict:
        rows = {k: v for k, v in self.heldout[scenario].items() if k.endswith("tuned")}
        return {(a, b): beats(rows[a], rows[b], metric) for a in rows for b in rows if a != b}

    def budget_holds(self, scenario: str, row: str) -> bool | None:
        lim = self.limits.get(scenario, math.nan)
        b = self.spec.budget
        if b is None or not math.isfinite(lim):
            return None
        lr = self.heldout[scenario][row]
        if not all(lr.ok):
            return False
        return statistic(lr.values[b.metric], parse_q(self.spec.statistic)) <= lim


def parse_q(text):
    from .tuning import parse_statistic

    return parse_statistic(text)


def run_compare(
    spec: CompareSpec, study_dir=None, runner=None, progress=None, on_law=None
) -> CompareResult:
    """Tune every law on every scenario, then run all on the held-out draws."""
    t0 = time.perf_counter()
    res = CompareResult(spec)
    base_runner = run_batch if runner is None else runner

    def counting(exps, **kw):
        rows = base_runner(exps, **kw)
        res.runs += len(rows)
        return rows

    for sc in spec.scenarios:
        res.tuned[sc.name] = {}
        res.heldout[sc.name] = {}
        for law in spec.laws:
            ts = spec.tune_spec(law, sc)
            path = None if study_dir is None else Path(study_dir) / f"{sc.name}-{law}.jsonl"
            try:
                tr = run_tuning(
                    ts, path, counting, progress, sensitivity=False, evaluate_heldout=False
                )
                res.tuned[sc.name][law] = tr
                res.resumed += tr.resumed
            except TuningError as exc:
                res.tuned[sc.name][law] = str(exc)
            if on_law is not None:
                on_law(sc.name, law)
        # the held-out runs: every tuned law, and every law at its paper gains
        first = spec.tune_spec(spec.laws[0], sc)
        seeds = first.heldout_values
        jobs = []
        for law in spec.laws:
            kind, opts, _, _ = LAWS[law]
            tr = res.tuned[sc.name][law]
            if isinstance(tr, TuneResult):
                jobs.append(
                    (f"{law} tuned", replace(tr.spec.base, controller_options=tr.tuned_options))
                )
            jobs.append(
                (
                    f"{law} paper",
                    replace(first.base, controller=kind, controller_options=dict(opts)),
                )
            )
        exps = [replace(e, seed=s) for _, e in jobs for s in seeds]
        rows = run_draws(exps, spec.after, counting, progress)
        n = len(seeds)
        for j, (name, _) in enumerate(jobs):
            res.heldout[sc.name][name] = _rows_of(rows[j * n : (j + 1) * n])
        b = spec.budget
        if b is not None:
            if isinstance(b.ref, float):
                lim = b.ref
            else:
                ref = _reference_rows(first, b, seeds, spec.after, counting, progress, res)
                lim = statistic(ref.values[b.metric], parse_q(spec.statistic))
            res.limits[sc.name] = lim
    res.wall_s = time.perf_counter() - t0
    return res


def _reference_rows(ts: TuneSpec, b: Budget, seeds, after, runner, progress, res) -> LawRows:
    from .tuning import REFERENCES

    kind, opts = (
        REFERENCES[b.ref] if b.ref != "base" else (ts.base.controller, ts.base.controller_options)
    )
    for law, (k, o, _, _) in LAWS.items():  # already run among the paper rows?
        if k == kind and o == opts and f"{law} paper" in res.heldout[ts.base.scenario.name]:
            return res.heldout[ts.base.scenario.name][f"{law} paper"]
    base = replace(ts.base, controller=kind, controller_options=dict(opts))
    rows = run_draws([replace(base, seed=s) for s in seeds], after, runner, progress)
    return _rows_of(rows)


def unit(metric: str):
    _, _, scale, u = SCALARS[metric]
    return scale, u
