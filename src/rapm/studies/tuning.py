"""Tuning a control law: the problem, its evaluation on plant draws, and the study.

A :class:`TuneSpec` is the frozen record of one tuning: a base :class:`~.run.Experiment`
(its ``controller`` kind and fixed ``controller_options``, any law the factory builds),
the names and bounds of the options to tune, an *objective* (a scalar of a run's
metrics, :data:`SCALARS`), a *statistic* over plant draws (the mean, or a quantile
``qP``), an optional *budget* (a scalar, e.g. ``peak_torque``, whose statistic over the
same draws must not exceed a number or the same statistic of a named reference run on
the same draws, e.g. ``apd-paper``), the number of training draws and of held-out draws.

**Common random numbers.** Every candidate runs on the same training draws,
``seeded(base, seeds, root_seed)``; the held-out draws are the next ``heldout`` children
of the same :class:`numpy.random.SeedSequence` (``seeded(base, seeds + heldout,
root_seed)[seeds:]``), disjoint from the training ones by construction.

**Windows.** The objective is measured over ``t >= after`` (default 0.3 s, past the
start-up transient, as in the sweeps); the budget over the **whole run**: a torque the
motors must deliver counts wherever it occurs, the start-up step included.

**Infeasible, never good.** A candidate with any draw that is not acceptable
(:func:`acceptable`: the run's ``ok``/``verdict`` where the batch rates runs, else
``stable``) or whose budget statistic exceeds the limit is infeasible. The optimiser
minimises :attr:`Candidate.value`: ``log(objective statistic)`` for a feasible
candidate, and ``PENALTY + violation`` (the fraction of unacceptable draws plus the
relative excess over the budget) for an infeasible one, which ranks every infeasible
candidate below every feasible one.

**The study** (:class:`Study`) is an append-only JSON-lines file: a header with the
spec's settings, then one line per evaluated candidate. Optimisers here are
deterministic given their seed, so an interrupted tuning resumes by running the same
optimiser again: every candidate already in the study is answered from it at no cost.

This module is pure numerics and bookkeeping; the ``runner`` (default
:func:`.batch.run_batch`) does the runs — any callable with its signature (e.g. one that
maps :func:`.batch.run_one` over a Dask or Ray cluster) can replace it.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..control.law import Law
from ..control.registry import make_controller, parameters, reference, resolve
from ..errors import ParameterError, RapmError
from ..experiments.batch import run_batch, seeded
from ..experiments.run import Experiment
from ..mechanism import load_mechanism
from ..simulation.result import metrics


def law_default(kind: str, name: str):
    """The default value of option ``name`` of law ``kind`` (None if unknown): the
    law's declared default, or -- for a gain the law fills in itself (computed torque's
    ``Kp`` from ``omega``) -- the value it fills in, as a number when it is ``k I``."""
    cls = resolve(kind)
    value = (parameters(cls) or {}).get(name)
    if value is None and issubclass(cls, Law) and name in cls.Params.fields():
        value = getattr(cls.Params(), name)
        if isinstance(value, tuple):
            a = np.asarray(value, dtype=float)
            value = float(a[0, 0]) if np.allclose(a, a[0, 0] * np.eye(len(a))) else a.tolist()
    return value


def platform_gain_note(mechanism) -> str | None:
    """What a tuned gain means on a platform machine (task dimension m = 3), as one
    sentence; None on a point machine. The built-in laws apply an option given as one
    number ``k`` as ``diag(k, k, s k)`` over ``[px, py, phi]`` (rapm.control.platform_laws):
    ``s = L^2`` for a stiffness or damping in force units, ``1`` for a rate, ``1/L^2``
    for the transpose map's ``R``; ``L`` is the machine's characteristic length [m]."""
    model = load_mechanism(mechanism, task="any")
    if model.task_dim == 2:
        return None
    L = model.characteristic_length()
    return (
        f"{model.name} is a platform machine (pose [px, py, phi], m = 3): a gain given (or tuned) "
        f"as one number k acts on the built-in laws as diag(k, k, s k) over [px, py, phi] -- "
        f"s = L^2 = {L * L:.4g} m^2 for the force-unit gains (APD Kp [N/m] -> rotation "
        f"k L^2 [N m/rad], APD Kv, coordination Kd), s = 1 for the rates (computed "
        f"torque's Kp, Kv; coordination P, and R with map = pinv), s = 1/L^2 for R with "
        f"map = transpose; L = {L:.4g} m, the characteristic length (docs/controllers.md, "
        f'"On a platform"); the search space is the law\'s own, in these units'
    )


class TuningError(RapmError):
    """A tuning cannot deliver what was asked (e.g. no candidate meets the budget)."""


class StudyError(RapmError):
    """A study file is not this tuning's (or not a study at all)."""


def _mean(v):
    return float(np.mean(v)) if v is not None else math.nan


def _max(v):
    return float(np.max(v)) if v is not None else math.nan


def _num(v):
    return float(v) if v is not None else math.nan


def _rms(v):
    return float(np.sqrt(np.mean(np.square(v)))) if v is not None else math.nan


#: Scalar figures of a run: name -> (metrics key, reduction over joints, unit, scale to
#: the display unit, display unit).
SCALARS = {
    "rms_e_a": ("rms_tracking_error_rad", _mean, 1e3, "10⁻³ rad"),
    "max_e_a": ("max_tracking_error_rad", _max, 1e3, "10⁻³ rad"),
    "rms_eps_a": ("rms_coordination_error_rad", _mean, 1e3, "10⁻³ rad"),
    "max_eps_a": ("max_coordination_error_rad", _max, 1e3, "10⁻³ rad"),
    "rms_task_error": ("rms_task_error_m", _num, 1e3, "mm"),
    "max_task_error": ("max_task_error_m", _num, 1e3, "mm"),
    "rms_torque": ("rms_torque_Nm", _rms, 1.0, "N·m"),
    "peak_torque": ("peak_torque_Nm", _max, 1.0, "N·m"),
    "energy": ("control_energy", _num, 1.0, "N²·m²·s"),
    # a platform's orientation error [rad] (rms_task_error/max_task_error are then the
    # position's [m]); a point machine has none and is refused naming the field
    "rms_orientation_error": ("rms_orientation_error_rad", _num, 1e3, "10⁻³ rad"),
    "max_orientation_error": ("max_orientation_error_rad", _num, 1e3, "10⁻³ rad"),
}
#: The scalars only a platform machine (task dimension m = 3) has.
PLATFORM_SCALARS = ("rms_orientation_error", "max_orientation_error")
#: The metrics keys accepted as well, as the scalar they name.
_ALIASES = {key: name for name, (key, *_) in SCALARS.items()}

PENALTY = 1000.0
#: Relative tolerance of the budget: the reference itself (whose gains come back from the
#: log-scaled search space with rounding errors of ~1e-15) meets its own budget.
BUDGET_RTOL = 1e-9


def within_budget(value: float, limit: float) -> bool:
    """Whether ``value <= limit`` up to the relative tolerance :data:`BUDGET_RTOL`
    (``value <= limit (1 + BUDGET_RTOL)``): a run with the reference's own gains, whose
    figure differs from the reference's by rounding (3e-15 N m on a 3 N m peak), holds
    the budget it defines. False for a NaN value."""
    return bool(value <= limit * (1.0 + BUDGET_RTOL)) if limit >= 0 else bool(value <= limit)


DEFAULT_AFTER = 0.3


def scalar_name(text: str, field_name: str = "objective") -> str:
    """The canonical scalar name of ``text`` (a :data:`SCALARS` name or a metrics key)."""
    if text in SCALARS:
        return text
    if text in _ALIASES:
        return _ALIASES[text]
    raise ParameterError(field_name, text, f"must be a metric: one of {', '.join(SCALARS)}")


def scalar(m: dict, name: str) -> float:
    """The scalar ``name`` of one run's metrics dict (NaN where the run has none)."""
    key, reduce, *_ = SCALARS[name]
    return reduce(m.get(key))


def acceptable(m: dict) -> bool:
    """Whether a run counts: its ``ok`` flag, else a ``verdict`` of ``"ok"``, else
    ``stable``."""
    if "ok" in m:
        return bool(m["ok"])
    if "verdict" in m:
        v = m["verdict"]
        if isinstance(v, dict):
            v = v.get("verdict", v.get("status"))
        return str(v).lower() in ("ok", "good", "stable", "pass")
    return bool(m.get("stable", False))


def parse_statistic(text: str) -> float | None:
    """``"mean"`` -> None; ``"q0.9"`` -> 0.9 (a quantile over draws)."""
    if text == "mean":
        return None
    m = re.fullmatch(r"q(0?\.\d+)", text)
    if m is None or not 0.0 < float(m.group(1)) < 1.0:
        raise ParameterError("statistic", text, "must be 'mean' or a quantile qP, 0 < P < 1")
    return float(m.group(1))


def statistic(values, q: float | None) -> float:
    a = np.asarray(values, dtype=float)
    return float(np.mean(a)) if q is None else float(np.quantile(a, q))


@dataclass(frozen=True)
class Budget:
    """``metric <= ref``: ``ref`` a number (the metric's SI unit), a law's named
    reference ``NAME-REFERENCE`` (its ``references`` class attribute, e.g.
    ``apd-paper``: :func:`rapm.control.registry.reference`), or ``"base"`` (the base
    experiment's own options)."""

    metric: str
    ref: float | str

    def __post_init__(self):
        object.__setattr__(self, "metric", scalar_name(self.metric, "budget"))
        r = self.ref
        if isinstance(r, str):
            if r != "base":
                reference(r)  # raises naming the known references
        elif (
            isinstance(r, bool)
            or not isinstance(r, (int, float))
            or not (math.isfinite(r) and r > 0)
        ):
            raise ParameterError("budget", r, "reference must be a number > 0 or a named run")
        else:
            object.__setattr__(self, "ref", float(r))

    @classmethod
    def parse(cls, text: str) -> Budget:
        """``"peak_torque<=apd-paper"`` or ``"energy<=2.5"``."""
        name, sep, ref = text.partition("<=")
        if not sep or not name.strip() or not ref.strip():
            raise ParameterError(
                "--budget", text, "must be METRIC<=REF, e.g. peak_torque<=apd-paper"
            )
        ref = ref.strip()
        try:
            value: float | str = float(ref)
        except ValueError:
            value = ref
        return cls(name.strip(), value)

    def text(self) -> str:
        return (
            f"{self.metric}<={self.ref:g}"
            if isinstance(self.ref, float)
            else (f"{self.metric}<={self.ref}")
        )


@dataclass(frozen=True)
class TuneSpec:
    """Every setting of one tuning; validated on construction (an unknown option or a
    law without it raises the factory's :class:`ParameterError`)."""

    base: Experiment
    params: tuple = ()
    bounds: tuple = ()  # ((lo, hi), ...) per param
    objective: str = "rms_e_a"
    statistic: str = "mean"
    budget: Budget | None = None
    margin: float = 0.0
    seeds: int = 10
    heldout: int = 20
    root_seed: int = 0
    after: float = DEFAULT_AFTER
    trials: int = 120
    optimiser: str = "de-nm"
    optimiser_seed: int = 0
    _seeds: tuple = field(default=(), init=False, repr=False, compare=False)
    _heldout: tuple = field(default=(), init=False, repr=False, compare=False)

    def __post_init__(self):
        from .optimisers import OPTIMISERS

        set_ = object.__setattr__
        if not isinstance(self.base, Experiment):
            raise ParameterError("base", type(self.base).__name__, "must be an Experiment")
        params = tuple(self.params)
        if not params:
            raise ParameterError("params", "", "name at least one controller option to tune")
        for p in params:
            if not isinstance(p, str) or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", p):
                raise ParameterError("params", p, "must be controller option names, e.g. R,P,Kd")
        dup = next((p for p in params if params.count(p) > 1), None)
        if dup is not None:
            raise ParameterError("params", dup, "is given twice")
        set_(self, "params", params)
        if len(self.bounds) != len(params):
            raise ParameterError("bounds", self.bounds, f"must give (lo, hi) for each of {params}")
        bounds = []
        for p, b in zip(params, self.bounds, strict=True):
            lo, hi = (float(v) for v in b)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
                raise ParameterError(f"bounds.{p}", f"{lo:g}:{hi:g}", "must be 0 <= lo < hi")
            bounds.append((lo, hi))
        set_(self, "bounds", tuple(bounds))
        set_(self, "objective", scalar_name(self.objective))
        parse_statistic(self.statistic)
        if self.budget is not None and not isinstance(self.budget, Budget):
            raise ParameterError("budget", self.budget, "must be a Budget")
        m = self.margin
        if isinstance(m, bool) or not isinstance(m, (int, float)) or not 0 <= m < 1:
            raise ParameterError("margin", m, "must be a number in [0, 1)")
        for name, v, lo in (
            ("seeds", self.seeds, 1),
            ("heldout", self.heldout, 0),
            ("root_seed", self.root_seed, 0),
            ("trials", self.trials, 1),
            ("optimiser_seed", self.optimiser_seed, 0),
        ):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ParameterError(name, v, f"must be an integer >= {lo}")
        if self.optimiser not in OPTIMISERS:
            raise ParameterError("optimiser", self.optimiser, f"must be one of {list(OPTIMISERS)}")
        T = self.base.duration or self.base.trajectory.duration
        a = self.after
        if isinstance(a, bool) or not isinstance(a, (int, float)) or not 0 <= a < T:
            raise ParameterError("after", a, f"must be a number in [0, {T:g}) [s]")
        b = self.base
        model = load_mechanism(b.model or b.mechanism, task="any")
        if model.task_dim == 2:
            for fname, name in (("objective", self.objective), ("budget", self.budget)):
                name = getattr(name, "metric", name)
                if name in PLATFORM_SCALARS:
                    raise ParameterError(
                        fname,
                        name,
                        f"is a platform's orientation error; mechanism {b.mechanism!r} is a "
                        "point machine (no orientation): use rms_task_error or max_task_error",
                    )
        make_controller(
            b.controller, model, b.trajectory, b.sample_time, **self.options(self.center())
        )
        draws = seeded(b, self.seeds + self.heldout, self.root_seed)
        set_(self, "_seeds", tuple(e.seed for e in draws[: self.seeds]))
        set_(self, "_heldout", tuple(e.seed for e in draws[self.seeds :]))
        if set(self._seeds) & set(self._heldout):  # pragma: no cover - 63-bit draws
            raise ParameterError("heldout", self.heldout, "held-out seeds collide with training")

    # ------------------------------------------------------------------ space
    def log_scaled(self) -> list[bool]:
        """Per parameter: searched in log space (lo > 0) or linearly (lo = 0)."""
        return [lo > 0 for lo, _ in self.bounds]

    def from_unit(self, z) -> dict:
        """The options at unit-cube point ``z`` (log-uniform where ``lo > 0``)."""
        out = {}
        for p, (lo, hi), lg, zi in zip(
            self.params, self.bounds, self.log_scaled(), np.clip(z, 0, 1), strict=True
        ):
            out[p] = float(lo * (hi / lo) ** zi) if lg else float(lo + (hi - lo) * zi)
        return out

    def to_unit(self, values: dict) -> np.ndarray:
        z = []
        for p, (lo, hi), lg in zip(self.params, self.bounds, self.log_scaled(), strict=True):
            v = float(values[p])
            z.append(math.log(v / lo) / math.log(hi / lo) if lg else (v - lo) / (hi - lo))
        return np.asarray(z)

    def center(self) -> dict:
        return self.from_unit(np.full(len(self.params), 0.5))

    def start(self) -> dict:
        """The base experiment's own values where inside the bounds, else the centre."""
        c = self.center()
        out = {}
        for p, (lo, hi) in zip(self.params, self.bounds, strict=True):
            v = self.base.controller_options.get(p)
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and lo <= v <= hi
            out[p] = float(v) if ok else c[p]
        return out

    def options(self, values: dict) -> dict:
        return {**self.base.controller_options, **values}

    def experiment(self, values: dict) -> Experiment:
        return replace(self.base, controller_options=self.options(values))

    @property
    def seed_values(self) -> list[int]:
        return list(self._seeds)

    @property
    def heldout_values(self) -> list[int]:
        return list(self._heldout)

    @property
    def quantile(self) -> float | None:
        return parse_statistic(self.statistic)

    def settings(self) -> dict:
        return {
            "base_experiment": self.base.settings(),
            "params": list(self.params),
            "bounds": {p: list(b) for p, b in zip(self.params, self.bounds, strict=True)},
            "log_scaled": dict(zip(self.params, self.log_scaled(), strict=True)),
            "objective": self.objective,
            "objective_window_s": [self.after, None],
            "statistic": self.statistic,
            "budget": None if self.budget is None else self.budget.text(),
            "budget_window_s": [0.0, None],
            "margin": self.margin,
            "seeds": self.seeds,
            "heldout": self.heldout,
            "root_seed": self.root_seed,
            "seed_values": self.seed_values,
            "heldout_seed_values": self.heldout_values,
            "trials": self.trials,
            "optimiser": self.optimiser,
            "optimiser_seed": self.optimiser_seed,
        }


@dataclass
class Candidate:
    """One option set evaluated on one set of draws."""

    params: dict
    objective: float  # the statistic over draws (NaN if any draw is unacceptable)
    budget: float  # the budget scalar's statistic over draws (NaN without a budget)
    n_ok: int
    n: int
    limit: float  # the budget limit it was held to (NaN without a budget)
    objective_draws: list = field(default_factory=list)
    budget_draws: list = field(default_factory=list)
    failure: str = ""

    @property
    def violation(self) -> float:
        v = (self.n - self.n_ok) / self.n
        if math.isfinite(self.limit) and math.isfinite(self.budget):
            excess = self.budget / self.limit - 1.0
            v += 0.0 if within_budget(self.budget, self.limit) else excess
        return v

    @property
    def feasible(self) -> bool:
        return self.n_ok == self.n and self.violation == 0.0 and math.isfinite(self.objective)

    @property
    def value(self) -> float:
        """What the optimiser minimises (see the module docstring)."""
        if self.feasible:
            return math.log(max(self.objective, 1e-300))
        return PENALTY + self.violation

    def record(self) -> dict:
        return {
            "params": self.params,
            "objective": self.objective,
            "budget": self.budget,
            "limit": self.limit,
            "n_ok": self.n_ok,
            "n": self.n,
            "feasible": self.feasible,
            "value": self.value,
            "objective_draws": self.objective_draws,
            "budget_draws": self.budget_draws,
            "failure": self.failure,
        }

    @classmethod
    def from_record(cls, d: dict) -> Candidate:
        def f(x):
            return math.nan if x is None else float(x)

        return cls(
            params={k: float(v) for k, v in d["params"].items()},
            objective=f(d["objective"]),
            budget=f(d["budget"]),
            n_ok=int(d["n_ok"]),
            n=int(d["n"]),
            limit=f(d["limit"]),
            objective_draws=[f(x) for x in d.get("objective_draws", [])],
            budget_draws=[f(x) for x in d.get("budget_draws", [])],
            failure=d.get("failure", ""),
        )


Runner = Callable[..., list]


def run_draws(
    experiments: Sequence[Experiment],
    after: float,
    runner: Runner | None = None,
    progress=None,
) -> list[tuple[dict, float | None]]:
    """Per run, ``(metrics over t >= after, whole-run metrics)``; the second is None
    where ``after == 0`` (the same) or the runner kept no series."""
    runner = run_batch if runner is None else runner
    rows = runner(list(experiments), after=after, keep_series=True, progress=progress)
    out = []
    for m in rows:
        r = m.pop("result", None)
        whole = metrics(r, after=0.0) if (r is not None and after > 0) else None
        out.append((m, whole))
    return out


def summarise(
    params: dict,
    rows: Sequence[tuple[dict, dict | None]],
    objective: str,
    q: float | None,
    budget: str | None,
    limit: float,
) -> Candidate:
    """A :class:`Candidate` from the runs of one option set on one set of draws."""
    ok = [acceptable(m) for m, _ in rows]
    obj = [scalar(m, objective) for m, _ in rows]
    bud = [scalar(w if w is not None else m, budget) for m, w in rows] if budget else []
    fails = [
        m.get("failure", "") or "not acceptable"
        for (m, _), g in zip(rows, ok, strict=True)
        if not g
    ]
    n_ok = sum(ok)
    finite = all(math.isfinite(v) for v in obj)
    o = statistic(obj, q) if (n_ok == len(rows) and finite) else math.nan
    b = statistic(bud, q) if (budget and all(math.isfinite(v) for v in bud)) else math.nan
    if budget and not math.isfinite(b):
        n_ok = min(n_ok, len(rows) - 1)  # a run with no budget figure does not count
    return Candidate(
        params=dict(params),
        objective=o,
        budget=b,
        n_ok=n_ok,
        n=len(rows),
        limit=limit,
        objective_draws=obj,
        budget_draws=bud,
        failure=fails[0] if fails else "",
    )


class Study:
    """The append-only JSON-lines record of a tuning's evaluations (see the module
    docstring); ``path=None`` keeps it in memory only."""

    def __init__(self, spec: TuneSpec, path: str | Path | None = None):
        self.spec = spec
        self.path = None if path is None else Path(path)
        self.entries: list[dict] = []
        self._cache: dict = {}
        self.resumed = 0
        header = {"study": "rapm tune", "settings": spec.settings()}
        self._header = json.loads(json.dumps(header))
        if self.path is not None and self.path.exists():
            self._load()
        elif self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._append(self._header)

    @staticmethod
    def key(phase: str, params: dict) -> tuple:
        return (phase, tuple(sorted((k, float(v)) for k, v in params.items())))

    def _load(self):
        lines = self.path.read_text().splitlines()
        try:
            head = json.loads(lines[0])
        except (IndexError, json.JSONDecodeError):
            raise StudyError(f"{self.path}: not a rapm tune study") from None
        if head.get("settings") != self._header["settings"]:
            diff = sorted(
                k
                for k in set(head.get("settings", {})) | set(self._header["settings"])
                if head.get("settings", {}).get(k) != self._header["settings"].get(k)
            )
            raise StudyError(
                f"{self.path}: the study belongs to a different tuning (settings differ: "
                f"{', '.join(diff)}); use another --out or remove the study"
            )
        good = 1
        for line in lines[1:]:
            try:
                e = json.loads(line)
            except json.JSONDecodeError:
                break  # a line cut by an interruption: ignore it and what follows
            good += 1
            self.entries.append(e)
            self._cache[self.key(e["phase"], e["params"])] = e
        self.resumed = len(self.entries)
        if good < len(lines):  # drop the torn tail so appends stay valid JSON lines
            text = "\n".join(lines[:good]) + "\n"
            tmp = self.path.with_suffix(".jsonl.partial")
            tmp.write_text(text)
            os.replace(tmp, self.path)

    def _append(self, obj):
        if self.path is None:
            return
        with open(self.path, "a") as fh:
            fh.write(json.dumps(obj, allow_nan=True) + "\n")
            fh.flush()
            os.fsync(fh.fileno())

    def get(self, phase: str, params: dict) -> Candidate | None:
        e = self._cache.get(self.key(phase, params))
        return None if e is None else Candidate.from_record(e)

    def add(self, phase: str, cand: Candidate) -> None:
        e = {"phase": phase, "trial": len(self.entries), **cand.record()}
        e = json.loads(json.dumps(e, allow_nan=True))
        self.entries.append(e)
        self._cache[self.key(phase, cand.params)] = e
        self._append(e)

    def phase(self, phase: str) -> list[Candidate]:
        return [Candidate.from_record(e) for e in self.entries if e["phase"] == phase]


class Evaluator:
    """Evaluates option sets on the spec's training or held-out draws through the
    study (cached) and the runner (all cores); counts the runs it made."""

    def __init__(self, spec: TuneSpec, study: Study, runner: Runner | None = None, progress=None):
        self.spec = spec
        self.study = study
        self.runner = runner
        self.progress = progress
        self.runs = 0
        self.limits: dict[str, float] = {}

    def _draws(self, phase: str) -> list[int]:
        return self.spec.heldout_values if phase.startswith("heldout") else self.spec.seed_values

    def reference(self, phase: str) -> Candidate | None:
        """The budget's reference run on the draws of ``phase`` (None for a number)."""
        b = self.spec.budget
        if b is None or isinstance(b.ref, float):
            return None
        if b.ref == "base":
            kind, opts = self.spec.base.controller, dict(self.spec.base.controller_options)
        else:
            kind, opts = reference(b.ref)
        ref_phase = "reference" if phase == "search" else "heldout-reference"
        seeds = self._draws(ref_phase)
        key_params = {"__ref__": 0.0}
        got = self.study.get(ref_phase, key_params)
        if got is not None:
            return got
        base = replace(self.spec.base, controller=kind, controller_options=opts)
        rows = run_draws(
            [replace(base, seed=s) for s in seeds], self.spec.after, self.runner, self.progress
        )
        self.runs += len(rows)
        c = summarise(key_params, rows, self.spec.objective, self.spec.quantile, b.metric, math.nan)
        if c.n_ok < c.n:
            raise TuningError(
                f"budget reference {b.ref!r} ({kind} {opts}) is not acceptable on "
                f"{c.n - c.n_ok} of {c.n} draws ({c.failure}); choose another reference"
            )
        self.study.add(ref_phase, c)
        return c

    def limit(self, phase: str = "search") -> float:
        """The budget limit on the draws of ``phase``: the number, or the reference's
        statistic on the same draws; on the training draws (``"search"``) times
        ``1 - margin``, on the held-out draws the budget itself."""
        b = self.spec.budget
        if b is None:
            return math.nan
        if phase not in self.limits:
            ref = b.ref if isinstance(b.ref, float) else self.reference(phase).budget
            factor = (1.0 - self.spec.margin) if phase == "search" else 1.0
            self.limits[phase] = ref * factor
        return self.limits[phase]

    def evaluate(self, points: Sequence[dict], phase: str = "search") -> list[Candidate]:
        """Candidates for ``points`` on the draws of ``phase`` (``"search"``,
        ``"sensitivity"``: training draws; ``"heldout"``: held-out draws)."""
        limit = self.limit("heldout" if phase.startswith("heldout") else "search")
        seeds = self._draws(phase)
        out: list[Candidate | None] = [self.study.get(phase, p) for p in points]
        todo = [i for i, c in enumerate(out) if c is None]
        exps = [replace(self.spec.experiment(points[i]), seed=s) for i in todo for s in seeds]
        if exps:
            rows = run_draws(exps, self.spec.after, self.runner, self.progress)
            self.runs += len(rows)
            n = len(seeds)
            for j, i in enumerate(todo):
                c = summarise(
                    points[i],
                    rows[j * n : (j + 1) * n],
                    self.spec.objective,
                    self.spec.quantile,
                    self.spec.budget.metric if self.spec.budget else None,
                    limit,
                )
                self.study.add(phase, c)
                out[i] = c
        return out  # type: ignore[return-value]
