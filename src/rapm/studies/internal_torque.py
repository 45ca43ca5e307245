"""The internal torque of a run on any machine, through the mechanism interface.

The run metrics (:func:`rapm.simulation.result.metrics`) carry ``rms_internal_torque_Nm``
for point machines (a compiled kernel on the packed chain table); a platform's is not
wired there. :func:`internal_torque_norms` computes the same figure for any machine from
``model.jacobian``: per sample, ``|N tau|`` [N m] with ``N = I - S (S^T S)^-1 S^T`` the
projector onto the null space of ``S^T`` (n x n; ``S`` (n, m) of the nominal model at
the controller's estimate ``qe_hat``): the part of the torques that moves nothing and
only loads the chains against each other. Pure numerics, no I/O.
"""

from __future__ import annotations

import numpy as np

from ..errors import RapmError


def internal_torque_norms(model, qe, tau) -> np.ndarray:
    """``|N tau_k|`` [N m] per sample (K,), ``qe`` (K, m) the estimates, ``tau`` (K, n)
    the torques; NaN where ``S`` cannot be evaluated (out of reach, singular) or a
    sample is not finite."""
    qe = np.asarray(qe, dtype=float)
    tau = np.asarray(tau, dtype=float)
    out = np.full(len(tau), np.nan)
    eye = np.eye(tau.shape[1]) if tau.ndim == 2 else None
    for k in range(len(tau)):
        if not (np.all(np.isfinite(qe[k])) and np.all(np.isfinite(tau[k]))):
            continue
        try:
            S = model.jacobian(qe[k])
        except RapmError:
            continue
        N = eye - S @ np.linalg.solve(S.T @ S, S.T)
        out[k] = float(np.linalg.norm(N @ tau[k]))
    return out


def rms_internal_torque(model, run, after: float = 0.0) -> float | None:
    """RMS over the samples at ``t >= after`` [s] of :func:`internal_torque_norms` of the
    run's ``qe_hat`` and ``tau``; None if no sample has one."""
    sel = run.t >= after - 1e-12
    v = internal_torque_norms(model, run.qe_hat[sel], run.tau[sel])
    v = v[np.isfinite(v)]
    return float(np.sqrt(np.mean(v * v))) if len(v) else None
