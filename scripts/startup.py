"""Start-up figures (BENCHMARKS.md, "Start-up"): ``rapm --help``, ``--version``, an
argument error, and the first paper run of a process with an empty and a warm kernel
cache.

    PYTHONPATH=src python scripts/startup.py [--repeats 7] [--no-cold]

Each figure runs in a fresh child process (``python -m rapm.cli.main ...`` or a paper
run); wall time is the median over repeats; the cold start gives the child's wall and
CPU time (user + system, from ``getrusage``: less distorted by a shared machine), with
``XDG_CACHE_HOME`` a new empty temporary directory (so the numba cache is empty).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

PAPER_RUN = (
    "import time; t0 = time.perf_counter()\n"
    "from rapm.studies.bench import paper_experiment\n"
    "from rapm.experiments.run import run\n"
    "t1 = time.perf_counter(); run(paper_experiment()); t2 = time.perf_counter()\n"
    "c = []\n"
    "for _ in range(20):\n"
    "    c0 = time.thread_time(); run(paper_experiment()); c.append(time.thread_time() - c0)\n"
    "c.sort()\n"
    "print(f'{t1 - t0:.3f} {t2 - t1:.3f} {c[10] * 1e3:.2f}')\n"
)


def child(args, env=None):
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(args, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return wall, cpu, p


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--no-cold", action="store_true")
    a = ap.parse_args(argv)
    py = sys.executable
    env = dict(os.environ)
    for label, cmd in [
        ("rapm --help", ["--help"]),
        ("rapm --version", ["--version"]),
        ("rapm simulate (missing argument)", ["simulate"]),
        ("rapm bench --help", ["bench", "--help"]),
    ]:
        runs = [child([py, "-m", "rapm.cli.main", *cmd], env) for _ in range(a.repeats)]
        walls = [r[0] for r in runs]
        cpus = [r[1] for r in runs]
        print(
            f"{label:36s} wall median {statistics.median(walls):.3f} s (min {min(walls):.3f}), "
            f"CPU median {statistics.median(cpus):.3f} s"
        )
    if a.no_cold:
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        env_cold = dict(env, XDG_CACHE_HOME=tmp)
        env_cold.pop("NUMBA_CACHE_DIR", None)
        wall, cpu, p = child([py, "-c", PAPER_RUN], env_cold)
        imp, first, _ = p.stdout.split()
        print(
            f"first paper run, empty cache: {wall:.1f} s wall, {cpu:.1f} s CPU "
            f"(import {imp} s, run {first} s)"
        )
        wall, cpu, p = child([py, "-c", PAPER_RUN], env_cold)
        imp, first, warm = p.stdout.split()
        print(
            f"first paper run, warm cache:  {wall:.2f} s wall, {cpu:.2f} s CPU "
            f"(import {imp} s, run {first} s); then a paper run {warm} ms thread CPU"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
