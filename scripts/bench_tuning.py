"""Benchmark of `rapm tune`'s optimisers on the paper's problem (docs/tuning.md, BENCHMARKS.md).

Coordination controller (S^+ map), realistic scenario, R, P, Kd in a log box, mean RMS joint
error over t >= 0.3 s on N plant draws, budget: mean whole-run peak torque <= APD at the paper's
gains on the same draws. Each optimiser gets the same trial budget; a dense grid is run once as
the check. Writes a JSON of every figure and prints a markdown table.

    PYTHONPATH=src python scripts/bench_tuning.py --seeds 20 --trials 90 --grid 8 --out bench.json
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace

from rapm.experiments.run import load_experiment
from rapm.studies.tune import run_tuning
from rapm.studies.tuning import Budget, TuneSpec, TuningError

BOUNDS = ((0.1, 300.0), (10.0, 1000.0), (20.0, 2000.0))


def spec(base, seeds, trials, optimiser, seed=0):
    return TuneSpec(
        base,
        ("R", "P", "Kd"),
        BOUNDS,
        objective="rms_e_a",
        budget=Budget.parse("peak_torque<=apd-paper"),
        seeds=seeds,
        heldout=0,
        trials=trials,
        optimiser=optimiser,
        optimiser_seed=seed,
    )


def one(base, seeds, trials, optimiser, seed):
    t = time.perf_counter()
    try:
        res = run_tuning(spec(base, seeds, trials, optimiser, seed), sensitivity=False)
    except TuningError as exc:
        return {
            "optimiser": optimiser,
            "seed": seed,
            "trials": trials,
            "runs": None,
            "wall_s": time.perf_counter() - t,
            "best": math.nan,
            "best_params": None,
            "convergence_trial": None,
            "best_at": {},
            "n_feasible": 0,
            "failure": str(exc),
        }
    wall = time.perf_counter() - t
    best_at = {}
    run_best = math.inf
    for i, c in enumerate(res.history):
        if c.feasible:
            run_best = min(run_best, c.objective)
        best_at[i + 1] = run_best
    marks = [k for k in (15, 30, 45, 60, 90, 120, 180) if k <= len(res.history)]
    return {
        "optimiser": optimiser,
        "seed": seed,
        "trials": len(res.history),
        "runs": res.runs,
        "wall_s": wall,
        "best": res.best.objective,
        "best_params": res.best.params,
        "convergence_trial": res.convergence_trial,
        "best_at": {k: best_at[k] for k in marks},
        "n_feasible": sum(c.feasible for c in res.history),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--trials", type=int, default=90)
    ap.add_argument("--grid", type=int, default=8, help="points per parameter (0: no grid)")
    ap.add_argument("--optimisers", default="de,nelder-mead,sobol,tpe,cmaes")
    ap.add_argument("--reps", type=int, default=2, help="optimiser seeds each")
    ap.add_argument("--map", default="pinv", help="the coordination map: pinv or transpose")
    ap.add_argument("--out", default="bench_tuning.json")
    a = ap.parse_args()
    base = load_experiment("examples/paper_coordination_pinv.toml")
    base = replace(base, controller_options={**base.controller_options, "map": a.map})
    rows = []
    for opt in a.optimisers.split(","):
        for s in range(a.reps):
            rows.append(one(base, a.seeds, a.trials, opt, s))
            print(json.dumps(rows[-1]), flush=True)
    grid = one(base, a.seeds, a.grid**3, "grid", 0) if a.grid else None
    if grid:
        print(json.dumps(grid), flush=True)
    with open(a.out, "w") as fh:
        json.dump({"settings": vars(a), "rows": rows, "grid": grid}, fh, indent=1)
    g = grid["best"] if grid else math.nan
    print(
        "\n| optimiser | seed | trials | runs | wall (s) | best (1e-3 rad) | vs grid | "
        "within 1 % from trial |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in [*rows, *([grid] if grid else [])]:
        print(
            f"| {r['optimiser']} | {r['seed']} | {r['trials']} | {r['runs']} | "
            f"{r['wall_s']:.1f} | {1e3 * r['best']:.4f} | {r['best'] / g - 1:+.2%} | "
            f"{r['convergence_trial']} |"
        )


if __name__ == "__main__":
    main()
