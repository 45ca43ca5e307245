"""Run a tuning (:class:`~.tuning.TuneSpec`): optimise on the training draws, probe the
objective around the optimum, evaluate the optimum (and the budget's reference) on the
held-out draws, and write the tuned experiment as a TOML file.

Pure: no printing, no files except the study (given a path); ``rapm tune`` writes
the results.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..experiments.run import Experiment
from .optimisers import optimise
from .tuning import Candidate, Evaluator, Study, TuneSpec, TuningError, within_budget

#: Sensitivity probes: multiplicative factors for log-scaled parameters, offsets as a
#: fraction of the range for linear ones.
FACTORS = (0.8, 0.9, 1.1, 1.25)
OFFSETS = (-0.1, -0.05, 0.05, 0.1)


@dataclass
class TuneResult:
    spec: TuneSpec
    history: list  # search candidates, in evaluation order
    best: Candidate
    limit: float  # the budget limit on the training draws (NaN: no budget)
    reference: Candidate | None = None
    sensitivity: list = field(default_factory=list)  # (param, probe, Candidate)
    heldout: Candidate | None = None
    heldout_reference: Candidate | None = None
    heldout_limit: float = math.nan
    start: Candidate | None = None  # the base experiment's own point on the training draws
    runs: int = 0  # runs made by this invocation (a resumed study's cached ones excluded)
    resumed: int = 0  # entries answered from an existing study
    wall_s: float = 0.0

    @property
    def tuned_options(self) -> dict:
        return self.spec.options(self.best.params)

    @property
    def convergence_trial(self) -> int:
        """The 1-based trial after which the best value stayed within 1 % of the final
        best objective (the 'runs to converge' = this x draws)."""
        best = self.best.objective
        run_best = math.inf
        for i, c in enumerate(self.history):
            if c.feasible:
                run_best = min(run_best, c.objective)
            if run_best <= best * 1.01:
                return i + 1
        return len(self.history)

    def beats(self) -> float | None:
        """Fraction of held-out draws on which the tuned point's objective beats the
        reference's (paired by draw); None without a named reference or held-out draws."""
        a, b = self.heldout, self.heldout_reference
        if a is None or b is None or not a.objective_draws:
            return None
        x = np.asarray(a.objective_draws)
        y = np.asarray(b.objective_draws)
        return float(np.mean(x < y))

    def summary(self) -> dict:
        def cand(c):
            return None if c is None else c.record()

        return {
            "tuned_options": self.tuned_options,
            "best": cand(self.best),
            "budget_limit": self.limit,
            "reference": cand(self.reference),
            "start": cand(self.start),
            "heldout": cand(self.heldout),
            "heldout_reference": cand(self.heldout_reference),
            "heldout_budget_limit": self.heldout_limit,
            "heldout_budget_holds": (
                None
                if self.heldout is None or not math.isfinite(self.heldout_limit)
                else within_budget(self.heldout.budget, self.heldout_limit)
            ),
            "heldout_fraction_beating_reference": self.beats(),
            "n_trials": len(self.history),
            "n_feasible": sum(c.feasible for c in self.history),
            "convergence_trial": self.convergence_trial,
            "runs_this_invocation": self.runs,
            "entries_resumed": self.resumed,
            "wall_s": self.wall_s,
            "sensitivity": [{"param": p, "probe": f, **c.record()} for p, f, c in self.sensitivity],
        }


def sensitivity_points(spec: TuneSpec, best: dict) -> list[tuple[str, float, dict]]:
    """``(param, probe, options)`` around ``best``: each parameter moved alone."""
    out = []
    for p, (lo, hi), lg in zip(spec.params, spec.bounds, spec.log_scaled(), strict=True):
        for k in range(len(FACTORS)):
            v = best[p] * FACTORS[k] if lg else max(0.0, best[p] + OFFSETS[k] * (hi - lo))
            out.append((p, FACTORS[k] if lg else OFFSETS[k], {**best, p: float(v)}))
    return out


def run_tuning(
    spec: TuneSpec,
    study_path=None,
    runner=None,
    progress=None,
    on_trials=None,
    sensitivity: bool = True,
    evaluate_heldout: bool = True,
) -> TuneResult:
    """Tune ``spec``; raises :class:`TuningError` when no candidate is feasible.

    ``study_path`` (a ``.jsonl`` file) makes the tuning resumable; ``runner`` replaces
    :func:`.batch.run_batch`; ``progress(n)`` is called per finished run,
    ``on_trials(n)`` per batch of finished candidates; ``sensitivity`` and
    ``evaluate_heldout`` switch those evaluations off."""
    t0 = time.perf_counter()
    study = Study(spec, study_path)
    ev = Evaluator(spec, study, runner, progress)
    limit = ev.limit("search")
    history = optimise(spec, ev, on_trials)
    feas = [c for c in history if c.feasible]
    if not feas:
        least = min(history, key=lambda c: c.violation)
        why = (
            f"{least.n - least.n_ok} of {least.n} draws not acceptable ({least.failure})"
            if least.n_ok < least.n
            else f"{spec.budget.metric} {least.budget:.4g} > limit {limit:.4g}"
        )
        what = (
            f"budget {spec.budget.text()} is infeasible"
            if spec.budget is not None
            else "no candidate is acceptable"
        )
        raise TuningError(
            f"{what} in the bounds: none of {len(history)} candidates met it on "
            f"{spec.seeds} draws (closest: {why} at "
            + ", ".join(f"{k}={v:.4g}" for k, v in least.params.items())
            + ")"
        )
    best = min(feas, key=lambda c: c.objective)
    res = TuneResult(spec, history, best, limit, reference=ev.reference("search"))
    res.start = ev.evaluate([spec.start()], "start")[0]
    if sensitivity:
        probes = sensitivity_points(spec, best.params)
        cands = ev.evaluate([o for _, _, o in probes], "sensitivity")
        res.sensitivity = [(p, f, c) for (p, f, _), c in zip(probes, cands, strict=True)]
    if evaluate_heldout and spec.heldout > 0:
        res.heldout = ev.evaluate([best.params], "heldout")[0]
        res.heldout_reference = ev.reference("heldout")
        res.heldout_limit = ev.limit("heldout")
    res.runs = ev.runs
    res.resumed = study.resumed
    res.wall_s = time.perf_counter() - t0
    return res


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("inf" if v > 0 else "-inf" if v < 0 else "nan")
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to TOML")


def experiment_toml(exp: Experiment, header: str = "") -> str:
    """``exp`` as an experiment file (``[experiment]``, ``[trajectory]``,
    ``[controller]``) that :func:`.run.load_experiment` reads back."""
    s = exp.settings()
    e = {
        "mechanism": s["mechanism"],
        "duration": float(s["duration"]),
        "sample_time": float(s["sample_time"]),
        "scenario": exp.scenario.name,
        "seed": s["seed"],
        "plant": s["plant"],
        "substeps": s["substeps"],
        "max_task_error": float(s["max_task_error"]),
        "engine": s["engine"],
    }
    if exp.model:
        e["model"] = exp.model
    lines = [f"# {line}" for line in header.splitlines()] + ["[experiment]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in e.items()]
    lines += ["", "[trajectory]"]
    # TOML has no null: a setting left at None (a platform circle's ``phi_period``, one
    # revolution) is left out, which the loader reads back as the same default
    traj = exp.trajectory.settings().items()
    lines += [f"{k} = {_toml_value(v)}" for k, v in traj if v is not None]
    lines += ["", "[controller]", f"kind = {_toml_value(exp.controller)}"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in exp.controller_options.items()]
    return "\n".join(lines) + "\n"
