"""Lock-step batches: many closed-loop runs of one law and one plant type advanced
together, sample ``k`` of every lane before sample ``k + 1`` of any, in one compiled call.

The runs (*lanes*) share the nominal model, the trajectory, the sample grid and the
controller's reference table; each has its own true plant (a scenario draw), its own
controller memory (observer, law state) and its own drives (encoder resolution, delay
line, torque limit). What the lanes hold is stored as structures of arrays over the
lanes -- the records ``(B, N+1, .)``, the delay lines ``(B, d, n)``, the limits
``(B, n)``, the outcome codes ``(B,)`` -- and each lane's plant and controller records
(:class:`~.rigid.RigidData`, :class:`~rapm.control.law.LawData`) are held in numba
typed lists.

A lane runs **the same sample kernel** as :func:`.loop.simulate`
(:func:`.loop.loop_sample`, specialised by :func:`.loop.compiled_sample` with the
plant's and the law's kernels inlined): the same operations in the same order on the
same numbers, so every lane's result equals the run done alone bit for bit
(``tests/test_lockstep.py``). A lane that fails (leaves the reach, diverges, non-finite
torque, readings that do not assemble) is frozen with its outcome code and the others
continue; its failure message is the one :func:`.loop.simulate` gives. An
error-controlled integrator (``bs3``, ``dopri5``) keeps each lane's own step sizes
inside a sample: only the sample boundaries are common.

What it saves is per-run Python, not arithmetic: one compiled call for ``B`` runs
instead of ``B``, the path and its inverse kinematics ``qa_d`` computed once, one
allocation of the records. The lanes' arithmetic is not vectorised across lanes
(docs/performance.md, "Lock-step batches", says what was measured).
"""

from __future__ import annotations

import numpy as np

from .._jit import JIT_ENABLED, describe, specialize
from ..errors import RapmError
from ..mechanism import Mechanism
from ..trajectories import Trajectory
from .base import PlantFailure
from .loop import (
    DEFAULT_MAX_TASK_ERROR,
    OK,
    Drives,
    Record,
    _loop_description,
    _messages,
    _packed_size,
    _PythonController,
    _PythonPlant,
    compiled_sample,
    kept,
    run_result,
    sample_grid,
    simulate,
    unwrap_controller,
    unwrap_plant,
)
from .result import RunResult
from .wrappers import quantize

#: Outcome code of a lane that never started (its setup failed; its message is kept).
NOT_STARTED = -1


def lockstep_loop(plants, ctls, res, pending, limit, rec, qe_d, max_err, dt, out):
    """Template of the lock-step loop over ``B = len(plants)`` lanes and ``N + 1 =
    len(qe_d)`` samples (``SAMPLE`` bound: :func:`.loop.compiled_sample`).

    ``plants``, ``ctls``: typed lists of the lanes' plant and controller records;
    ``res`` (B,) encoder resolutions [rad], ``pending`` (B, d, n) delay lines,
    ``limit`` (B, n) torque limits [N m]; ``rec`` a :class:`~.loop.Record` whose fields
    have a leading lane axis (B, N+1, .); ``qe_d`` (N+1, m) the shared desired path,
    ``max_err`` [m], ``dt`` [s]. ``out`` (B, 4) int64 holds, per lane, ``last``,
    ``code``, ``info`` (as :func:`.loop.closed_loop` returns them) and ``started`` (0:
    the lane is skipped, its code kept); the task error at the divergence test goes
    into the returned (B,) array.
    """
    B = len(plants)
    N1 = qe_d.shape[0]
    n = rec.qa.shape[2]
    m = rec.qe.shape[2]
    qa = np.empty((B, n))
    u = np.empty((B, n))
    qe = np.empty((B, m))
    dqe = np.empty((B, m))
    err = np.zeros(B)
    live = 0
    for b in range(B):
        if out[b, 3] == 1:
            out[b, 0] = -1
            out[b, 1] = OK
            out[b, 2] = -1
            live += 1
    for k in range(N1):
        if live == 0:
            break
        for b in range(B):
            if out[b, 3] == 0 or out[b, 1] != OK:
                continue  # frozen: never started, or failed at an earlier sample
            lane_rec = Record(
                rec.qa[b], rec.qe[b], rec.dqe[b], rec.tau[b], rec.sig[b], rec.closure[b]
            )
            drv = Drives(res[b], pending[b], limit[b])
            code, info, e = SAMPLE(  # noqa: F821
                plants[b], ctls[b], drv, lane_rec, qe_d, max_err, dt, k, qa[b], u[b], qe[b], dqe[b]
            )
            if kept(code):
                out[b, 0] = k
                err[b] = e
            if code != OK:
                out[b, 1] = code
                out[b, 2] = info
                live -= 1
    return err


def lane_list(first):
    """Template: a typed list holding ``first`` (specialised per record type, ``TAG``
    bound and unused, so each law's records have their own cache entry)."""
    out = _List()
    out.append(first)
    return out


def lane_push(lanes, item):
    """Template: append ``item`` to the typed list ``lanes`` (``TAG`` as above)."""
    lanes.append(item)


if JIT_ENABLED:
    from numba.typed import List as _List
else:  # pragma: no cover - the interpreted reference path: a plain list
    _List = list


def _typed_list(items, tag):
    first = specialize(lane_list, TAG=tag)
    push = specialize(lane_push, TAG=tag)
    lanes = first(items[0])
    for item in items[1:]:
        push(lanes, item)
    return lanes


def lockstep_key(plant, controller):
    """What lanes of one lock-step call must share, for ``plant`` and ``controller``
    (None if the pair cannot run lock-step: no plant kernels or no compiled law)."""
    inner_ctl, delay, _ = unwrap_controller(controller)
    inner_plant, _ = unwrap_plant(plant)
    if not hasattr(inner_plant, "kernels") or not hasattr(inner_ctl, "compiled_step"):
        return None
    step = inner_ctl.compiled_step()
    if step is None:
        return None
    pk = inner_plant.kernels()
    kinds = (id(step), id(pk.advance), id(pk.measure), id(pk.truth), id(pk.closure), delay)
    # the lanes' records go into typed lists: their numba types must be equal
    ctl_types = _signature(
        (getattr(inner_ctl, "_kparams", None), getattr(inner_ctl, "state", None))
    )
    return (*kinds, _signature(pk.data), ctl_types, _packed_size(inner_ctl))


def _signature(obj):
    """A cheap stand-in for ``numba.typeof(obj)``: equal for records whose numba types
    are equal (arrays by dtype, dimensions and layout; tuples field by field)."""
    if isinstance(obj, np.ndarray):
        return ("a", obj.dtype.str, obj.ndim, obj.flags.c_contiguous)
    if isinstance(obj, tuple):
        return (type(obj), *(_signature(x) for x in obj))
    return type(obj)


def simulate_lockstep(
    plants,
    controllers,
    trajectory: Trajectory,
    model: Mechanism,
    sample_time: float = 0.002,
    duration: float | None = None,
    max_task_error: float = DEFAULT_MAX_TASK_ERROR,
) -> list[RunResult]:
    """Run ``controllers[b]`` on ``plants[b]`` for every lane ``b`` in one lock-step
    call; the results equal ``simulate(plants[b], controllers[b], ...)`` bit for bit (the
    same arguments otherwise). Lanes are grouped by :func:`lockstep_key` (law, plant
    kernels, delay), one lock-step call per group; lanes without kernels (a Python law,
    MuJoCo, an unknown wrapper), and every lane when the kernels are interpreted
    (``RAPM_DISABLE_JIT=1``), run one at a time through :func:`.loop.simulate`. Each
    controller object must be its own (e.g. ``prototype.clone()``): a run leaves it
    where the run ended, as :func:`simulate` does.
    """
    plants, controllers = list(plants), list(controllers)
    if len(plants) != len(controllers):
        raise ValueError(f"{len(plants)} plants for {len(controllers)} controllers")
    B = len(plants)
    if B == 0:
        return []
    g = sample_grid(
        trajectory,
        model,
        sample_time,
        duration,
        max_task_error,
        list(zip(plants, controllers, strict=True)),
    )
    keys = [lockstep_key(p, c) for p, c in zip(plants, controllers, strict=True)]
    out: list[RunResult | None] = [None] * B
    groups: dict = {}
    for b, key in enumerate(keys):
        if JIT_ENABLED and key is not None:
            groups.setdefault(key, []).append(b)
        else:
            out[b] = simulate(
                plants[b], controllers[b], trajectory, model, sample_time, duration, max_task_error
            )
    for lanes in groups.values():
        results = _run_lanes(g, [plants[b] for b in lanes], [controllers[b] for b in lanes])
        for b, r in zip(lanes, results, strict=True):
            out[b] = r
    return out  # type: ignore[return-value]


def _run_lanes(g, plants, controllers) -> list[RunResult]:
    """The lock-step call for lanes that share one key (:func:`lockstep_key`)."""
    B = len(plants)
    N, Ts, t, qe_d = g.N, g.Ts, g.t, g.qe_d
    n = g.qa_d.shape[1]
    m = qe_d.shape[1]
    inner = [unwrap_controller(c) for c in controllers]
    sensors = [unwrap_plant(p) for p in plants]
    delay = inner[0][1]
    res = np.array([r for _, r in sensors], dtype=float)
    pending = np.zeros((B, delay, n))
    limit = np.empty((B, n))
    for b, (_, _, lim) in enumerate(inner):
        limit[b] = np.inf if lim is None else lim
    for p in plants:
        p.reset(qe_d[0], np.zeros(m))
    inner_ctls = [c for c, _, _ in inner]
    pks = [p.kernels() for p, _ in sensors]
    step = inner_ctls[0].compiled_step()
    nsig = _packed_size(inner_ctls[0])
    block = Record(
        np.full((B, N + 1, n), np.nan),
        np.full((B, N + 1, m), np.nan),
        np.full((B, N + 1, m), np.nan),
        np.full((B, N + 1, n), np.nan),
        np.full((B, N + 1, nsig), np.nan),
        np.full((B, N + 1), np.nan),
    )
    status = np.zeros((B, 4), dtype=np.int64)
    failures = [""] * B
    for b in range(B):
        try:
            qa0 = np.array(sensors[b][0].measure(), dtype=float)
            quantize(qa0, res[b])
            inner_ctls[b].reset(qa0)
        except (PlantFailure, RapmError) as exc:
            failures[b] = f"{exc} (at t = {t[0]:.4f} s)"
            status[b] = (-1, NOT_STARTED, -1, 0)
        else:
            status[b, 3] = 1
    err = np.zeros(B)
    if status[:, 3].any():
        started = [b for b in range(B) if status[b, 3]]
        b0 = started[0]
        # every lane needs a record in the lists: a lane that never started holds the
        # first started lane's (it is skipped, never touched)
        plant_data = [pks[b if status[b, 3] else b0].data for b in range(B)]
        ctl_data = [inner_ctls[b if status[b, 3] else b0].kernel_data(N + 1) for b in range(B)]
        loop = describe(
            specialize(lockstep_loop, SAMPLE=compiled_sample(pks[b0], step)),
            "the lock-step " + _loop_description(inner_ctls[b0], sensors[b0][0])[len("the ") :],
        )
        err = loop(
            _typed_list(plant_data, pks[b0].advance),
            _typed_list(ctl_data, type(inner_ctls[b0]).kernel),
            res,
            pending,
            limit,
            block,
            qe_d,
            g.max_err,
            Ts,
            status,
        )
    results = []
    for b in range(B):
        rec = Record(*(a[b] for a in block))
        last = int(status[b, 0])
        ctl_h = _PythonController(inner_ctls[b], t, n)
        if status[b, 3]:
            code, info = int(status[b, 1]), int(status[b, 2])
            qa_row = rec.qa[last + 1] if last + 1 <= N else rec.qa[last]
            _, failures[b] = _messages(
                code,
                info,
                float(err[b]),
                t,
                last,
                g.max_err,
                pks[b].messages,
                _PythonPlant(sensors[b][0]),
                ctl_h,
                qa_row,
            )
        results.append(
            run_result(g, controllers[b], inner_ctls[b], step, rec, ctl_h, last, failures[b])
        )
    return results
