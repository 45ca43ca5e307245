"""Optimisers for :mod:`.tuning`, all on the unit cube of a :class:`~.tuning.TuneSpec`
(log-uniform where a parameter's lower bound is > 0), all deterministic given the
spec's ``optimiser_seed`` (so a study replays exactly on resume), all stopped after
exactly ``spec.trials`` candidates.

Each is a function ``(objective, spec)`` where ``objective(Z)`` takes an ``(k, d)``
array of unit-cube points, evaluates them in one batch (``k`` x draws runs on all
cores) and returns their penalised values (:attr:`~.tuning.Candidate.value`); it raises
:class:`Exhausted` once the trial budget is spent.

- ``de``: SciPy's ``differential_evolution`` (population 5 d, Latin hypercube start
  plus the base experiment's point, ``rand1bin``, dithered mutation, whole generations
  evaluated as one batch);
- ``nelder-mead``: SciPy's Nelder-Mead from the base experiment's point, simplex edge
  0.15 of the box, one candidate per batch;
- ``sobol``: scrambled Sobol points (a quasi-random search), 32 per batch;
- ``grid``: the full grid of ``floor(trials ** (1/d))`` points per parameter;
- ``de-nm`` (the default): ``de`` for 60 % of the budget, then Nelder-Mead from its
  best feasible point (simplex edge 0.05) for the rest;
- ``tpe``, ``cmaes``: Optuna's TPE (multivariate, with the budget as a constraint) and
  CMA-ES (from the box centre, penalised values) samplers, 4 candidates per batch (need
  the ``tune`` extra: optuna, cmaes).

docs/tuning.md compares them on the paper's problem.
"""

from __future__ import annotations

import itertools

import numpy as np

from ..errors import RapmError


class Exhausted(Exception):
    """The trial budget is spent (raised by the objective, caught by the driver)."""


def _de(objective, spec):
    from scipy.optimize import differential_evolution

    d = len(spec.params)
    differential_evolution(
        lambda X: objective(np.atleast_2d(X.T)),
        bounds=[(0.0, 1.0)] * d,
        vectorized=True,
        updating="deferred",
        popsize=5,
        maxiter=10**6,
        init="latinhypercube",
        x0=spec.to_unit(spec.start()),
        mutation=(0.5, 1.0),
        recombination=0.7,
        polish=False,
        tol=0.0,
        atol=0.0,
        seed=spec.optimiser_seed,
    )


def _nelder_mead(objective, spec):
    from scipy.optimize import minimize

    d = len(spec.params)
    z0 = np.clip(spec.to_unit(spec.start()), 0.0, 1.0)
    simplex = [z0]
    for j in range(d):
        z = z0.copy()
        z[j] = z[j] + 0.15 if z[j] + 0.15 <= 1.0 else z[j] - 0.15
        simplex.append(z)
    while True:  # restart from the best point with a smaller simplex until the budget is spent
        res = minimize(
            lambda z: float(objective(z[None, :])[0]),
            z0,
            method="Nelder-Mead",
            bounds=[(0.0, 1.0)] * d,
            options={
                "initial_simplex": np.array(simplex),
                "xatol": 1e-3,
                "fatol": 1e-4,
                "maxfev": spec.trials,
            },
        )
        z0 = np.clip(res.x, 0.0, 1.0)
        simplex = [z0] + [np.clip(z0 + 0.05 * e, 0, 1) for e in np.eye(d)]


class _Stage(Exception):
    """A stage of a composite optimiser spent its share of the budget."""


def _staged(objective, n):
    """``objective`` limited to ``n`` more candidates (then :class:`_Stage`)."""
    stop = len(objective.history) + n

    def f(Z):
        Z = np.atleast_2d(Z)
        left = stop - len(objective.history)
        if left <= 0:
            raise _Stage
        vals = objective(Z[:left])
        if len(Z) > left:
            raise _Stage
        return vals

    return f


def _de_nm(objective, spec):
    """``de`` for 60 % of the budget, then Nelder-Mead from the best feasible point
    (simplex edge 0.05) for the rest."""
    from scipy.optimize import minimize

    share = max(1, int(0.6 * spec.trials))
    try:
        _de(_staged(objective, share), spec)
    except _Stage:
        pass
    feas = [c for c in objective.history if c.feasible]
    best = (
        min(feas, key=lambda c: c.objective)
        if feas
        else min(objective.history, key=lambda c: c.value)
    )
    d = len(spec.params)
    z0 = np.clip(spec.to_unit(best.params), 0.0, 1.0)
    while True:
        simplex = [z0] + [
            np.clip(z0 + 0.05 * e, 0, 1) if z0[j] <= 0.95 else z0 - 0.05 * e
            for j, e in enumerate(np.eye(d))
        ]
        res = minimize(
            lambda z: float(objective(z[None, :])[0]),
            z0,
            method="Nelder-Mead",
            bounds=[(0.0, 1.0)] * d,
            options={
                "initial_simplex": np.array(simplex),
                "xatol": 1e-4,
                "fatol": 1e-5,
                "maxfev": spec.trials,
            },
        )
        z0 = np.clip(res.x, 0.0, 1.0)


def _sobol(objective, spec):
    from scipy.stats import qmc

    d = len(spec.params)
    pts = qmc.Sobol(d, scramble=True, seed=spec.optimiser_seed).random(
        1 << int(np.ceil(np.log2(max(spec.trials, 2))))
    )
    for s in range(0, len(pts), 32):
        objective(pts[s : s + 32])


def grid_points(spec) -> np.ndarray:
    d = len(spec.params)
    n = max(2, int(np.floor(spec.trials ** (1.0 / d) + 1e-9)))
    axis = np.linspace(0.0, 1.0, n)
    return np.array(list(itertools.product(axis, repeat=d)))


def _grid(objective, spec):
    pts = grid_points(spec)
    for s in range(0, len(pts), 64):
        objective(pts[s : s + 64])


def _optuna(objective, spec, kind):
    try:
        import optuna
    except ImportError:
        raise RapmError(
            f"optimiser {kind!r} needs optuna: pip install 'rapm[tune]' (or use de)"
        ) from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    d = len(spec.params)
    if kind == "tpe":
        modern = hasattr(optuna.trial.Trial, "set_constraint")  # optuna >= 5
        sampler = optuna.samplers.TPESampler(
            seed=spec.optimiser_seed,
            multivariate=True,
            **({} if modern else {"constraints_func": lambda t: (t.user_attrs["violation"],)}),
        )
    else:
        sampler = optuna.samplers.CmaEsSampler(seed=spec.optimiser_seed)
    study = optuna.create_study(sampler=sampler, direction="minimize")
    while True:
        trials = [study.ask() for _ in range(4)]
        Z = np.array([[t.suggest_float(f"z{j}", 0.0, 1.0) for j in range(d)] for t in trials])
        vals = objective(Z)
        for t, v in zip(trials, vals, strict=True):
            violation = float(v - 1000.0 + 1e-9) if v >= 1000.0 else 0.0
            if kind == "tpe" and hasattr(t, "set_constraint"):
                t.set_constraint("budget", violation)
            else:
                t.set_user_attr("violation", violation)
            study.tell(t, float(v))


def _tpe(objective, spec):
    _optuna(objective, spec, "tpe")


def _cmaes(objective, spec):
    _optuna(objective, spec, "cmaes")


OPTIMISERS = {
    "de": _de,
    "de-nm": _de_nm,
    "nelder-mead": _nelder_mead,
    "sobol": _sobol,
    "grid": _grid,
    "tpe": _tpe,
    "cmaes": _cmaes,
}


class BudgetedObjective:
    """Wraps an evaluator into the optimisers' objective, stopping at ``spec.trials``."""

    def __init__(self, spec, evaluator, on_batch=None):
        self.spec = spec
        self.evaluator = evaluator
        self.on_batch = on_batch
        self.history = []

    def __call__(self, Z) -> np.ndarray:
        Z = np.atleast_2d(np.asarray(Z, dtype=float))
        left = self.spec.trials - len(self.history)
        if left <= 0:
            raise Exhausted
        cut = len(Z) > left
        pts = [self.spec.from_unit(z) for z in Z[:left]]
        cands = self.evaluator.evaluate(pts, "search")
        self.history.extend(cands)
        if self.on_batch is not None:
            self.on_batch(len(cands))
        if cut or len(self.history) >= self.spec.trials:
            raise Exhausted
        return np.array([c.value for c in cands])


def optimise(spec, evaluator, on_batch=None) -> list:
    """Run ``spec.optimiser`` for ``spec.trials`` candidates; the candidates in order."""
    obj = BudgetedObjective(spec, evaluator, on_batch)
    try:
        OPTIMISERS[spec.optimiser](obj, spec)
    except Exhausted:
        pass
    return obj.history
