"""Lock-step batches: CPU time per run against the lane width, and the 1000-run batch.

    PYTHONPATH=src python scripts/bench_lockstep.py widths [--n 256] [--repeats 3]
    PYTHONPATH=src python scripts/bench_lockstep.py batch [--n 1000] [--workers 2] [--width 16]

``widths``: one thread, the same ``n`` paper runs (realistic, seeds from
``SeedSequence(2009)``) through ``run_batch(workers=1)`` at each lane width, the widths
alternated in every repeat (A/B/A/B); process CPU time per run, min and median.
``batch``: one batch of ``n`` runs on ``workers`` threads: runs/s (wall), CPU ms/run
(process time), peak RSS. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import time

from rapm.experiments import batch as batch_mod
from rapm.experiments import unit
from rapm.experiments.batch import run_batch, seeded
from rapm.studies.bench import paper_experiment


def _width(w: int) -> None:
    unit.LANE_WIDTH = w
    batch_mod.LANE_WIDTH = w


def widths(a) -> dict:
    exps = seeded(paper_experiment(integrator=a.integrator), a.n, root_seed=2009)
    ws = [int(w) for w in a.widths.split(",")]
    for w in ws:  # warm-up: every width's kernels loaded
        _width(w)
        run_batch(exps[: 2 * w], workers=1)
    times: dict[int, list[float]] = {w: [] for w in ws}
    for _ in range(a.repeats):
        for w in ws:
            _width(w)
            c0 = time.process_time()
            run_batch(exps, workers=1)
            times[w].append((time.process_time() - c0) / a.n * 1e3)
    return {
        "integrator": a.integrator,
        "n": a.n,
        "repeats": a.repeats,
        "cpu_ms_per_run": {
            w: {"min": min(t), "median": statistics.median(t)} for w, t in times.items()
        },
    }


def batch(a) -> dict:
    _width(a.width)
    exps = seeded(paper_experiment(integrator=a.integrator), a.n, root_seed=2009)
    run_batch(exps[: 4 * a.width], workers=a.workers)  # warm-up
    c0 = time.process_time()
    t0 = time.perf_counter()
    rows = run_batch(exps, workers=a.workers)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    return {
        "integrator": a.integrator,
        "width": a.width,
        "workers": a.workers,
        "n": a.n,
        "runs_per_s": a.n / wall,
        "cpu_ms_per_run": cpu / a.n * 1e3,
        "stable": sum(1 for m in rows if m["stable"]),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("what", choices=("widths", "batch"))
    p.add_argument("--n", type=int, default=None)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--width", type=int, default=16)
    p.add_argument("--widths", default="1,4,8,16,32,64")
    p.add_argument("--integrator", default="bs3")
    a = p.parse_args()
    if a.n is None:
        a.n = 256 if a.what == "widths" else 1000
    print(json.dumps(widths(a) if a.what == "widths" else batch(a)))


if __name__ == "__main__":
    main()
