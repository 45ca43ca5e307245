"""One step of an encoder controller -- observer, then law -- in one compiled call.

:func:`controller_step` is what :meth:`rapm.control.base.EncoderController.step` runs
for the four shipped laws, and what the compiled closed loop
(:func:`rapm.simulation.fast_loop.run_closed_loop`) runs at every sample: one kernel,
so the Python and the compiled loop share it, and one call from Python, so a step
pays numba's argument unboxing once (for five arrays) instead of once per kernel.

The controller's memory is one float array ``state`` (:func:`state_layout`), updated in
place: the previous encoder reading, rate estimate and position estimate of the
observer, then the coordination law's integral, previous ``eps_e`` and "first step"
flag. The step's signals come back packed in one array (:func:`signal_layout`).
"""

from __future__ import annotations

import numpy as np

from .._jit import kernel
from .apd import apd_torque
from .base import LAW_APD, LAW_COMPUTED_TORQUE, LAW_COORDINATION
from .computed_torque import computed_torque
from .coordination import coordination_torque
from .observer import observe
from .pd import joint_pd_torque


def state_layout(n: int) -> dict[str, slice]:
    """Where each part of the controller ``state`` (length ``2 n + 7``) lives."""
    return {
        "qa_prev": slice(0, n),
        "dqa_prev": slice(n, 2 * n),
        "qe_prev": slice(2 * n, 2 * n + 2),
        "integ": slice(2 * n + 2, 2 * n + 4),
        "eps_e_prev": slice(2 * n + 4, 2 * n + 6),
        "first": slice(2 * n + 6, 2 * n + 7),
    }


def signal_layout(n: int) -> dict[str, slice]:
    """Where each signal lives in the packed signal array (length ``2 n + 10``)."""
    return {
        "qe_hat": slice(0, 2),
        "inconsistency": slice(2, 2 + n),
        "dqa_hat": slice(2 + n, 2 + 2 * n),
        "dqe_hat": slice(2 + 2 * n, 4 + 2 * n),
        "eps_e": slice(4 + 2 * n, 6 + 2 * n),
        "s": slice(6 + 2 * n, 8 + 2 * n),
    }


def reference_table(qe, dqe, ddqe, qa, dqa) -> np.ndarray:
    """The packed reference rows ``[qe_d, dqe_d, ddqe_d, qa_d, dqa_d]`` (N, 6 + 2 n)."""
    return np.ascontiguousarray(np.hstack([qe, dqe, ddqe, qa, dqa]), dtype=float)


@kernel
def controller_step(law, P, me, qa, ref, k, state, gains, iopts, alpha, dt):
    """One controller step at sample ``k`` from the encoder angles ``qa`` (n,).

    ``law`` a ``LAW_*`` id (:mod:`rapm.control.base`); ``P, me`` the nominal model;
    ``ref`` the packed reference table (:func:`reference_table`), row ``k`` used;
    ``state`` (:func:`state_layout`) updated in place; ``gains`` (3, 2, 2): APD /
    computed torque ``Kp, Kv``, coordination ``R, P, Kd``, joint PD ``kp =
    gains[0, 0, 0], kd = gains[1, 0, 0]``; ``iopts`` (4,) ints ``fric_mode, use_pinv,
    rate_mode, fric_place``; ``alpha`` the observer's velocity filter; ``dt`` the
    sample time.

    Returns ``(tau (n,), signals (2 n + 10,), status)``: ``status`` that of
    :func:`~rapm.control.observer.observe`; when it is 1 (the readings do not
    assemble) ``tau`` is NaN and ``state`` is left as it was.
    """
    n = P.shape[0]
    sig = np.full(2 * n + 10, np.nan)
    qe, r, dqa, dqe, st = observe(
        P, qa, state[0:n], state[2 * n : 2 * n + 2], state[n : 2 * n], dt, alpha
    )
    if st == 1:
        return np.full(n, np.nan), sig, st
    row = ref[k]
    qed = row[0:2]
    dqed = row[2:4]
    ddqed = row[4:6]
    qad = row[6 : 6 + n]
    dqad = row[6 + n : 6 + 2 * n]
    fric_mode = iopts[0]
    if law == LAW_APD:
        u = apd_torque(P, me, qe, dqe, dqa, qed, dqed, ddqed, dqad, gains[0], gains[1], fric_mode)
    elif law == LAW_COORDINATION:
        u, integ, _, eps_e, s = coordination_torque(
            P,
            me,
            qe,
            dqe,
            dqa,
            qa,
            qed,
            dqed,
            ddqed,
            qad,
            dqad,
            state[2 * n + 2 : 2 * n + 4],
            state[2 * n + 4 : 2 * n + 6],
            state[2 * n + 6] != 0.0,
            gains[0],
            gains[1],
            gains[2],
            iopts[1] != 0,
            iopts[2],
            iopts[3],
            fric_mode,
            dt,
        )
        for j in range(2):
            state[2 * n + 2 + j] = integ[j]
            state[2 * n + 4 + j] = eps_e[j]
            sig[4 + 2 * n + j] = eps_e[j]
            sig[6 + 2 * n + j] = s[j]
        state[2 * n + 6] = 0.0
    elif law == LAW_COMPUTED_TORQUE:
        u = computed_torque(
            P, me, qe, dqe, dqa, qed, dqed, ddqed, dqad, gains[0], gains[1], fric_mode
        )
    else:
        u = joint_pd_torque(P, qa, dqa, qad, dqad, gains[0, 0, 0], gains[1, 0, 0], fric_mode)
    for i in range(n):
        state[i] = qa[i]
        state[n + i] = dqa[i]
        sig[2 + i] = r[i]
        sig[2 + n + i] = dqa[i]
    for j in range(2):
        state[2 * n + j] = qe[j]
        sig[j] = qe[j]
        sig[2 + 2 * n + j] = dqe[j]
    return u, sig, st
