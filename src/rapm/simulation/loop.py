"""The closed loop: a discrete controller on a continuous plant -- one engine.

At ``t_k = k T_s``: read the encoders, compute the torques, hold them for ``T_s``
(zero-order hold) while the plant integrates. The run stops early, marked unstable,
if the plant fails (leaves its workspace, non-finite state), the controller fails
(raises, returns a wrongly shaped or non-finite torque, or its readings do not
assemble), or the true task error exceeds ``max_task_error``.

The loop is written once, in :func:`closed_loop`. Its calls of the plant and the
controller are global names bound per run by :func:`rapm._jit.specialize`:

* when the plant supplies kernels (``plant.kernels()``, e.g.
  :class:`~.rigid.RigidPlant`) and the controller a compiled step
  (``controller.compiled_step()``, every :class:`~rapm.control.law.Law` with a
  ``kernel``), the loop is compiled end to end with them inlined;
* otherwise the *same* function runs interpreted, calling the plant's and the
  controller's Python methods (and any compiled kernels it has) -- MuJoCo, a user's
  Python law, a wrapper the loop does not know.

The drives and sensors the scenarios add -- encoder quantisation
(:class:`~.wrappers.QuantizedEncoders`), computation delay and torque saturation
(:mod:`rapm.control.wrappers`) -- are unwrapped from the objects and applied by the loop
with the same kernels those wrappers use, on both paths.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import describe, inline_kernel, kernel, specialize
from ..control.params import check_sample_time
from ..control.reference import grid_reference
from ..control.wrappers import ControllerWrapper, delay_push, saturate
from ..errors import ParameterError, RapmError
from ..mechanism import Mechanism
from ..trajectories import Trajectory, check_dimension
from .base import PlantFailure
from .result import RunResult
from .wrappers import PlantWrapper, quantize

#: A run whose true task error exceeds this [m] is declared diverged.
DEFAULT_MAX_TASK_ERROR = 0.02

#: Outcome codes of :func:`closed_loop`.
OK, MEASURE_FAILED, CONTROLLER_FAILED, NONFINITE_TORQUE, DIVERGED, ADVANCE_FAILED = range(6)

#: Statuses of the Python adapters (below any plant kernel's own codes).
PY_ERROR = -100


class Drives(NamedTuple):
    """The sensor and drive model the loop applies: encoder ``resolution`` [rad] (0:
    exact), the ``pending`` commands of a ``d``-sample delay (d, n), torque ``limit``
    (n,) [N m] (``inf``: none)."""

    resolution: float
    pending: np.ndarray
    limit: np.ndarray


class Record(NamedTuple):
    """The series the loop fills, one row per sample (NaN where not reached)."""

    qa: np.ndarray  # (N+1, n) encoder readings
    qe: np.ndarray  # (N+1, m) true task position
    dqe: np.ndarray  # (N+1, m)
    tau: np.ndarray  # (N+1, n) applied torques
    sig: np.ndarray  # (N+1, s) the controller's packed signals (compiled laws)
    closure: np.ndarray  # (N+1,) loop-closure residual


@inline_kernel
def copy_row(dst, k, src):
    """``dst[k, :] = src`` element by element. ``dst[k] = src`` would make numba compile
    its formatted shape-mismatch error (string repr and concatenation helpers: ~3.5 s of
    a cold first run, docs/performance.md); the lengths here match by construction."""
    for i in range(src.shape[0]):
        dst[k, i] = src[i]


def loop_sample(plant, ctl, drv, rec, qe_d, max_err, dt, k, qa, u, qe, dqe):
    """Template of sample ``k`` of the closed loop (the bound names ``PLANT_*``,
    ``CTL_STEP``: see the module docstring), shared by :func:`closed_loop` and the
    lock-step engine (:mod:`.lockstep`), so a lane does exactly what a run alone does.

    ``qa``, ``u`` (n,) and ``qe``, ``dqe`` (m,) are scratch. Returns ``(code, info,
    err)``: :data:`OK` when the sample is complete and the plant advanced, otherwise the
    outcome code and the failing status; ``err`` [m] is the task error at the divergence
    test (0 if the sample did not reach it). The sample is kept (``rec_tau[k]`` written)
    iff ``code`` is ``OK``, ``DIVERGED`` or ``ADVANCE_FAILED``.
    """
    rec_qa, rec_qe, rec_dqe, rec_tau, rec_sig, rec_closure = rec
    resolution, pending, limit = drv
    N1 = qe_d.shape[0]
    st = PLANT_MEASURE(plant, qa)  # noqa: F821
    if st != -1:
        return MEASURE_FAILED, st, 0.0
    quantize(qa, resolution)
    PLANT_TRUTH(plant, qe, dqe)  # noqa: F821
    copy_row(rec_qa, k, qa)
    copy_row(rec_qe, k, qe)
    copy_row(rec_dqe, k, dqe)
    rec_closure[k] = PLANT_CLOSURE(plant)  # noqa: F821
    st = CTL_STEP(ctl, k, qa, u, rec_sig[k])  # noqa: F821
    if st != 0:
        return CONTROLLER_FAILED, st, 0.0
    delay_push(pending, u)
    saturate(u, limit)
    for i in range(u.shape[0]):  # not np.all(np.isfinite(u)): that makes an array
        if not math.isfinite(u[i]):  # this sample is not kept
            return NONFINITE_TORQUE, -1, 0.0
    copy_row(rec_tau, k, u)
    # the position error [m] (a platform's orientation is not mixed into it)
    err = math.hypot(qe_d[k, 0] - qe[0], qe_d[k, 1] - qe[1])
    if err > max_err:
        return DIVERGED, -1, err
    if k < N1 - 1:
        st = PLANT_ADVANCE(plant, u, dt)  # noqa: F821
        if st != -1:
            return ADVANCE_FAILED, st, err
    return OK, -1, err


@inline_kernel
def kept(code):
    """Whether a sample that ended with ``code`` (from :func:`loop_sample`) is kept."""
    return code == OK or code >= DIVERGED


def closed_loop(plant, ctl, drv, rec, qe_d, max_err, dt):
    """Template of the closed loop over ``N + 1 = len(qe_d)`` samples: the sample
    ``SAMPLE`` (:func:`loop_sample` specialised) for ``k = 0, 1, ...`` until one fails,
    ``PROGRESS(k)`` after each.

    ``drv`` a :class:`Drives`, ``rec`` a :class:`Record`, ``qe_d`` (N+1, m) the desired
    path (the divergence test), ``max_err`` [m], ``dt`` the sample time [s]. Returns
    ``(last, code, info, err)``: the last complete sample (-1 if none), the outcome
    code, the failing status, and the task error at the divergence test.
    """
    N1 = qe_d.shape[0]
    n = rec.qa.shape[1]
    m = rec.qe.shape[1]
    qa = np.empty(n)
    u = np.empty(n)
    qe = np.empty(m)
    dqe = np.empty(m)
    last = -1
    code = OK
    info = -1
    err = 0.0
    for k in range(N1):
        code, info, e = SAMPLE(plant, ctl, drv, rec, qe_d, max_err, dt, k, qa, u, qe, dqe)  # noqa: F821
        if kept(code):
            last = k
            err = e
        if code != OK:
            break
        PROGRESS(k)  # noqa: F821
    return last, code, info, err


@kernel
def _no_progress(k):
    """The compiled loop reports progress once, after the run."""


# ------------------------------------------------------------ Python adapters
class _PythonPlant:
    """The plant protocol behind the loop's plant calls (its errors kept for the
    message)."""

    def __init__(self, plant):
        self.plant = plant
        self.error: Exception | None = None


def _py_measure(h, qa):
    try:
        qa[:] = h.plant.measure()
    except (PlantFailure, RapmError) as exc:
        h.error = exc
        return PY_ERROR
    return -1


def _py_truth(h, qe, dqe):
    a, b = h.plant.state()
    qe[:] = a
    dqe[:] = b


def _py_closure(h):
    return float(h.plant.closure_residual())


def _py_advance(h, tau, dt):
    try:
        h.plant.advance(tau.copy(), dt)
    except (PlantFailure, RapmError) as exc:
        h.error = exc
        return PY_ERROR
    return -1


class _PythonController:
    """A controller run through its ``step`` (and ``signals``), with its failures kept."""

    def __init__(self, ctl, t, n):
        self.ctl = ctl
        self.t = t
        self.n = n
        self.error = ""
        self.signals: list[dict] = []

    def record(self, k, sig):
        if sig:
            while len(self.signals) < k:
                self.signals.append({})
            self.signals.append({key: np.array(v, dtype=float) for key, v in sig.items()})


def _py_ctl_step(h, k, qa, tau, sig):
    try:
        out = h.ctl.step(k, float(h.t[k]), qa.copy())
        u = np.asarray(out, dtype=float)
    except RapmError as exc:  # a refusal or a safe stop of the controller: its own words
        h.error = str(exc)
        return 2
    except Exception as exc:  # a user's law: the run stops, naming it
        h.error = f"the controller raised {type(exc).__name__}: {exc}"
        return 2
    if u.shape != (h.n,):
        h.error = f"the controller returned a torque of shape {u.shape}, not ({h.n},)"
        return 3
    tau[:] = u
    try:
        h.record(k, h.ctl.signals())
    except Exception as exc:
        h.error = f"the controller's signals() raised {type(exc).__name__}: {exc}"
        return 2
    return 0


# ----------------------------------------------------------------- unwrapping
def unwrap_controller(controller):
    """``(inner, delay samples, limit (n,) | None)``: the known drive wrappers taken off."""
    delay, limit, c = 0, None, controller
    while isinstance(c, ControllerWrapper) and c.drive() is not None:
        d = c.drive()
        delay += int(d.get("delay", 0))
        if "limit" in d:
            lim = np.asarray(d["limit"], dtype=float)
            limit = lim if limit is None else np.minimum(limit, lim)
        c = c.inner
    return c, delay, limit


def unwrap_plant(plant):
    """``(inner, encoder resolution)``: one known sensor wrapper taken off."""
    if isinstance(plant, PlantWrapper) and plant.sensor() is not None:
        return plant.plant, float(plant.sensor().get("resolution", 0.0))
    return plant, 0.0


def _identity(controller, attr):
    c = controller
    while True:
        if hasattr(c, attr):
            return getattr(c, attr)
        c = getattr(c, "inner", None)
        if c is None:
            return None


def check_compatible(plant, controller, model: Mechanism, sample_time: float) -> None:
    """Refuse, naming both values, a controller built for another sample time or another
    number of chains, or a plant of another number of chains."""
    ts = _identity(controller, "sample_time")
    if ts is not None and not math.isclose(float(ts), sample_time, rel_tol=1e-12):
        raise ParameterError(
            "controller.sample_time",
            ts,
            f"the controller was built for T_s = {ts} s but the loop runs at {sample_time} s",
        )
    n = getattr(controller, "n", None)
    if n != model.n:
        raise ParameterError(
            "controller.n", n, f"the controller drives {n} chains, the mechanism has {model.n}"
        )
    if getattr(plant, "n", None) != model.n:
        raise ParameterError(
            "plant.n", getattr(plant, "n", None), f"the mechanism has {model.n} chains"
        )


# ---------------------------------------------------------------- the engine
def compiled_sample(pk, step):
    """:func:`loop_sample` compiled for the plant kernels ``pk`` and the compiled
    controller step ``step`` (inlined into its callers; memoised)."""
    return specialize(
        loop_sample,
        inline=False,
        PLANT_MEASURE=pk.measure,
        PLANT_ADVANCE=pk.advance,
        PLANT_TRUTH=pk.truth,
        PLANT_CLOSURE=pk.closure,
        CTL_STEP=step,
    )


def _compiled(pk, step):
    return specialize(closed_loop, SAMPLE=compiled_sample(pk, step), PROGRESS=_no_progress)


def compiled_loop(plant, controller):
    """The compiled closed loop that :func:`simulate` runs for ``plant`` and
    ``controller`` (a numba dispatcher, e.g. for its cache statistics), or None where
    the loop runs interpreted."""
    inner_ctl, _, _ = unwrap_controller(controller)
    inner_plant, _ = unwrap_plant(plant)
    pk = inner_plant.kernels() if hasattr(inner_plant, "kernels") else None
    step = inner_ctl.compiled_step() if hasattr(inner_ctl, "compiled_step") else None
    if pk is None or step is None:
        return None
    return _compiled(pk, step)


def _loop_description(ctl, plant) -> str:
    """What the compile announcement calls the compiled loop of ``ctl`` on ``plant``."""
    who = getattr(ctl, "name", None) or type(ctl).__name__
    on = getattr(plant, "description", None) or f"the {type(plant).__name__}"
    return f"the closed loop for {who} on {on}"


def _messages(code, info, err, t, last, max_err, pk_messages, plant_h, ctl_h, qa_row):
    if code == OK:
        return True, ""
    at = f" (at t = {t[max(last, 0)]:.4f} s)"
    if code == NONFINITE_TORQUE:
        k = last + 1
        return False, f"non-finite torque at sample {k}, t = {t[k]:.4f} s"
    if code == DIVERGED:
        return False, (
            f"diverged: task error {err * 1e3:.1f} mm > "
            f"{max_err * 1e3:.1f} mm at t = {t[last]:.4f} s"
        )
    if code in (MEASURE_FAILED, ADVANCE_FAILED):
        if info == PY_ERROR:
            return False, f"{plant_h.error}" + at
        if info >= 0:
            return False, f"the plant left the reach of chain {info + 1}" + at
        return False, pk_messages.get(info, f"plant status {info}") + at
    # CONTROLLER_FAILED
    k = last + 1
    if info == 1:
        return False, (
            f"the encoder readings qa = {np.round(qa_row, 6).tolist()} rad do not assemble" + at
        )
    return False, f"{ctl_h.error} at sample {k}, t = {t[k]:.4f} s"


def simulate(
    plant,
    controller,
    trajectory: Trajectory,
    model: Mechanism,
    sample_time: float = 0.002,
    duration: float | None = None,
    max_task_error: float = DEFAULT_MAX_TASK_ERROR,
    progress=None,
    compiled: bool = True,
) -> RunResult:
    """Run ``controller`` on ``plant`` along ``trajectory`` from rest at its start.

    ``model`` is the nominal model (defines ``qa_d = IK(qe_d)`` for the errors).
    ``duration`` defaults to the trajectory's. ``progress``, if given, is called with
    numbers of samples done (e.g. a tqdm ``update``). ``compiled=False`` runs the loop
    interpreted even where it could be compiled (the reference path: the same code).
    """
    g = sample_grid(trajectory, model, sample_time, duration, max_task_error, [(plant, controller)])
    Ts, N, t, qe_d = g.Ts, g.N, g.t, g.qe_d
    n = model.n

    inner_ctl, delay, limit = unwrap_controller(controller)
    inner_plant, resolution = unwrap_plant(plant)
    drives = Drives(
        resolution, np.zeros((delay, n)), np.full(n, np.inf) if limit is None else limit
    )
    m = getattr(model, "task_dim", 2)
    plant.reset(qe_d[0], np.zeros(m))

    pk = inner_plant.kernels() if hasattr(inner_plant, "kernels") else None
    step = inner_ctl.compiled_step() if hasattr(inner_ctl, "compiled_step") else None
    fast = pk is not None and step is not None and compiled
    plant_h = _PythonPlant(inner_plant)
    ctl_h = _PythonController(inner_ctl, t, n)
    rec = Record(
        np.full((N + 1, n), np.nan),
        np.full((N + 1, m), np.nan),
        np.full((N + 1, m), np.nan),
        np.full((N + 1, n), np.nan),
        np.full((N + 1, _packed_size(inner_ctl) if step is not None else 0), np.nan),
        np.full(N + 1, np.nan),
    )
    failure = ""
    try:
        qa0 = np.array(inner_plant.measure(), dtype=float)
        quantize(qa0, resolution)
        try:
            inner_ctl.reset(qa0)
        except (PlantFailure, RapmError):
            raise
        except Exception as exc:  # a user's law: the run stops, naming it (as in step)
            failure = f"the controller's reset() raised {type(exc).__name__}: {exc}"
    except (PlantFailure, RapmError) as exc:
        failure = f"{exc} (at t = {t[0]:.4f} s)"
    if failure:
        last, code = -1, -1
    else:
        if fast:
            # compiled end to end: the plant's and the law's kernels inlined
            loop = describe(_compiled(pk, step), _loop_description(inner_ctl, inner_plant))
            ticks = None
            plant_arg, ctl_arg = pk.data, inner_ctl.kernel_data(N + 1)
        else:
            # interpreted: the plant through its methods, the controller through its
            # step -- or, for a compiled law, its compiled step on the record boxed once
            ticks = (lambda k: progress(1)) if progress is not None else (lambda k: None)
            entry = inner_ctl.python_step(N + 1) if step is not None else None
            sample = specialize(
                loop_sample,
                compile=False,
                PLANT_MEASURE=_py_measure,
                PLANT_ADVANCE=_py_advance,
                PLANT_TRUTH=_py_truth,
                PLANT_CLOSURE=_py_closure,
                CTL_STEP=_py_ctl_step if entry is None else entry[0],
            )
            loop = specialize(closed_loop, compile=False, SAMPLE=sample, PROGRESS=ticks)
            plant_arg, ctl_arg = plant_h, (ctl_h if entry is None else entry[1])
        last, code, info, err = loop(
            plant_arg, ctl_arg, drives, rec, qe_d, float(max_task_error), Ts
        )
        qa_row = rec.qa[last + 1] if last + 1 <= N else rec.qa[last]
        pk_messages = pk.messages if pk is not None else {}
        _, failure = _messages(
            code, info, err, t, last, max_task_error, pk_messages, plant_h, ctl_h, qa_row
        )
        if progress is not None and ticks is None:  # the compiled loop: once, after the run
            done = code in (OK, MEASURE_FAILED, CONTROLLER_FAILED, NONFINITE_TORQUE)
            progress(max(last + 1 if done else last, 0))
    return run_result(g, controller, inner_ctl, step, rec, ctl_h, last, failure)


class Grid(NamedTuple):
    """The sample grid of a run and its desired path: ``t`` (N+1,) [s], ``qe_d``,
    ``dqe_d`` (N+1, m), ``qa_d = IK(qe_d)`` (N+1, n) of the nominal model."""

    Ts: float
    N: int
    t: np.ndarray
    qe_d: np.ndarray
    dqe_d: np.ndarray
    qa_d: np.ndarray
    max_err: float
    P: np.ndarray | None = None  # the nominal model's chain data


def sample_grid(trajectory, model, sample_time, duration, max_task_error, pairs=()) -> Grid:
    """The checked settings of :func:`simulate` and the path on its sample grid;
    ``pairs`` the ``(plant, controller)`` of each run, checked by
    :func:`check_compatible` before the trajectory is evaluated."""
    Ts = check_sample_time(sample_time)
    T = trajectory.duration if duration is None else duration
    if isinstance(T, bool) or not isinstance(T, (int, float)) or not (math.isfinite(T) and T > 0):
        raise ParameterError("duration", duration, "must be a finite number > 0 [s]")
    if not (isinstance(max_task_error, (int, float)) and max_task_error > 0):
        raise ParameterError("max_task_error", max_task_error, "must be a number > 0 [m]")
    check_dimension(model, trajectory)
    for plant, controller in pairs:
        check_compatible(plant, controller, model, Ts)
    N = round(T / Ts)
    t = np.arange(N + 1) * Ts
    # the desired path and the nominal joint references: the rows the controller's
    # reference reads too (computed once per model, trajectory and sample time)
    ref = grid_reference(model, trajectory, Ts, N + 1)
    if 0 <= ref.bad <= N:
        model.inverse_kinematics(ref.qe[ref.bad])  # raises WorkspaceError naming the chain
    qe_d, dqe_d, qa_d = ref.qe[: N + 1], ref.dqe[: N + 1], ref.qa[: N + 1]
    return Grid(
        Ts,
        N,
        t,
        qe_d,
        dqe_d,
        qa_d,
        float(max_task_error),
        model.P if getattr(model, "task", "point") == "point" else None,
    )


def run_result(g: Grid, controller, inner_ctl, step, rec, ctl_h, last, failure) -> RunResult:
    """The :class:`RunResult` of a run on the grid ``g`` whose series are in ``rec``,
    complete up to sample ``last``."""
    n = rec.qa.shape[1]
    t, qa_d, qe_d, dqe_d, Ts = g.t, g.qa_d, g.qe_d, g.dqe_d, g.Ts
    keep = slice(0, last + 1)
    signals, units = _signals(inner_ctl, step, rec, ctl_h, last + 1)
    inc = signals.get("inconsistency", np.full((last + 1, n), np.nan))
    qe_hat = signals.get("qe_hat", np.full((last + 1, rec.qe.shape[1]), np.nan))
    settings_fn = getattr(controller, "settings", None)
    return RunResult(
        controller=getattr(controller, "name", type(controller).__name__),
        t=t[keep],
        qa=rec.qa[keep],
        qa_d=qa_d[keep].copy(),  # copies: the grid is shared
        qe=rec.qe[keep],
        dqe=rec.dqe[keep],
        qe_d=qe_d[keep].copy(),
        dqe_d=dqe_d[keep].copy(),
        tau=rec.tau[keep],
        inconsistency=inc,
        qe_hat=qe_hat,
        closure_residual=rec.closure[keep],
        stable=not failure,
        failure=failure,
        sample_time=Ts,
        settings=settings_fn() if callable(settings_fn) else {},
        signals=signals,
        signal_units=units,
        label=str(_identity(controller, "label") or ""),
        color=str(_identity(controller, "color") or ""),
        model_P=g.P,
    )


def _packed_size(ctl) -> int:
    return max((sl.stop for sl in ctl.signal_names().values()), default=0)


def _signals(inner_ctl, step, rec, ctl_h, count):
    """The controller's signals as named series (count, size), and their units."""
    units_fn = getattr(inner_ctl, "signal_units", None)
    units = units_fn() if callable(units_fn) else {}
    if step is not None:
        lay = inner_ctl.signal_names()
        return {key: rec.sig[:count, sl].copy() for key, sl in lay.items()}, units
    rows = ctl_h.signals[:count]
    keys: dict[str, int] = {}
    for r in rows:
        for key, v in r.items():
            keys.setdefault(key, np.size(v))
    out = {}
    for key, size in keys.items():
        values = [r.get(key) for r in rows]
        if len(values) == count and all(v is not None and np.size(v) == size for v in values):
            out[key] = np.array(values, dtype=float).reshape(count, size)  # the usual case
            continue
        a = np.full((count, size), np.nan)
        for k, v in enumerate(values):
            if v is not None and np.size(v) == size:
                a[k] = np.ravel(v)
        out[key] = a
    return out, units
