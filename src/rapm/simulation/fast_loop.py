"""The sampled-data closed loop compiled in one kernel (the fast path of :func:`.loop.simulate`).

:func:`run_closed_loop` is the loop of :func:`rapm.simulation.loop.simulate` for the
known pieces -- a :class:`~.rigid.RigidPlant`, optionally behind
:class:`~.wrappers.QuantizedEncoders`, and an encoder controller (APD, coordination,
computed torque, joint PD), optionally behind
:class:`~rapm.control.wrappers.OneSampleDelay` and
:class:`~rapm.control.wrappers.TorqueSaturation` -- written as one loop over samples
that calls **the same kernels** the Python objects call:
:func:`~rapm.control.step.controller_step` (the controller's ``step``: the observer
:func:`~rapm.control.observer.observe`, then the law kernel,
:func:`~rapm.control.apd.apd_torque`,
:func:`~rapm.control.coordination.coordination_torque`,
:func:`~rapm.control.computed_torque.computed_torque` or
:func:`~rapm.control.pd.joint_pd_torque`) and :func:`~.integrators.rk4_advance`.
It adds no physics: the only code here is the glue the Python objects do between
kernels (quantization ``round(qa / res) res``, the one-sample delay, the clip, the
divergence rules), so both paths produce the same numbers (the tests check them
bit for bit).

:func:`simulate_fast` takes the *same objects* as :func:`.loop.simulate` (plant,
controller, trajectory, model), reads every setting from them, and returns the same
:class:`~.result.RunResult`; it raises :class:`Unsupported` for anything it does not
know, so a caller can fall back to the Python loop.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel
from ..control.apd import APD
from ..control.base import (  # noqa: F401  (the law ids, re-exported)
    LAW_APD,
    LAW_COMPUTED_TORQUE,
    LAW_COORDINATION,
    LAW_PD,
    check_sample_time,
)
from ..control.computed_torque import ComputedTorque
from ..control.coordination import Coordination
from ..control.pd import JointPD
from ..control.step import controller_step
from ..control.wrappers import OneSampleDelay, TorqueSaturation
from ..errors import ParameterError
from ..kinematics.chain import inverse_kinematics
from ..kinematics.parallel import forward_kinematics
from ..mechanism import Mechanism
from ..trajectories import Trajectory
from .integrators import rk4_advance
from .result import RunResult
from .rigid import RigidPlant
from .wrappers import QuantizedEncoders

#: Outcome codes of :func:`run_closed_loop`.
OK = 0
NONFINITE_TORQUE = 1
DIVERGED = 2
PLANT_LEFT_REACH = 3  # during advance
PLANT_NONFINITE = 4
MEASURE_LEFT_REACH = 5
OBSERVER_NO_ASSEMBLY = 6
RESET_FK_FAILED = 7


class Unsupported(Exception):
    """The plant or controller is not one the compiled loop knows (use the Python loop)."""


@kernel
def _measure(P, x, resolution):
    """Encoder readings of the rigid plant at state ``x``: ``(qa (n,), bad)``."""
    qa, _, bad = inverse_kinematics(P, x[0:2])
    if resolution > 0.0:
        for i in range(qa.shape[0]):
            qa[i] = np.round(qa[i] / resolution) * resolution
    return qa, bad


@kernel
def run_closed_loop(
    Pn,
    men,
    Pt,
    met,
    ref,
    qe_d,
    law,
    gains,
    iopts,
    alpha,
    resolution,
    delay,
    saturate,
    limit,
    Ts,
    substeps,
    use_friction,
    smoothing,
    max_err,
):
    """The whole closed loop over ``N + 1 = len(qe_d)`` samples.

    ``Pn, men`` the controller's (nominal) model, ``Pt, met`` the true plant; ``ref``
    the controller's packed reference table rows 0..N
    (:attr:`~rapm.control.base.Reference.table`); ``qe_d`` (N+1, 2) the desired path
    as :func:`.loop.simulate` evaluates it (the divergence test). ``law, gains, iopts,
    alpha`` as :func:`~rapm.control.step.controller_step` takes them; ``resolution``
    the encoder step (0: exact), ``delay`` 0/1, ``saturate`` with ``limit`` (n,), then
    the plant's ``Ts, substeps, use_friction, smoothing`` and ``max_err`` [m].

    Returns ``(qa, qa_d, qe, dqe, tau, inc, qe_hat, last, code, info, err)``: the
    series (rows 0..last valid), ``last`` the last complete sample (-1 if none),
    ``code`` an outcome code (``OK``, ``DIVERGED``...), ``info`` the chain index of a
    reach failure, ``err`` the task error at the divergence test.
    """
    N1 = qe_d.shape[0]
    N = N1 - 1
    n = Pn.shape[0]
    qa_s = np.full((N1, n), np.nan)
    qad_s = np.full((N1, n), np.nan)
    qe_s = np.full((N1, 2), np.nan)
    dqe_s = np.full((N1, 2), np.nan)
    tau_s = np.full((N1, n), np.nan)
    inc_s = np.full((N1, n), np.nan)
    qeh_s = np.full((N1, 2), np.nan)
    for k in range(N1):
        qad, _, _ = inverse_kinematics(Pn, qe_d[k])
        qad_s[k] = qad

    x = np.zeros(4)
    x[0] = qe_d[0, 0]
    x[1] = qe_d[0, 1]
    last = -1
    err = 0.0
    # controller.reset(plant.measure())
    qa, bad = _measure(Pt, x, resolution)
    if bad >= 0:
        return qa_s, qad_s, qe_s, dqe_s, tau_s, inc_s, qeh_s, last, MEASURE_LEFT_REACH, bad, err
    qe0, _, _, st = forward_kinematics(Pn, qa, np.zeros(2), False, 1e-14, 50)
    if st == 1:
        return qa_s, qad_s, qe_s, dqe_s, tau_s, inc_s, qeh_s, last, RESET_FK_FAILED, -1, err
    state = np.zeros(2 * n + 7)  # the layout of rapm.control.step.state_layout
    state[0:n] = qa
    state[2 * n : 2 * n + 2] = qe0
    state[2 * n + 6] = 1.0
    pending = np.zeros(n)
    code = OK
    info = -1
    for k in range(N1):
        if k > 0:
            qa, bad = _measure(Pt, x, resolution)
            if bad >= 0:
                code, info = MEASURE_LEFT_REACH, bad
                break
        qa_s[k] = qa
        qe_s[k, 0] = x[0]
        qe_s[k, 1] = x[1]
        dqe_s[k, 0] = x[2]
        dqe_s[k, 1] = x[3]
        # the encoder controller: observer, then the law (one kernel, as ctl.step)
        u, sig, st = controller_step(law, Pn, men, qa, ref, k, state, gains, iopts, alpha, Ts)
        if st == 1:
            code = OBSERVER_NO_ASSEMBLY
            break
        for i in range(n):
            inc_s[k, i] = sig[2 + i]
        qeh_s[k, 0] = sig[0]
        qeh_s[k, 1] = sig[1]
        # the drives: one-sample delay, then saturation
        if delay:
            out = pending
            pending = u
            u = out
        if saturate:
            u = u.copy()
            for i in range(n):
                if u[i] > limit[i]:
                    u[i] = limit[i]
                elif u[i] < -limit[i]:
                    u[i] = -limit[i]
        finite = True
        for i in range(n):
            finite = finite and np.isfinite(u[i])
        if not finite:  # as the Python loop: this sample is not kept
            code = NONFINITE_TORQUE
            break
        tau_s[k] = u
        last = k
        err = math.hypot(qe_d[k, 0] - x[0], qe_d[k, 1] - x[1])
        if err > max_err:
            code = DIVERGED
            break
        if k < N:
            xn, st = rk4_advance(Pt, met, x, u, Ts, substeps, use_friction, smoothing)
            if st >= 0:
                code, info = PLANT_LEFT_REACH, st
                break
            finite = True
            for j in range(4):
                finite = finite and np.isfinite(xn[j])
            if not finite:
                code = PLANT_NONFINITE
                break
            x = xn
    return qa_s, qad_s, qe_s, dqe_s, tau_s, inc_s, qeh_s, last, code, info, err


def unwrap(plant, controller):
    """The compiled loop's inputs read from the objects :func:`.loop.simulate` would run.

    Returns ``(rigid_plant, resolution, encoder_controller, delay, limit | None)``;
    raises :class:`Unsupported` for any other composition.
    """
    resolution = 0.0
    if type(plant) is QuantizedEncoders:
        resolution = plant.resolution
        plant = plant.plant
    if type(plant) is not RigidPlant:
        raise Unsupported(f"plant {type(plant).__name__}")
    if plant.integrator != "rk4":  # issue 12: the compiled loop runs rk4_advance only
        raise Unsupported(f"integrator {plant.integrator}")
    limit = None
    delay = 0
    ctl = controller
    if type(ctl) is TorqueSaturation:
        limit = np.asarray(ctl.limit, dtype=float)
        ctl = ctl.inner
    if type(ctl) is OneSampleDelay:
        delay = 1
        ctl = ctl.inner
    if type(ctl) not in (APD, Coordination, ComputedTorque, JointPD):
        raise Unsupported(f"controller {type(ctl).__name__}")
    return plant, resolution, ctl, delay, limit


def _reference_table(ref, N1):
    """Rows 0..N1-1 of a :class:`~rapm.control.base.Reference` packed (on demand past
    its end)."""
    table = ref.table
    if N1 > len(table):
        table = np.vstack([table] + [ref.table_row(k)[0] for k in range(len(table), N1)])
    return table


def _failure(code, info, err, t, last, qa_s, max_err):
    if code == OK:
        return True, ""
    if code == NONFINITE_TORQUE:
        return False, f"non-finite torque at t = {t[last + 1]:.4f} s"
    if code == DIVERGED:
        return False, (
            f"diverged: task error {err * 1e3:.1f} mm > "
            f"{max_err * 1e3:.1f} mm at t = {t[last]:.4f} s"
        )
    at = f" (at t = {t[max(last, 0)]:.4f} s)"
    if code in (PLANT_LEFT_REACH, MEASURE_LEFT_REACH):
        return False, f"the plant left the reach of chain {info + 1}" + at
    if code == PLANT_NONFINITE:
        return False, "the plant state became non-finite" + at
    if code == OBSERVER_NO_ASSEMBLY:
        qa = qa_s[last + 1]
        return False, (
            f"the encoder readings qa = {np.round(qa, 6).tolist()} rad do not assemble" + at
        )
    # RESET_FK_FAILED: the encoder readings at t = 0 (not kept in the series)
    return False, (
        "forward kinematics failed: the active angles at t = 0 do not assemble "
        "(an iterate left a chain's reach)" + at
    )


def simulate_fast(
    plant,
    controller,
    trajectory: Trajectory,
    model: Mechanism,
    sample_time: float = 0.002,
    duration: float | None = None,
    max_task_error: float = 0.02,
    progress=None,
) -> RunResult:
    """:func:`.loop.simulate` in one compiled kernel; same arguments, same result.

    Raises :class:`Unsupported` if ``plant`` or ``controller`` is not a composition
    the kernel knows (see :func:`unwrap`).
    """
    rigid, resolution, ctl, delay, limit = unwrap(plant, controller)
    if ctl.model is not model and not np.array_equal(ctl.model.P, model.P):
        raise Unsupported("the controller's model differs from the loop's model")
    Ts = check_sample_time(sample_time)
    T = trajectory.duration if duration is None else float(duration)
    if not (math.isfinite(T) and T > 0):
        raise ParameterError("duration", duration, "must be a finite number > 0 [s]")
    if ctl.sample_time != Ts:
        raise Unsupported("the controller's sample time differs from the loop's")
    N = round(T / Ts)
    t = np.arange(N + 1) * Ts
    qe_d, dqe_d, _ = trajectory.evaluate(t)
    qe_d = np.ascontiguousarray(qe_d)
    dqe_d = np.ascontiguousarray(dqe_d)
    # what simulate() does before the loop: qa_d = IK(qe_d) (raises if unreachable),
    # plant.reset(qe_d[0], 0) (raises if unreachable)
    rigid.reset(qe_d[0], np.zeros(2))
    ref = _reference_table(ctl.ref, N + 1)
    law = ctl._compiled_law()
    if law is None:
        raise Unsupported(f"controller {type(ctl).__name__} overrides its law")
    gains, iopts = ctl.kernel_inputs()
    n = model.n
    lim = np.full(n, np.inf) if limit is None else limit
    out = run_closed_loop(
        model.P,
        model.me,
        rigid.mechanism.P,
        rigid.mechanism.me,
        ref,
        qe_d,
        law,
        gains,
        iopts,
        ctl.observer.alpha,
        resolution,
        delay,
        limit is not None,
        lim,
        Ts,
        rigid.substeps,
        rigid.friction,
        rigid.smoothing,
        float(max_task_error),
    )
    qa_s, qad_s, qe_s, dqe_s, tau_s, inc_s, qeh_s, last, code, info, err = out
    bad_rows = np.isnan(qad_s).any(axis=1)
    if bad_rows.any():  # simulate() computes qa_d = IK(qe_d) first and raises
        model.inverse_kinematics(qe_d[int(np.argmax(bad_rows))])
    stable, failure = _failure(code, info, err, t, last, qa_s, max_task_error)
    if last >= 0:  # leave the plant where the Python loop would
        rigid._x = np.concatenate([qe_s[last], dqe_s[last]])
    if progress is not None:
        done = {
            OK: last + 1,
            MEASURE_LEFT_REACH: last + 1,
            OBSERVER_NO_ASSEMBLY: last + 1,
            NONFINITE_TORQUE: last + 1,
        }
        progress(max(done.get(code, last), 0))
    keep = slice(0, last + 1)
    return RunResult(
        controller=getattr(controller, "name", type(controller).__name__),
        t=t[keep],
        qa=qa_s[keep],
        qa_d=qad_s[keep],
        qe=qe_s[keep],
        dqe=dqe_s[keep],
        qe_d=qe_d[keep],
        dqe_d=dqe_d[keep],
        tau=tau_s[keep],
        inconsistency=inc_s[keep],
        qe_hat=qeh_s[keep],
        closure_residual=np.zeros(last + 1),
        stable=stable,
        failure=failure,
        sample_time=Ts,
        settings=getattr(controller, "settings", dict)(),
    )
