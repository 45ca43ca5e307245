"""The tuned comparison: every law tuned under the same budget on the same draws,
then compared on held-out draws.

The laws are named as controllers are (:func:`rapm.control.registry.entries`): a
registered name or ``module:Class`` gives one row per variant of its law (its
``variants`` class attribute), ``<name>_<variant>`` one; by default every built-in law
that declares a ``search_space`` (:func:`rapm.control.registry.comparable`). For each
scenario and each row, :func:`.tune.run_tuning` tunes the law's ``search_space`` (for a
law that declares none, its ``fair_gains`` a decade either side of their defaults:
:meth:`~rapm.control.registry.Entry.search_space`) with
the same objective, statistic, budget, training draws, optimiser and trial budget.
Every tuned law, and every law at its first named reference (``references``; its
defaults if it names none) for context, then runs on the same held-out draws, and
:class:`CompareResult` reports per metric the mean over the acceptable held-out draws
with a 95 % expanded-percentile bootstrap interval of that mean
(:func:`mean_ci_positive`: it lies within the draws' range, so it is never negative for
a non-negative figure, and covers about as often as a Student-t interval), the
paired fraction of held-out draws on which each tuned law beats each other (an
unacceptable run loses to an acceptable one; two unacceptable runs tie), the paired
difference to a reference row (Student t, :func:`mean_ci`: a difference may be
negative), and whether the budget holds on the held-out draws (up to the budget's
relative tolerance, :func:`.tuning.within_budget`). A law for which no candidate met the
budget is reported as such (:meth:`CompareResult.infeasible`), never dropped silently.

The **benchmark protocol** (:data:`PROTOCOLS`, ``rapm compare --protocol benchmark``,
docs/benchmark.md) is a comparison with fixed defaults: every built-in law that runs a
single trial (:func:`builtin_entries`: each variant, and the law at its own defaults
where no variant is that, e.g. ``adaptive`` beside ``adaptive_no_adaptation``; a law
that learns across trials, ``ilc``, is left out for the reason :data:`LEARNS_REASON`
gives), plus any laws named, on the
scenarios ``ideal`` (nominal), ``realistic``, ``friction-mismatch`` and ``sensor-noise``
(:data:`rapm.simulation.scenario.NAMED`). The name ``builtin`` in a list of laws stands
for the same built-in set. Besides the figures above every row carries the count of
each bad verdict over its held-out draws (:meth:`CompareResult.verdicts`); on a
platform machine the orientation error [rad] is compared apart from the position
error [m] (:meth:`CompareSpec.compared`).

Pure: no printing; the studies go where ``study_dir`` says (``rapm compare``).
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..control.registry import BUILTINS, Entry, comparable, entries, parameters, resolve
from ..errors import ParameterError
from ..experiments.batch import run_batch
from ..experiments.budget import Estimate, check, runs_estimate, samples
from ..experiments.run import Experiment
from ..simulation.scenario import Scenario, from_spec
from ..simulation.verdicts import BAD as VERDICTS  # the bad verdicts counted per row
from .tune import TuneResult, run_tuning
from .tuning import (
    SCALARS,
    Budget,
    TuneSpec,
    TuningError,
    acceptable,
    parse_statistic,
    run_draws,
    scalar,
    statistic,
    within_budget,
)

#: The default budget: the peak torque of the paper's baseline law at the paper's gains.
DEFAULT_BUDGET = "peak_torque<=apd-paper"

#: The metrics compared on the held-out draws (all non-negative): joint tracking RMS
#: and max, coordination RMS, task (position) RMS and max, torque RMS and max, internal
#: torque RMS, control energy.
COMPARED = (
    "rms_e_a",
    "max_e_a",
    "rms_eps_a",
    "rms_task_error",
    "max_task_error",
    "rms_torque",
    "peak_torque",
    "rms_internal_torque",
    "energy",
)

#: Compared figures that are not :data:`.tuning.SCALARS` (not tunable objectives):
#: name -> (metrics key, display scale, unit). The internal torque is the RMS of the
#: torque's component in the null space of ``S^T`` (point machines; a platform run
#: has none yet, so its cell stays empty).
EXTRA_SCALARS = {
    "rms_internal_torque": ("rms_internal_torque_Nm", 1.0, "N·m"),
    "rms_orientation_error": ("rms_orientation_error_rad", 1e3, "10⁻³ rad"),
    "max_orientation_error": ("max_orientation_error_rad", 1e3, "10⁻³ rad"),
}

#: What a platform machine's comparison adds: the orientation error [rad], apart from
#: the position error [m] (``rms_task_error``, ``max_task_error``).
PLATFORM_COMPARED = ("rms_orientation_error", "max_orientation_error")

#: Figures taken over the whole run (the budget's kind: torques, energy), not from ``after``.
WHOLE_RUN = ("peak_torque", "energy", "rms_torque", "rms_internal_torque")

#: Why a comparison of single trials leaves out a law that learns from trial to trial
#: (a law class with an ``end_trial`` method, e.g. ``ilc``).
LEARNS_REASON = (
    "it learns from trial to trial on the same path (its class has end_trial); its first "
    "trial is its wrapped law with no learned feed-forward (u_0 = 0), so a one-trial "
    "comparison would show the wrapped law twice. Its benchmark is `rapm learn` "
    "(the learning curve over N trials), not this table"
)


#: Resamples of the bootstrap interval (:func:`mean_ci_positive`) and its seed.
BOOTSTRAP_RESAMPLES = 4000
BOOTSTRAP_SEED = 20090612


def learns_across_trials(cls) -> bool:
    """Whether the law ``cls`` learns between trials (it has ``end_trial``)."""
    return callable(getattr(cls, "end_trial", None))


def single_trial_skips() -> dict[str, str]:
    """Built-in law -> why a single-trial comparison leaves it out: every built-in law
    that learns across trials (:func:`learns_across_trials`), with :data:`LEARNS_REASON`."""
    return {k: LEARNS_REASON for k in BUILTINS if learns_across_trials(resolve(k))}


def deterministic(scenario: Scenario) -> bool:
    """Whether every seed gives the same plant and sensors (no parameter, friction or
    calibration error, no encoder noise is drawn)."""
    return not any(
        getattr(scenario, f)
        for f in (
            "parameter_error",
            "friction_error",
            "base_error",
            "length_error",
            "offset_error",
            "encoder_noise",
        )
    )


def builtin_entries() -> tuple[Entry, ...]:
    """The rows of every built-in law that runs a single trial (not
    :func:`single_trial_skips`), in
    :data:`~rapm.control.registry.BUILTINS` order: each of a law's variants, preceded by
    the law at its own defaults when no variant fixes exactly those (``adaptive``, whose
    only variant is ``no_adaptation``); a law without variants as one row (``pd``, over
    its derived search space)."""
    out = []
    skips = single_trial_skips()
    for kind in BUILTINS:
        if kind in skips:
            continue
        found = entries(kind)
        cls = resolve(kind)
        variants = getattr(cls, "variants", {}) or {}
        defaults = parameters(cls) or {}
        covered = any(all(defaults.get(k) == v for k, v in o.items()) for o in variants.values())
        if variants and not covered:
            name = getattr(cls, "name", None) or kind
            out.append(Entry(name, kind, {}, cls))
        out.extend(found)
    return tuple(out)


def law_entries(names: Sequence[str] = ()) -> tuple[Entry, ...]:
    """The rows of a comparison of ``names`` (empty: :func:`comparable`; ``builtin``:
    :func:`builtin_entries`), each with a search space; a row named twice, or a law with
    nothing to tune, is refused."""
    return tuple(e for e, _ in _law_rows(names))


def _law_rows(names: Sequence[str] = ()) -> list[tuple[Entry, bool]]:
    """:func:`law_entries` with, per row, whether it was named itself (False: it came
    from a default set, ``builtin`` or :func:`comparable`)."""
    implicit = not tuple(names)
    names = tuple(names) or tuple(comparable())
    if not names:
        raise ParameterError("laws", "", "name at least one law")
    out: dict[str, tuple[Entry, bool]] = {}
    for name in names:
        try:
            found = builtin_entries() if name == "builtin" else entries(name)
        except ParameterError as exc:
            if exc.field == "laws":
                raise
            raise ParameterError("laws", name, exc.allowed) from None
        for e in found:
            if e.name in out:
                raise ParameterError(
                    "laws", ",".join(names), f"names the law {e.name!r} twice; name each once"
                )
            if not e.search_space():
                raise ParameterError(
                    "laws",
                    name,
                    f"{e.cls.__qualname__} declares no search_space (a class attribute: "
                    "parameter -> (low, high)) and no fair_gains with positive defaults, "
                    "so there is nothing to tune",
                )
            out[e.name] = (e, not implicit and name != "builtin")
    return list(out.values())


@dataclass(frozen=True)
class CompareSpec:
    """Every setting of one comparison; validated on construction. ``laws``: names as
    :func:`law_entries` takes them, stored as the row names (``coordination_pinv``)."""

    base: Experiment = field(default_factory=Experiment)
    scenarios: tuple = ("ideal", "realistic")
    laws: tuple = ()
    objective: str = "rms_e_a"
    statistic: str = "mean"
    budget: Budget | None = field(default_factory=lambda: Budget.parse(DEFAULT_BUDGET))
    seeds: int = 10
    heldout: int = 30
    trials: int = 90
    optimiser: str = "de-nm"
    root_seed: int = 0
    after: float = 0.3
    margin: float = 0.0
    #: The :data:`PROTOCOLS` name this comparison follows ("" for none): recorded in
    #: its settings and reports (the protocol's defaults are applied by the caller).
    protocol: str = ""
    #: A scenario spec ("" for none): the budget's named reference is run once on it
    #: (its training draws, the whole run) and its figure, a number, is the budget of
    #: every scenario (:func:`fixed_budget`); else each scenario measures its own.
    budget_on: str = ""
    _entries: tuple = field(default=(), init=False, repr=False, compare=False)
    _skipped: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.protocol:
            protocol(self.protocol)
        if self.budget_on:
            from_spec(self.budget_on)
            if self.budget is None or not isinstance(self.budget.ref, str):
                raise ParameterError(
                    "budget_on", self.budget_on, "needs a budget with a named reference"
                )
        if isinstance(self.laws, str):
            raise ParameterError("laws", self.laws, "must be a sequence of law names")
        platform = _is_platform(self.base.mechanism)
        names = tuple(self.laws) or (("builtin",) if platform else ())
        rows = _law_rows(names)
        skipped = single_trial_skips() if "builtin" in names else {}
        if platform:  # a default row the machine cannot run is skipped, a named one refused
            for e, named in rows:
                why = None if named else _platform_refusal(self.base, e)
                if why is not None:
                    skipped[e.name] = why
            rows = [(e, n) for e, n in rows if e.name not in skipped]
            if not rows:
                raise ParameterError(
                    "laws", ",".join(names), "no law of these runs on a platform machine"
                )
        ents = tuple(e for e, _ in rows)
        object.__setattr__(self, "_entries", ents)
        object.__setattr__(self, "_skipped", skipped)
        object.__setattr__(self, "laws", tuple(e.name for e in ents))
        specs = (self.scenarios,) if isinstance(self.scenarios, (str, Scenario)) else self.scenarios
        scs = tuple(s if isinstance(s, Scenario) else from_spec(s) for s in specs)
        if not scs:
            raise ParameterError("scenarios", "", "name at least one scenario")
        names = [s.name for s in scs]
        dup = next((n for n in names if names.count(n) > 1), None)
        if dup is not None:
            raise ParameterError("scenarios", names, f"scenario {dup!r} is given twice")
        object.__setattr__(self, "scenarios", scs)
        for law in self.laws:  # validates everything once, before any run
            self.tune_spec(law, scs[0])

    def compared(self) -> tuple[str, ...]:
        """The figures compared: :data:`COMPARED`, and on a platform machine the
        orientation error apart (:data:`PLATFORM_COMPARED`)."""
        return COMPARED + (PLATFORM_COMPARED if _is_platform(self.base.mechanism) else ())

    def skipped(self) -> dict[str, str]:
        """row or law -> why it is not in this comparison: :func:`single_trial_skips`
        where the built-in set was asked for, and on a platform machine each default row whose law
        has no platform step (a law named explicitly is refused instead)."""
        return dict(self._skipped)

    def entry(self, law: str) -> Entry:
        """The registry :class:`~rapm.control.registry.Entry` of the row ``law``."""
        return next(e for e in self._entries if e.name == law)

    def context(self, law: str) -> tuple[str, str, dict]:
        """``(row name, kind, options)`` of the law's context run (its first named
        reference, or its defaults), e.g. ``("apd paper", "apd", {...})``."""
        e = self.entry(law)
        ref, opts = e.reference()
        return f"{law} {ref}", e.kind, opts

    def draws(self, scenario: Scenario) -> tuple[int, int]:
        """``(training, held-out)`` draws on ``scenario``: one each where the scenario
        draws nothing (every seed gives the same plant, e.g. ``ideal``)."""
        return (1, 1) if deterministic(scenario) else (self.seeds, self.heldout)

    def tune_spec(self, law: str, scenario: Scenario) -> TuneSpec:
        e = self.entry(law)
        _, kind, opts = self.context(law)
        space = e.search_space()
        base = replace(self.base, controller=kind, controller_options=opts, scenario=scenario)
        seeds, heldout = self.draws(scenario)
        return TuneSpec(
            base,
            tuple(space),
            tuple(space.values()),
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

    def n_runs(self) -> int:
        """An upper bound of the runs of the comparison: per scenario and law the trials
        on the training draws and the budget reference on the training and held-out
        draws, then two rows per law and the reference on the held-out draws."""
        total = 0
        for sc in self.scenarios:
            train, held = self.draws(sc)
            per_law = (self.trials + 1) * train + held
            total += len(self.laws) * per_law + (2 * len(self.laws) + 1) * held
        return total

    def work(self) -> Estimate:
        """The comparison's estimated time and memory (:mod:`rapm.experiments.budget`)."""
        b = self.base
        T = b.duration if b.duration is not None else b.trajectory.duration
        return runs_estimate(self.n_runs(), samples(T, b.sample_time), records=self.trials)

    def check_work(self) -> Estimate:
        """:meth:`work`, refused with :class:`~rapm.errors.WorkLimitError` above the
        limits in force (before any run)."""
        return check(
            "--seeds x --heldout x --trials x --laws",
            f"{self.seeds} x {self.heldout} x {self.trials} x {len(self.laws)}",
            self.work(),
        )

    def settings(self) -> dict:
        laws = {}
        for law in self.laws:
            e = self.entry(law)
            row, kind, opts = self.context(law)
            space = e.search_space()
            laws[law] = {
                "kind": kind,
                "variant_options": dict(e.options),
                "context_row": row,
                "context_options": opts,
                "params": list(space),
                "search_space": "declared" if e.declared() else "fair_gains, a decade either side",
                "bounds": [list(b) for b in space.values()],
            }
        return {
            "base_experiment": self.base.settings(),
            "scenarios": [s.name for s in self.scenarios],
            "laws": laws,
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
            "ci": f"mean: {BOOTSTRAP_RESAMPLES}-resample expanded percentile bootstrap "
            f"interval (seed {BOOTSTRAP_SEED}); paired differences: Student t",
            "budget_on": self.budget_on or None,
            "compared": list(self.compared()),
            "skipped": self.skipped(),
            "protocol": PROTOCOLS[self.protocol].settings() if self.protocol else None,
        }


def _is_platform(mechanism) -> bool:
    from ..mechanism import load_mechanism

    return getattr(load_mechanism(mechanism, task="any"), "task", "point") == "platform"


def _platform_refusal(base: Experiment, e: Entry) -> str | None:
    """Why the row ``e`` cannot run on ``base``'s platform machine (its law, at its
    reference options, refused by :func:`~rapm.control.registry.make_controller`: a
    compiled law with no platform kernel), or None."""
    from ..control.registry import make_controller
    from ..mechanism import load_mechanism

    model = load_mechanism(base.model or base.mechanism, task="any")
    _, opts = e.reference()
    try:
        make_controller(e.kind, model, base.trajectory, base.sample_time, **opts)
    except ParameterError as exc:
        if exc.field == "controller":
            return f"{exc.value} {exc.allowed}"
        raise
    return None


@dataclass
class LawRows:
    """One law's held-out draws: per metric the per-draw values, which are acceptable,
    and per draw the bad verdicts it earned (``bad``; a failed run is ``diverged``)."""

    ok: list
    values: dict  # metric -> list per draw
    bad: list = field(default_factory=list)  # per draw: tuple of bad verdict names


def compared_scalar(m: dict, name: str) -> float:
    """The compared figure ``name`` of one run's metrics (NaN where it has none)."""
    if name in EXTRA_SCALARS:
        v = m.get(EXTRA_SCALARS[name][0])
        return float(v) if v is not None else math.nan
    return scalar(m, name)


def bad_verdicts(m: dict) -> tuple[str, ...]:
    """The bad verdicts of one run's metrics (``diverged`` for a run that failed
    without any, e.g. a controller error)."""
    v = m.get("verdicts")
    bad = tuple(v.get("bad", ())) if isinstance(v, dict) else ()
    if not bad and not m.get("stable", True):
        bad = ("diverged",)
    return bad


def _rows_of(rows) -> LawRows:
    ok = [acceptable(m) for m, _ in rows]
    vals = {}
    for name in (*COMPARED, *PLATFORM_COMPARED):
        whole = name in WHOLE_RUN  # budget-type: whole run
        vals[name] = [compared_scalar(w if (whole and w is not None) else m, name) for m, w in rows]
    return LawRows(ok, vals, [bad_verdicts(m) for m, _ in rows])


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


def mean_ci_positive(values: Sequence[float], level: float = 0.95):
    """``(mean, lo, hi)``: the mean and an *expanded percentile bootstrap* interval of
    it (Hesterberg, "What teachers should know about the bootstrap", The American
    Statistician 69, 2015): the percentiles ``alpha'`` and ``1 - alpha'`` of
    :data:`BOOTSTRAP_RESAMPLES` resampled means (seeded by :data:`BOOTSTRAP_SEED`, so the
    same values give the same interval), with ``alpha' = Phi(-sqrt(n / (n - 1))
    t_{n-1, 1 - alpha/2})`` widening the plain percentile interval, which under-covers
    on few draws, to about the coverage of the Student-t interval. Every resampled mean
    lies within ``[min, max]`` of the values, so the interval of a non-negative figure
    (an RMS, a peak, an energy) is never negative, unlike a Student-t interval on a few
    skewed draws. No interval (NaN) below 2 finite values."""
    from scipy import stats

    a = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
    if a.size == 0:
        return (math.nan, math.nan, math.nan)
    m = float(np.mean(a))
    n = a.size
    if n < 2:
        return (m, math.nan, math.nan)
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    means = a[rng.integers(0, n, size=(BOOTSTRAP_RESAMPLES, n))].mean(axis=1)
    t = stats.t.ppf(0.5 + level / 2, n - 1)
    alpha = float(stats.norm.cdf(-math.sqrt(n / (n - 1)) * t))
    lo, hi = np.quantile(means, [alpha, 1.0 - alpha])
    return (m, float(min(lo, m)), float(max(hi, m)))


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
    #: How a fixed budget was measured (:func:`fixed_budget`), or "".
    budget_note: str = ""
    runs: int = 0  # runs made by this invocation
    resumed: int = 0  # study entries answered from existing studies
    wall_s: float = 0.0

    #: The compared metrics, their display scale and unit, the paired difference: what
    #: a report builder (:mod:`rapm.results.compare_report`) reads from the result.
    COMPARED = COMPARED
    #: The bad verdicts :meth:`verdicts` counts.
    VERDICTS = VERDICTS

    def __post_init__(self):
        self.COMPARED = self.spec.compared()  # the platform's orientation error apart

    @staticmethod
    def unit(metric: str):
        return unit(metric)

    @staticmethod
    def paired_difference(a, b, metric: str):
        return paired_difference(a, b, metric)

    def table(self, scenario: str) -> dict:
        """row -> metric -> (mean, lo, hi) over the acceptable held-out draws
        (:func:`mean_ci_positive`), and ``"n_ok"``, ``"n"``."""
        out = {}
        for row, lr in self.heldout[scenario].items():
            d = {"n_ok": sum(lr.ok), "n": len(lr.ok)}
            for m in self.COMPARED:
                d[m] = mean_ci_positive([v for v, g in zip(lr.values[m], lr.ok, strict=True) if g])
            out[row] = d
        return out

    def verdicts(self, scenario: str) -> dict:
        """row -> bad verdict -> the number of held-out draws that earned it (only the
        verdicts some draw earned; empty: every draw fine)."""
        out = {}
        for row, lr in self.heldout[scenario].items():
            counts = {v: sum(v in b for b in lr.bad) for v in VERDICTS}
            out[row] = {v: c for v, c in counts.items() if c}
        return out

    def infeasible(self, scenario: str) -> dict[str, str]:
        """law -> why no candidate was kept, for every law whose tuning failed on
        ``scenario`` (it has no tuned row: reported, not dropped)."""
        return {law: tr for law, tr in self.tuned[scenario].items() if isinstance(tr, str)}

    def reference_row(self, scenario: str) -> str | None:
        """The tuned row the paired differences are taken to: the budget reference's
        law tuned (the row whose context run is the reference, else the first of that
        kind), else the first tuned row; None when no law was tuned."""
        tuned = [r for r in self.heldout.get(scenario, {}) if r.endswith(" tuned")]
        b = self.spec.budget
        if b is not None and isinstance(b.ref, str) and b.ref != "base":
            from ..control.registry import reference

            kind, opts = reference(b.ref)
            same = [law for law in self.spec.laws if self.spec.entry(law).kind == kind]
            exact = [law for law in same if self.spec.context(law)[2] == opts]
            for law in exact + same:
                if f"{law} tuned" in tuned:
                    return f"{law} tuned"
        return tuned[0] if tuned else None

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
        return within_budget(statistic(lr.values[b.metric], parse_q(self.spec.statistic)), lim)


def parse_q(text):
    return parse_statistic(text)


def fixed_budget(spec: CompareSpec, runner=None, progress=None) -> tuple[Budget, str]:
    """``(budget, note)``: ``spec.budget``'s named reference run on the training draws
    of ``spec.budget_on`` (one draw on a scenario that draws nothing), its statistic of
    the whole-run figure as a number -- the same budget for every scenario -- and a
    sentence saying so. A reference not acceptable on those draws is refused."""
    from ..control.registry import reference

    b = spec.budget
    sc = from_spec(spec.budget_on)
    ts = spec.tune_spec(spec.laws[0], sc)
    kind, opts = reference(b.ref)
    base = replace(ts.base, controller=kind, controller_options=dict(opts))
    rows = run_draws([replace(base, seed=s) for s in ts.seed_values], spec.after, runner, progress)
    lr = _rows_of(rows)
    if not all(lr.ok):
        raise TuningError(
            f"budget reference {b.ref!r} is not acceptable on {lr.ok.count(False)} of "
            f"{len(lr.ok)} draws of {sc.name!r}"
        )
    limit = statistic(lr.values[b.metric], parse_q(spec.statistic))
    scale, u = unit(b.metric)
    note = (
        f"`{b.text()}` measured once on `{sc.name}` ({len(lr.ok)} draw"
        f"{'s' if len(lr.ok) > 1 else ''}, whole run): {b.metric} {spec.statistic} = "
        f"{limit * scale:.4g} {u}, the same number in every scenario"
    )
    return Budget(b.metric, limit), note


def run_compare(
    spec: CompareSpec, study_dir=None, runner=None, progress=None, on_law=None
) -> CompareResult:
    """Tune every law on every scenario, then run all on the held-out draws (with
    ``spec.budget_on``, under :func:`fixed_budget`'s number)."""
    t0 = time.perf_counter()
    base_runner = run_batch if runner is None else runner
    made = [0]  # the runs of this invocation

    def counting(exps, **kw):
        rows = base_runner(exps, **kw)
        made[0] += len(rows)
        return rows

    note = ""
    if spec.budget_on:
        budget, note = fixed_budget(spec, counting, progress)
        spec = copy.copy(spec)  # not replace(): that would resolve the row names again
        object.__setattr__(spec, "budget", budget)
        object.__setattr__(spec, "budget_on", "")
    res = CompareResult(spec)
    res.budget_note = note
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
        contexts = {}
        for law in spec.laws:
            row, kind, opts = spec.context(law)
            contexts[row] = (kind, opts)
            tr = res.tuned[sc.name][law]
            if isinstance(tr, TuneResult):
                jobs.append(
                    (f"{law} tuned", replace(tr.spec.base, controller_options=tr.tuned_options))
                )
            jobs.append((row, replace(first.base, controller=kind, controller_options=opts)))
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
                ref = _reference_rows(
                    first, b, seeds, spec.after, counting, progress, res, contexts
                )
                lim = statistic(ref.values[b.metric], parse_q(spec.statistic))
            res.limits[sc.name] = lim
    res.runs = made[0]
    res.wall_s = time.perf_counter() - t0
    return res


def _reference_rows(
    ts: TuneSpec, b: Budget, seeds, after, runner, progress, res, contexts
) -> LawRows:
    """The held-out rows of the budget's reference: a context row already run with the
    same kind and options, else run now."""
    from ..control.registry import reference

    if b.ref == "base":
        kind, opts = ts.base.controller, dict(ts.base.controller_options)
    else:
        kind, opts = reference(b.ref)
    held = res.heldout[ts.base.scenario.name]
    for row, (k, o) in contexts.items():
        if k == kind and o == opts and row in held:
            return held[row]
    base = replace(ts.base, controller=kind, controller_options=dict(opts))
    rows = run_draws([replace(base, seed=s) for s in seeds], after, runner, progress)
    return _rows_of(rows)


def unit(metric: str):
    if metric in EXTRA_SCALARS:
        _, scale, u = EXTRA_SCALARS[metric]
        return scale, u
    _, _, scale, u = SCALARS[metric]
    return scale, u


@dataclass(frozen=True)
class Protocol:
    """A named comparison's defaults (``rapm compare --protocol NAME``): its scenarios,
    its laws (names as :func:`law_entries` takes them; laws named on the command line
    are added to these) and its sizes. Any size or scenario given explicitly overrides."""

    name: str
    scenarios: tuple
    laws: tuple
    seeds: int
    heldout: int
    trials: int
    #: Where the default budget's reference is measured, once, for every scenario
    #: (:attr:`CompareSpec.budget_on`; "" for each scenario its own).
    budget_on: str = ""

    def settings(self) -> dict:
        return {
            "name": self.name,
            "scenarios": list(self.scenarios),
            "laws": list(self.laws),
            "seeds": self.seeds,
            "heldout": self.heldout,
            "trials": self.trials,
            "budget_on": self.budget_on or None,
        }


#: The named protocols. ``benchmark`` (docs/benchmark.md): every built-in single-trial
#: law on nominal (``ideal``), ``realistic``, ``friction-mismatch`` and ``sensor-noise``,
#: under one number for every scenario: APD's whole-run peak torque at the paper's gains
#: on the nominal plant (under sensor noise APD at the paper's gains itself chatters on
#: some draws, so a reference measured there would leave no law feasible).
PROTOCOLS = {
    "benchmark": Protocol(
        "benchmark",
        scenarios=("ideal", "realistic", "friction-mismatch", "sensor-noise"),
        laws=("builtin",),
        seeds=5,
        heldout=12,
        trials=60,
        budget_on="ideal",
    )
}


def protocol(name: str) -> Protocol:
    """The :data:`PROTOCOLS` entry ``name``, or one line naming the allowed ones."""
    if name not in PROTOCOLS:
        raise ParameterError("--protocol", name, f"must be one of {', '.join(PROTOCOLS)}")
    return PROTOCOLS[name]
