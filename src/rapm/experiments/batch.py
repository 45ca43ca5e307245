"""Many closed-loop experiments at once, on all cores, returning per-run metrics.

:func:`run_batch` runs a list of :class:`~.run.Experiment` (differing in seed,
scenario, gains, trajectory...) and returns one metrics dict per run, in input order,
with the keys of :func:`rapm.simulation.result.metrics` (plus ``"index"``, ``"seed"``
and, with ``keep_series=True``, ``"result"``: the run's :class:`RunResult`). Without
``keep_series`` only the metrics outlive a run, so memory stays bounded by the runs in
flight (one per worker), whatever the batch size.

Where the loop runs compiled (a plant and a law with kernels: the rigid plant and every
built-in law or user law with a ``kernel``), runs that share the nominal model, the
path, its sample grid and the divergence bound (:func:`.unit.lane_key`: the seeds of an
experiment, the cells of a sweep) go, up to :data:`.unit.LANE_WIDTH` at a time, into
one lock-step call (:mod:`rapm.simulation.lockstep`), which releases the GIL; each
run's numbers equal the run done alone, bit for bit. The default ``backend="threads"``
then keeps every core busy with no process start-up, no pickling and one copy of the
compiled code. ``backend="processes"`` uses a
:class:`concurrent.futures.ProcessPoolExecutor` instead (for plants that hold the
GIL, e.g. MuJoCo through the Python loop).

:func:`seeded` makes ``n`` experiments from one with independent seeds drawn by
``numpy.random.SeedSequence(root).spawn(n)``.

On a cluster the same function runs per run: ``run_one(exp)`` is a plain,
picklable function of a picklable :class:`Experiment`, e.g. with Dask
``client.gather(client.map(run_one, experiments))`` or with Ray
``ray.get([ray.remote(run_one).remote(e) for e in experiments])`` (see
docs/performance.md; neither is a dependency of rapm).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, ThreadPoolExecutor, wait
from dataclasses import replace

import numpy as np

from ..errors import ParameterError
from .executors import map_runs
from .run import Experiment
from .unit import LANE_WIDTH, _Setup, lane_groups, run_lanes, run_one

__all__ = ["BACKENDS", "run_batch", "run_one", "seeded"]

BACKENDS = ("threads", "processes")


def seeded(base: Experiment, n: int, root_seed: int = 0) -> list[Experiment]:
    """``n`` copies of ``base`` with independent seeds from ``SeedSequence(root_seed)``."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise ParameterError("n", n, "must be an integer >= 0")
    children = np.random.SeedSequence(root_seed).spawn(n)
    return [replace(base, seed=int(c.generate_state(1, np.uint64)[0] >> 1)) for c in children]


def _run_chunk(exps, start, keep_series, internal_torque, after, setup=None, width=LANE_WIDTH):
    """The metrics of ``exps`` (batch indices from ``start``), in lock-step groups."""
    out: list[dict | None] = [None] * len(exps)
    for g in lane_groups(exps, width):
        rows = run_lanes(
            [exps[j] for j in g], [start + j for j in g], keep_series, internal_torque, after, setup
        )
        for j, row in zip(g, rows, strict=True):
            out[j] = row
    return out


def _run_group(exps, indices, keep_series, internal_torque, after, setup):
    return run_lanes(
        [exps[i] for i in indices], indices, keep_series, internal_torque, after, setup
    )


def run_batch(
    experiments: Sequence[Experiment] | Callable[[int], Experiment],
    n: int | None = None,
    workers: int | None = None,
    keep_series: bool = False,
    internal_torque: bool = False,
    after: float = 0.0,
    backend: str = "threads",
    progress: Callable[[int], object] | None = None,
    executor: str | None = None,
    address=None,
) -> list[dict]:
    """Run every experiment; one metrics dict per run, in input order.

    ``experiments`` is a sequence of :class:`Experiment` or a builder ``i -> Experiment``
    called for ``i in range(n)``. ``workers`` defaults to all cores
    (``os.cpu_count()``). ``keep_series`` adds each run's :class:`RunResult` under
    ``"result"`` (memory grows with the batch); ``internal_torque`` passes the nominal
    model to the metrics explicitly (``rms_internal_torque_Nm`` is in every run's metrics
    anyway, from the run's own model: the same number); ``after`` [s] is
    the metrics window start. ``progress`` is called with the number of runs finished.
    ``executor`` ``"local"``/``"dask"``/``"ray"`` (with ``address``) runs them through
    :func:`.executors.map_runs` instead (retries, a record per failed run).
    """
    if callable(experiments):
        if n is None:
            raise ParameterError("n", n, "is required with a builder function")
        experiments = [experiments(i) for i in range(n)]
    exps = list(experiments)
    for e in exps:
        if not isinstance(e, Experiment):
            raise ParameterError("experiments", type(e).__name__, "must be Experiment objects")
    if executor is not None:
        return map_runs(
            exps,
            executor,
            address,
            workers=workers,
            backend=backend,
            progress=progress,
            keep_series=keep_series,
            internal_torque=internal_torque,
            after=after,
        )
    if backend not in BACKENDS:
        raise ParameterError("backend", backend, f"must be one of {BACKENDS}")
    workers = (os.cpu_count() or 1) if workers is None else int(workers)
    if workers < 1:
        raise ParameterError("workers", workers, "must be >= 1")
    out: list[dict | None] = [None] * len(exps)
    setup = _Setup()  # this batch's cache (threads share it)
    if backend == "threads" or workers == 1 or len(exps) <= 1:
        # one task per lock-step group (runs sharing a lane key, LANE_WIDTH at most)
        tasks = [(g[0], g) for g in lane_groups(exps, LANE_WIDTH)]
    else:
        size = max(1, min(64, len(exps) // (4 * workers)))
        tasks = [(s, list(range(s, min(len(exps), s + size)))) for s in range(0, len(exps), size)]
        setup = None  # each process has its own

    def store(idx, res):
        for i, row in zip(idx, res, strict=True):
            out[i] = row
        if progress is not None:
            progress(len(res))

    if workers == 1 or len(exps) <= 1:
        for _, g in tasks:
            store(g, _run_group(exps, g, keep_series, internal_torque, after, setup))
        return out  # type: ignore[return-value]
    if backend == "threads":
        pool = ThreadPoolExecutor(max_workers=workers)
    else:
        pool = ProcessPoolExecutor(max_workers=workers)
    with pool:
        # a bounded window of tasks in flight keeps memory flat for huge batches
        window = 4 * workers
        pending = {}
        it = iter(tasks)

        def submit():
            for s, g in it:
                if setup is not None:
                    f = pool.submit(_run_group, exps, g, keep_series, internal_torque, after, setup)
                else:  # a process: only its experiments are pickled
                    f = pool.submit(
                        _run_chunk, [exps[i] for i in g], s, keep_series, internal_torque, after
                    )
                pending[f] = g
                if len(pending) >= window:
                    return

        submit()
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                store(pending.pop(f), f.result())
            submit()
    return out  # type: ignore[return-value]
