"""Run many experiments on an executor: local threads or processes, Dask or Ray.

:func:`map_runs` maps the picklable unit of work :func:`.unit.run_one` (or any
function ``task(exp, index, **options) -> dict``) over a list of
:class:`~.run.Experiment` and returns one record per run, in input order, whatever
the executor:

- ``"local"``: a :class:`concurrent.futures.ThreadPoolExecutor` (``backend="threads"``,
  the default: the compiled loop releases the GIL) or a ``ProcessPoolExecutor``
  (``backend="processes"``) with ``workers`` workers (default: all cores);
- ``"dask"``: a ``distributed.Client`` on ``address`` (a scheduler address such as
  ``"tcp://10.0.0.1:8786"``, or a ``Client``); without ``address`` a
  ``LocalCluster`` of ``workers`` single-threaded worker processes is started and
  closed afterwards;
- ``"ray"``: the running Ray session, or ``ray.init(address)`` (``"auto"``,
  ``"ray://head:10001"``...), or without ``address`` a local Ray with
  ``num_cpus=workers``, shut down afterwards.

Workers get plain records: the experiments carry their seeds (drawn by
:func:`.batch.seeded` from ``SeedSequence.spawn``), so a run's numbers depend only on
its record, never on the executor, the worker or the order; the tests check that
Dask and Ray give the same per-run numbers as the local executor.

Failures are never dropped. Each run is tried up to ``1 + retries`` times inside its
task; a run that still raises returns an *error record*: ``stable = False``,
``failure = "error after N attempt(s): Type: message"``, ``error`` (the traceback)
and ``attempts``. A task lost with its worker (killed process, lost node) is retried
by the executor (Dask's scheduler, Ray's ``max_retries``) and, if it is still lost,
gives an error record for each of its runs.

``progress(k)`` is called in the calling process as runs finish, on every executor.

Scratch space: a local Dask cluster's worker space and a local Ray session's temp and
object-spilling folders go into ``scratch`` (default: a fresh folder under the system
temp dir, removed afterwards), never into the working directory or the project.

Compiled kernels on workers: numba caches them under a digest of rapm's sources
(:func:`rapm._jit.cache_dir`, ``$XDG_CACHE_HOME/rapm/numba/<digest>``); each worker
process that imports rapm uses that folder unless ``NUMBA_CACHE_DIR`` is set, and
local workers inherit the caller's ``NUMBA_CACHE_DIR``. :func:`kernel_cache_status`
reports, in the process that calls it, the cache folder and the closed-loop kernel's
cache hits and misses (``client.run(kernel_cache_status)`` on Dask). On a cluster, see
docs/cluster.md.
"""

from __future__ import annotations

import atexit
import math
import os
import shutil
import tempfile
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor, as_completed

from ..errors import ParameterError, RapmError
from .run import Experiment
from .unit import LANE_WIDTH, lane_groups, run_lanes, run_one

EXECUTORS = ("local", "dask", "ray")
BACKENDS = ("threads", "processes")


class ExecutorNotInstalledError(RapmError, ImportError):
    """The executor's optional extra is not installed."""


def _require(module: str, extra: str):
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise ExecutorNotInstalledError(
            f"executor '{extra}' needs the optional extra: pip install 'rapm[{extra}]'"
        ) from None


def _attempt(task, exp, index, retries, options) -> dict:
    """One run, tried up to ``1 + retries`` times; an error record if every try raised."""
    last = None
    for k in range(1 + retries):
        try:
            return task(exp, index, **options)
        except Exception as exc:
            last = (k + 1, exc, traceback.format_exc())
    attempts, exc, tb = last
    return error_record(exp, index, f"{type(exc).__name__}: {exc}", tb, attempts)


def error_record(exp: Experiment, index: int, message: str, tb: str = "", attempts: int = 1):
    """The record of a run that could not be run (counted as unstable, never dropped)."""
    return {
        "index": index,
        "seed": exp.seed,
        "stable": False,
        "failure": f"error after {attempts} attempt(s): {message}",
        "error": tb or message,
        "attempts": attempts,
    }


def run_chunk(items, retries: int, options: dict, task=run_one) -> list[dict]:
    """The records of ``items`` (``[(index, Experiment), ...]``): one task's work."""
    return [_attempt(task, e, i, retries, options) for i, e in items]


def run_chunk_lanes(items, retries: int, options: dict) -> list[dict]:
    """:func:`run_chunk` of the default task, with runs sharing a lane key advanced in
    lock-step (:func:`.unit.run_lanes`): the same records. A group in which any run
    raises is run again one run at a time, so each run keeps its own retries and error
    record."""
    exps = [e for _, e in items]
    out: list[dict | None] = [None] * len(items)
    for g in lane_groups(exps, LANE_WIDTH):
        sub = [items[j] for j in g]
        try:
            rows = run_lanes([e for _, e in sub], [i for i, _ in sub], **options)
        except Exception:
            rows = run_chunk(sub, retries, options)
        for j, row in zip(g, rows, strict=True):
            out[j] = row
    return out  # type: ignore[return-value]


def kernel_cache_status(run: bool = False) -> dict:
    """Where this process caches compiled kernels, and the closed-loop kernel's cache
    hits/misses so far (hits and no misses: its machine code came from the cache).
    ``run=True`` first runs one 10 ms experiment here, so that a fresh worker process
    loads (or compiles) the kernels before it answers."""
    import numba

    from .._jit import JIT_ENABLED, cache_dir, specializations
    from ..simulation.loop import closed_loop

    if run:
        from ..trajectories import paper_circle

        run_one(Experiment(trajectory=paper_circle(duration=0.01)))

    loops = [getattr(fn, "stats", None) for fn in specializations(closed_loop)]
    loops = [s for s in loops if s is not None]
    return {
        "pid": os.getpid(),
        "jit": JIT_ENABLED,
        "cache_dir": str(numba.config.CACHE_DIR),
        "source_digest_dir": cache_dir(),
        "closed_loop_cache_hits": sum(sum(s.cache_hits.values()) for s in loops),
        "closed_loop_cache_misses": sum(sum(s.cache_misses.values()) for s in loops),
    }


def _chunks(n: int, workers: int, chunk: int | None) -> list[range]:
    size = chunk or max(1, min(32, math.ceil(n / (4 * workers))))
    return [range(s, min(n, s + size)) for s in range(0, n, size)]


def _check(experiments, executor, backend, workers, retries, chunk):
    exps = list(experiments)
    for e in exps:
        if not isinstance(e, Experiment):
            raise ParameterError("experiments", type(e).__name__, "must be Experiment objects")
    if executor not in EXECUTORS:
        raise ParameterError("executor", executor, f"must be one of {EXECUTORS}")
    if backend not in BACKENDS:
        raise ParameterError("backend", backend, f"must be one of {BACKENDS}")
    workers = (os.cpu_count() or 1) if workers is None else workers
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ParameterError("workers", workers, "must be an integer >= 1")
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise ParameterError("retries", retries, "must be an integer >= 0")
    if chunk is not None and (isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1):
        raise ParameterError("chunk", chunk, "must be an integer >= 1 (or None: automatic)")
    return exps, workers


def map_runs(
    experiments: Sequence[Experiment],
    executor: str = "local",
    address=None,
    *,
    workers: int | None = None,
    backend: str = "threads",
    retries: int = 1,
    chunk: int | None = None,
    progress: Callable[[int], object] | None = None,
    scratch: str | os.PathLike | None = None,
    task: Callable[..., dict] = run_one,
    keep_series: bool = False,
    internal_torque: bool = False,
    after: float = 0.0,
) -> list[dict]:
    """One record per experiment, in input order (see the module docstring).

    ``task(exp, index, keep_series=, internal_torque=, after=)`` is the unit of work
    (default :func:`.unit.run_one`: the run's metrics dict); ``chunk`` runs go into
    one task (default: about four tasks per worker, at most 32 runs each).
    """
    exps, workers = _check(experiments, executor, backend, workers, retries, chunk)
    if address is not None and executor == "local":
        raise ParameterError("address", address, "applies to --executor dask or ray only")
    options = {"keep_series": keep_series, "internal_torque": internal_torque, "after": after}
    out: list[dict | None] = [None] * len(exps)
    if not exps:
        return []
    groups = [[(i, exps[i]) for i in r] for r in _chunks(len(exps), workers, chunk)]

    def store(items, records):
        for (i, _), rec in zip(items, records, strict=True):
            out[i] = rec
        if progress is not None:
            progress(len(items))

    def lost(items, exc):
        msg = f"task lost: {type(exc).__name__}: {exc}"
        return [error_record(e, i, msg, "".join(traceback.format_exception(exc))) for i, e in items]

    run = {"local": _local, "dask": _dask, "ray": _ray}[executor]
    run(groups, store, lost, retries, options, task, workers, backend, address, scratch)
    return out  # type: ignore[return-value]


def _local_chunk(items, retries: int, options: dict, task) -> list[dict]:
    """A local task: the default unit of work in lock-step where runs share a lane key
    (:func:`run_chunk_lanes`), any other ``task`` run by run."""
    if task is run_one:
        return run_chunk_lanes(items, retries, options)
    return run_chunk(items, retries, options, task)


def _local(groups, store, lost, retries, options, task, workers, backend, address, scratch):
    if workers == 1:
        for items in groups:
            store(items, _local_chunk(items, retries, options, task))
        return
    Pool = ThreadPoolExecutor if backend == "threads" else ProcessPoolExecutor
    pool = Pool(max_workers=workers)
    try:
        futures = {
            pool.submit(_local_chunk, items, retries, options, task): items for items in groups
        }
        for f in as_completed(futures):
            items = futures[f]
            try:
                store(items, f.result())
            except Exception as exc:
                store(items, lost(items, exc))
    except BaseException:
        # an interrupt: do not wait for the runs in flight (a compiled run cannot be
        # stopped; the process ends once the caller has discarded its staged results)
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


class _Scratch:
    """A scratch folder: the one given, or a fresh temp folder removed afterwards."""

    def __init__(self, path, prefix):
        self.given = path is not None
        self.path = os.path.abspath(path) if self.given else tempfile.mkdtemp(prefix=prefix)
        os.makedirs(self.path, exist_ok=True)

    def close(self):
        if not self.given:
            shutil.rmtree(self.path, ignore_errors=True)
            # Dask may re-create its lock files while shutting down: remove them at exit
            atexit.register(shutil.rmtree, self.path, True)


def _dask(groups, store, lost, retries, options, task, workers, backend, address, scratch):
    _require("dask", "dask")
    _require("distributed", "dask")
    from distributed import Client, LocalCluster, as_completed

    cluster = client = sc = None
    try:
        if isinstance(address, Client):
            client = address
            own = False
        elif address is not None:
            try:
                client, own = Client(address), True
            except (OSError, ValueError, TypeError) as exc:
                raise ParameterError(
                    "address", address, f"is not a reachable Dask scheduler ({exc})"
                ) from None
        else:
            sc = _Scratch(scratch, "rapm-dask-")
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                local_directory=sc.path,
                dashboard_address=":0",
            )
            client, own = Client(cluster), True
        futures = [
            client.submit(run_chunk, items, retries, options, task, pure=False, retries=retries)
            for items in groups
        ]
        index = {f.key: items for f, items in zip(futures, groups, strict=True)}
        for f in as_completed(futures):
            items = index[f.key]
            try:
                store(items, f.result())
            except Exception as exc:
                store(items, lost(items, exc))
            f.release()
    finally:
        if client is not None and own:
            client.close()
        if cluster is not None:
            cluster.close()
        if sc is not None:
            sc.close()


def _reachable(address: str, timeout: float = 5.0) -> None:
    """Refuse a ``host:port`` (or ``ray://host:port``) nobody listens on: ``ray.init``
    would wait for it indefinitely. ``"auto"`` and other forms go to Ray as they are."""
    import socket

    text = str(address).removeprefix("ray://")
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not host:
        return
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as exc:
        raise ParameterError(
            "address", address, f"is not a reachable Ray cluster ({exc})"
        ) from None


def _ray(groups, store, lost, retries, options, task, workers, backend, address, scratch):
    ray = _require("ray", "ray")
    started = False
    sc = None
    try:
        if not ray.is_initialized():
            if address is not None:
                _reachable(address)
                try:
                    ray.init(address=address, log_to_driver=False)
                except (ConnectionError, OSError, ValueError, RuntimeError) as exc:
                    raise ParameterError(
                        "address", address, f"is not a reachable Ray cluster ({exc})"
                    ) from None
            else:
                if scratch is not None and len(os.path.abspath(scratch)) > 48:
                    # Ray puts Unix sockets (107-byte paths at most) a few levels below it
                    raise ParameterError(
                        "scratch", str(scratch), "must be a path of at most 48 characters for Ray"
                    )
                sc = _Scratch(scratch, "rapm-ray-")
                spill = os.path.join(sc.path, "spill")
                ray.init(
                    num_cpus=workers,
                    include_dashboard=False,
                    log_to_driver=False,
                    _temp_dir=sc.path,
                    object_spilling_directory=spill,
                )
            started = True
        remote = ray.remote(num_cpus=1, max_retries=retries)(run_chunk)
        pending = {remote.remote(items, retries, options, task): items for items in groups}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=len(pending), timeout=0.5)
            for ref in ready:
                items = pending.pop(ref)
                try:
                    store(items, ray.get(ref))
                except Exception as exc:
                    store(items, lost(items, exc))
    finally:
        if started:
            ray.shutdown()
        if sc is not None:
            sc.close()
