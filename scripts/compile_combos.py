"""Cold compile of a first run, a second law and a second integrator, in one process.

    NUMBA_CACHE_DIR=$(mktemp -d) NUMBA_NUM_THREADS=1 PYTHONPATH=src python scripts/compile_combos.py

Prints, as JSON, the process CPU time [s] of: the first paper run (``coordination_pinv``
on the rigid plant, ``bs3``, realistic), then an APD run on the same plant, then the first
run on ``rk4``; and the warm compiled loop and paper run (thread CPU [ms], min and median
of 30). Run it with an empty ``NUMBA_CACHE_DIR`` (docs/performance.md, "Compilation and
its cache").
"""

from __future__ import annotations

import json
import statistics
import time
from dataclasses import replace

from rapm.experiments.run import build, run
from rapm.simulation.loop import simulate
from rapm.studies.bench import paper_experiment


def _cpu(fn) -> float:
    t = time.process_time()
    fn()
    return time.process_time() - t


def _thread_ms(fn, n: int = 30) -> tuple[float, float]:
    ts = []
    for _ in range(n):
        t = time.thread_time()
        fn()
        ts.append(time.thread_time() - t)
    return round(min(ts) * 1e3, 3), round(statistics.median(ts) * 1e3, 3)


def main() -> None:
    e = paper_experiment()
    out = {
        "first coord bs3": _cpu(lambda: run(e)),
        "+ apd bs3": _cpu(lambda: run(replace(e, controller="apd", controller_options={}))),
        "+ coord rk4": _cpu(lambda: run(replace(e, integrator="rk4"))),
    }
    out = {k: round(v, 1) for k, v in out.items()}
    nominal, plant, ctl = build(e)
    simulate(plant, ctl, e.trajectory, nominal, e.sample_time)
    out["warm loop ms (min, med)"] = _thread_ms(
        lambda: simulate(plant, ctl, e.trajectory, nominal, e.sample_time)
    )
    out["warm run ms (min, med)"] = _thread_ms(lambda: run(e, nominal))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
