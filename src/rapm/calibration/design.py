"""Excitation design for calibration: a motion whose poses determine the geometry best.

The information an encoder log carries about the identifiable combinations is the
Gram matrix ``F = Jz^T Jz`` of the identification Jacobian (:mod:`.estimate`) over
its poses. :func:`calibration_quality` scores a path by ``log det F`` per pose
(D-optimality: the volume of the confidence ellipsoid) and the condition number;
:func:`calibration_excitation` draws seeded sum-of-sines shapes about ``home``, scales
each to the largest size inside the workspace margins of
:func:`rapm.trajectories.check_trajectory` (times ``margin``), and keeps the one with
the largest ``log det F``. It is slow (0.2 Hz base frequency): calibration needs
poses, not speed, and a slow motion keeps the plant's internal forces (and a compliant
plant's closure errors) small.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..errors import TrajectoryError
from ..identify.excitation import SumOfSines, _largest_scale, _passes
from . import geometry as geo
from .residuals import block_diagonal, derivatives, inconsistency_jacobian

HARMONICS = (1, 2, 3, 5)
F0 = 0.2  # [Hz]
MARGIN = 0.9
RAMP = 1.0  # [s]
PERIODS = 2


def information(mechanism, qe: np.ndarray) -> tuple[np.ndarray, int]:
    """Singular values of the encoder-only identification Jacobian (metric ``u``,
    unit encoder noise) at the poses ``qe`` (N, 2) of ``mechanism`` itself, and the
    number of them above the rank tolerance."""
    from .estimate import RANK_TOL

    S, d = derivatives(np.asarray(mechanism.P), qe)
    J = inconsistency_jacobian(S, block_diagonal(d)).reshape(-1, d.shape[1] * d.shape[2])
    sv = np.linalg.svd(J / geo.metric(mechanism.params), compute_uv=False)
    return sv, int(np.sum(sv > RANK_TOL * sv[0]))


def calibration_quality(mechanism, traj, samples: int = 400) -> dict:
    """``log_det_per_pose`` (mean of ``2 log sigma_j`` over the identifiable
    combinations, per pose), ``condition_number`` and ``rank`` over one period (or the
    whole path) of ``traj``."""
    T = getattr(traj, "period", traj.duration)
    t0 = getattr(traj, "ramp", 0.0)
    qe = traj.evaluate(t0 + np.linspace(0.0, T, samples, endpoint=False))[0]
    sv, r = information(mechanism, qe)
    s = sv[:r]
    return {
        "log_det_per_pose": float(np.sum(2 * np.log(s)) / r - math.log(samples)),
        "condition_number": float(s[0] / s[-1]),
        "rank": r,
        "smallest_singular_value_per_sqrt_pose": float(s[-1] / math.sqrt(samples)),
    }


def calibration_excitation(
    mechanism,
    candidates: int = 12,
    seed: int = 0,
    sample_time: float = 0.002,
    periods: int = PERIODS,
) -> SumOfSines:
    """The best of ``candidates`` seeded shapes (see the module docstring), run for
    ``periods`` periods after the ramp (the choice does not depend on ``periods``: the
    quality is of one period)."""
    rng = np.random.default_rng(seed)
    c = tuple(float(v) for v in mechanism.home)
    l = float(np.min(mechanism.P[:, 2]))
    K = len(HARMONICS)
    best, best_q = None, -math.inf
    for _ in range(int(candidates)):
        u = rng.uniform(0.3, 1.0, (2, K)) / np.array(HARMONICS)
        ph = rng.uniform(0.0, 2 * math.pi, (2, K))
        shape = SumOfSines(
            center=c,
            harmonics=HARMONICS,
            amplitude_x=tuple(float(a) for a in 0.6 * l * u[0]),
            amplitude_y=tuple(float(a) for a in 0.6 * l * u[1]),
            phase_x=tuple(float(p) for p in ph[0]),
            phase_y=tuple(float(p) for p in ph[1]),
            f0=F0,
            ramp=RAMP,
            duration=RAMP + int(periods) / F0,
        )
        s = MARGIN * _largest_scale(mechanism, shape, sample_time)
        if s <= 0:
            continue
        trial = replace(
            shape,
            amplitude_x=tuple(a * s for a in shape.amplitude_x),
            amplitude_y=tuple(a * s for a in shape.amplitude_y),
        )
        if not _passes(mechanism, trial, sample_time):
            continue
        q = calibration_quality(mechanism, trial)["log_det_per_pose"]
        if q > best_q:
            best, best_q = trial, q
    if best is None:
        raise TrajectoryError(
            f"no calibration excitation of {candidates} candidates fits the workspace of "
            f"'{mechanism.name}' about home"
        )
    return best
