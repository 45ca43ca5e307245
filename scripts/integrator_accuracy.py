"""Accuracy-cost curves of the plant integrators on the paper run (docs/performance.md).

    PYTHONPATH=src python scripts/integrator_accuracy.py [--quick] [--json FILE]
    PYTHONPATH=src python scripts/integrator_accuracy.py --bs3-tableau

For APD and coordination (map "pinv") at the paper gains, realistic scenario, seed 0:
the reference (RK4, 200 substeps per sample), then for each integrator setting the
one-sample error (max |dqa| over the run, the contract's measure), the closed-loop error
with the scenario's 17-bit encoders and with exact encoders, and the cost: the plant's
time for the 700 samples of the run (its kernel called in a compiled loop along the
reference states, single thread, median thread CPU time of repeats) and its forward-dynamics
evaluations per run.

``--bs3-tableau``: only the plant's time over each run's reference states for BS3 written
out on scalars (the default) against the same tableau through the generic kernel
(``erk_advance``), at the default tolerance: why the unrolled form is kept.
"""

from __future__ import annotations

import argparse
import functools
import json
import statistics
import sys
import time

import numba
import numpy as np

from rapm.simulation.integrators import (
    BS3_A,
    BS3_E,
    DP5_A,
    DP5_E,
    INTEGRATORS,
    bs3_advance_tol,
    erk_advance,
)
from rapm.studies.accuracy import closed_loop_error, one_sample_errors, reference
from rapm.studies.bench import paper_experiment
from rapm.studies.reproduce import PAPER_CONTROLLERS


@numba.njit(nogil=True)
def _replay(fn, P, me, X, TAU, dt, substeps, sm):
    s = 0.0
    for k in range(X.shape[0] - 1):
        y, _st = fn(P, me, X[k], TAU[k], dt, substeps, True, sm)
        s += y[0]
    return s


TABLEAUX = {"dopri5": (DP5_A, DP5_E, 4), "bs3": (BS3_A, BS3_E, 2)}


@numba.njit(nogil=True)
def _replay_tol(P, me, X, TAU, dt, substeps, sm, A, E, order, tol):
    nev = 0
    for k in range(X.shape[0] - 1):
        _y, _st, ne = erk_advance(P, me, X[k], TAU[k], dt, substeps, True, sm, A, E, order, tol)
        nev += ne
    return nev


@numba.njit(nogil=True)
def _replay_bs3(P, me, X, TAU, dt, substeps, sm, A, E, order, tol):
    nev = 0
    for k in range(X.shape[0] - 1):
        _y, _st, ne = bs3_advance_tol(P, me, X[k], TAU[k], dt, substeps, True, sm, tol)
        nev += ne
    return nev


def _plant_ms(call, repeats):
    """Median thread CPU time [ms] of ``call()`` (a shared machine distorts it least)."""
    call()
    ts = []
    for _ in range(repeats):
        t0 = time.thread_time()
        call()
        ts.append(time.thread_time() - t0)
    return statistics.median(ts) * 1e3


def settings(quick):
    rk4 = [1, 2, 3, 4, 5, 6, 8, 10, 12, 16, 20, 40]
    semi = [1, 10, 100, 1000]
    tols = [1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12]
    if quick:
        rk4, semi, tols = [1, 5, 10], [10], [1e-8, 1e-10]
    return (
        [("rk4", s, None) for s in rk4]
        + [("semi_implicit", s, None) for s in semi]
        + [("dopri5", 1, t) for t in tols]
        + [("bs3", 1, t) for t in tols]
    )


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json")
    ap.add_argument("--closed-loop", action="store_true", help="also re-run whole runs")
    ap.add_argument("--bs3-tableau", action="store_true", help="unrolled BS3 vs its tableau")
    a = ap.parse_args(argv)
    if a.bs3_tableau:
        return bs3_tableau()
    rows = []
    for name in ("apd", "coordination_pinv"):
        kind, opts = PAPER_CONTROLLERS[name]
        exp = paper_experiment(controller=kind, controller_options=dict(opts))
        ref = reference(exp)
        ref_exact = reference(exp, encoders=False) if a.closed_loop else None
        P, me, Ts = ref.mechanism.P, ref.mechanism.me, exp.sample_time
        X, TAU = np.ascontiguousarray(ref.x), np.ascontiguousarray(ref.tau)
        for integ, sub, tol in settings(a.quick):
            kern = None
            if tol is not None:
                tab = TABLEAUX[integ]

                def kern(P_, me_, x, tau, dt, s, f, sm, _t=tol, _tab=tab):
                    y, st, _ = erk_advance(P_, me_, x, tau, dt, s, f, sm, *_tab, _t)
                    return y, st

            e1 = one_sample_errors(ref, integ, sub, kernel=kern)
            row = {
                "controller": name,
                "integrator": integ,
                "substeps": sub,
                "tol": tol,
                "one_sample_max_rad": float(np.max(e1)),
                "one_sample_median_rad": float(np.median(e1)),
            }
            if tol is None:
                fn = INTEGRATORS[integ]
                row["plant_ms"] = _plant_ms(
                    functools.partial(_replay, fn, P, me, X, TAU, Ts, sub, 1e-3),
                    3 if a.quick else 7,
                )
                row["evaluations"] = (4 if integ == "rk4" else 1) * sub * (len(X) - 1)
            else:
                rep = _replay_bs3 if integ == "bs3" else _replay_tol  # bs3: the scalar kernel
                row["plant_ms"] = _plant_ms(
                    functools.partial(rep, P, me, X, TAU, Ts, sub, 1e-3, *tab, tol),
                    3 if a.quick else 7,
                )
                row["evaluations"] = int(rep(P, me, X, TAU, Ts, sub, 1e-3, *tab, tol))
            if a.closed_loop:
                row["closed_loop_quantized_rad"] = closed_loop_error(ref, integ, sub, True, kern)
                row["closed_loop_exact_rad"] = closed_loop_error(ref_exact, integ, sub, False, kern)
            rows.append(row)
            print(
                f"{name:18s} {integ:13s} sub {sub:5d} tol {tol!s:7s} "
                f"1-sample max {row['one_sample_max_rad']:.2e} "
                f"med {row['one_sample_median_rad']:.1e}  "
                + (
                    f"closed q {row['closed_loop_quantized_rad']:.1e} "
                    f"exact {row['closed_loop_exact_rad']:.1e}  "
                    if a.closed_loop
                    else ""
                )
                + f"plant {row['plant_ms']:.3f} ms  evals {row['evaluations']}",
                flush=True,
            )
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


def bs3_tableau() -> int:
    from rapm.simulation.integrators import BS3_TOL

    for name in ("apd", "coordination_pinv"):
        kind, opts = PAPER_CONTROLLERS[name]
        exp = paper_experiment(controller=kind, controller_options=dict(opts))
        ref = reference(exp)
        X, TAU = np.ascontiguousarray(ref.x), np.ascontiguousarray(ref.tau)
        args = (ref.mechanism.P, ref.mechanism.me, X, TAU, exp.sample_time, 1, 1e-3)
        args += (BS3_A, BS3_E, 2, BS3_TOL)
        u = _plant_ms(functools.partial(_replay_bs3, *args), 9)
        t = _plant_ms(functools.partial(_replay_tol, *args), 9)
        ev = (_replay_bs3(*args), _replay_tol(*args))
        print(
            f"{name}: plant over the run's {len(X) - 1} samples: unrolled {u:.3f} ms, "
            f"tableau {t:.3f} ms ({t / u - 1:+.0%}); evaluations {ev[0]}, {ev[1]}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
