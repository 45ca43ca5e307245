"""The sampled-data closed loop: a discrete controller on a continuous plant.

At ``t_k = k T_s``: read the encoders, compute the torques, hold them for ``T_s``
(zero-order hold) while the plant integrates. The run stops early, marked unstable,
if the plant fails (leaves its workspace, non-finite state), the torques are not
finite, or the true task error exceeds ``max_task_error``.
"""

from __future__ import annotations

import math

import numpy as np

from ..control.base import check_sample_time
from ..errors import ParameterError, RapmError
from ..mechanism import Mechanism
from ..trajectories import Trajectory
from .base import PlantFailure
from .result import RunResult

#: A run whose true task error exceeds this [m] is declared diverged.
DEFAULT_MAX_TASK_ERROR = 0.02


def simulate(
    plant,
    controller,
    trajectory: Trajectory,
    model: Mechanism,
    sample_time: float = 0.002,
    duration: float | None = None,
    max_task_error: float = DEFAULT_MAX_TASK_ERROR,
    progress=None,
) -> RunResult:
    """Run ``controller`` on ``plant`` along ``trajectory`` from rest at its start.

    ``model`` is the nominal model (defines ``qa_d = IK(qe_d)``). ``duration``
    defaults to the trajectory's. ``progress``, if given, is called with the number of
    samples done (e.g. a tqdm ``update``).
    """
    Ts = check_sample_time(sample_time)
    T = trajectory.duration if duration is None else float(duration)
    if not (math.isfinite(T) and T > 0):
        raise ParameterError("duration", duration, "must be a finite number > 0 [s]")
    N = round(T / Ts)
    n = model.n
    t = np.arange(N + 1) * Ts
    qe_d, dqe_d, _ = trajectory.evaluate(t)
    qa_d = np.array([model.inverse_kinematics(p) for p in qe_d])
    qa = np.full((N + 1, n), np.nan)
    qe = np.full((N + 1, 2), np.nan)
    dqe = np.full((N + 1, 2), np.nan)
    tau = np.full((N + 1, n), np.nan)
    inc = np.full((N + 1, n), np.nan)
    qe_hat = np.full((N + 1, 2), np.nan)
    closure = np.full(N + 1, np.nan)

    plant.reset(qe_d[0], np.zeros(2))
    stable = True
    failure = ""
    last = -1
    try:
        controller.reset(plant.measure())
        for k in range(N + 1):
            qa[k] = plant.measure()
            qe[k], dqe[k] = plant.state()
            closure[k] = plant.closure_residual()
            u = np.asarray(controller.step(k, t[k], qa[k]), dtype=float)
            sig = controller.signals()
            if "inconsistency" in sig:
                inc[k] = sig["inconsistency"]
                qe_hat[k] = sig["qe_hat"]
            if not np.all(np.isfinite(u)):
                stable, failure = False, f"non-finite torque at t = {t[k]:.4f} s"
                break
            tau[k] = u
            last = k
            err = float(np.hypot(*(qe_d[k] - qe[k])))
            if err > max_task_error:
                stable = False
                failure = (
                    f"diverged: task error {err * 1e3:.1f} mm > "
                    f"{max_task_error * 1e3:.1f} mm at t = {t[k]:.4f} s"
                )
                break
            if k < N:
                plant.advance(u, Ts)
            if progress is not None:
                progress(1)
    except (PlantFailure, RapmError) as exc:
        stable = False
        failure = f"{exc} (at t = {t[max(last, 0)]:.4f} s)"
    keep = slice(0, last + 1)
    return RunResult(
        controller=getattr(controller, "name", type(controller).__name__),
        t=t[keep],
        qa=qa[keep],
        qa_d=qa_d[keep],
        qe=qe[keep],
        dqe=dqe[keep],
        qe_d=qe_d[keep],
        dqe_d=dqe_d[keep],
        tau=tau[keep],
        inconsistency=inc[keep],
        qe_hat=qe_hat[keep],
        closure_residual=closure[keep],
        stable=stable,
        failure=failure,
        sample_time=Ts,
        settings=getattr(controller, "settings", dict)(),
    )
