"""Excitation trajectories for identification, and synthetic logs from the true model.

:class:`SumOfSines` is a periodic task-space path inside the workspace,

    qe(t) = c + w(t) sum_k [a_xk sin(2 pi k f0 t + p_xk), a_yk sin(2 pi k f0 t + p_yk)],

faded in by the quintic ``w(t) = 10 s^3 - 15 s^4 + 6 s^5``, ``s = min(t / T_ramp, 1)``,
so that it starts at rest at ``c`` with zero acceleration. Several harmonics of
different phase in x and y make the path cross itself in many directions, so the
configuration (hence ``S``) varies and, the motion being periodic about ``c``, every
joint velocity takes both signs every period (:func:`check_excitation` verifies it,
with the workspace margins, on a fine grid).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import kernel
from ..dynamics.distribution import distribute_min_norm
from ..dynamics.friction import friction as _friction
from ..dynamics.task import task_model
from ..errors import TrajectoryError
from ..trajectories import Trajectory
from .regressor import regressor_rows


@dataclass(frozen=True)
class SumOfSines(Trajectory):
    """A task-space sum of sines about ``center`` (see the module docstring).

    ``harmonics`` (K,) integers; ``amplitude_x/_y`` (K,) [m]; ``phase_x/_y`` (K,) [rad];
    ``f0`` base frequency [Hz] (period ``1/f0``); ``ramp`` fade-in time [s];
    ``duration`` [s] (default: the ramp and 8 periods). A
    :class:`rapm.trajectories.Trajectory`, so every controller can track it.
    """

    kind = "sum_of_sines"

    center: tuple[float, float]
    harmonics: tuple[int, ...] = (1, 2, 3)
    amplitude_x: tuple[float, ...] = (0.030, 0.012, 0.008)
    amplitude_y: tuple[float, ...] = (0.030, 0.010, 0.010)
    phase_x: tuple[float, ...] = (0.0, 1.1, 2.3)
    phase_y: tuple[float, ...] = (1.5708, 0.4, 4.0)
    f0: float = 0.4
    ramp: float = 1.0
    duration: float = 21.0

    @property
    def period(self) -> float:
        return 1.0 / self.f0

    def _evaluate(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(qe, dqe, ddqe)`` (N, 2) at the times ``t`` (N,) [s]."""
        f = np.zeros((t.size, 2))
        df = np.zeros_like(f)
        ddf = np.zeros_like(f)
        for k, ax, ay, px, py in zip(
            self.harmonics,
            self.amplitude_x,
            self.amplitude_y,
            self.phase_x,
            self.phase_y,
            strict=True,
        ):
            w = 2.0 * math.pi * k * self.f0
            for j, (a, p) in enumerate(((ax, px), (ay, py))):
                arg = w * t + p
                f[:, j] += a * np.sin(arg)
                df[:, j] += a * w * np.cos(arg)
                ddf[:, j] -= a * w * w * np.sin(arg)
        if self.ramp > 0:
            s = np.clip(t / self.ramp, 0.0, 1.0)
            g = 10 * s**3 - 15 * s**4 + 6 * s**5
            dg = np.where(t < self.ramp, (30 * s**2 - 60 * s**3 + 30 * s**4) / self.ramp, 0.0)
            ddg = np.where(t < self.ramp, (60 * s - 180 * s**2 + 120 * s**3) / self.ramp**2, 0.0)
            g, dg, ddg = g[:, None], dg[:, None], ddg[:, None]
            q = g * f
            dq = dg * f + g * df
            ddq = ddg * f + 2 * dg * df + g * ddf
        else:
            q, dq, ddq = f, df, ddf
        c = np.asarray(self.center, dtype=float)
        return c + q, dq, ddq


def default_excitation(mechanism, scale: float | None = None) -> SumOfSines:
    """The documented default excitation about ``mechanism.home``.

    Harmonics 1, 2, 3 of ``f0 = 0.4`` Hz (period 2.5 s), a 1 s fade-in, 8 periods
    (21 s). Amplitudes scale with the shortest active link (``0.123 l1`` for the
    first harmonic, 0.03 m on the paper's machine, peak |dqa| about 0.6-0.8 rad/s);
    they are halved until the path passes :func:`check_excitation`.
    """
    l = float(np.min(mechanism.P[:, 2]))
    s = (l / 0.244) if scale is None else float(scale)
    base = SumOfSines(center=tuple(float(v) for v in mechanism.home))
    trial = base
    for _ in range(4):
        trial = SumOfSines(
            center=base.center,
            amplitude_x=tuple(a * s for a in base.amplitude_x),
            amplitude_y=tuple(a * s for a in base.amplitude_y),
        )
        try:
            check_excitation(mechanism, trial)
            return trial
        except TrajectoryError:
            s *= 0.5
    check_excitation(mechanism, trial)
    return trial


def check_excitation(
    mechanism, traj: SumOfSines, min_transmission: float = 0.2, max_condition: float = 20.0
) -> None:
    """Raise :class:`TrajectoryError` if ``traj`` leaves the workspace (with margins) or
    some joint's velocity does not take both signs over one period after the ramp."""
    t = traj.ramp + np.linspace(0.0, traj.period, 801)
    qe, dqe, _ = traj.evaluate(t)
    for k in range(t.size):
        if not mechanism.in_workspace(qe[k], min_transmission, max_condition):
            raise TrajectoryError(
                f"excitation leaves the workspace margins at t = {t[k]:.3f} s, "
                f"qe = {qe[k].round(4).tolist()} m",
                time=float(t[k]),
            )
    dqa = np.array([mechanism.active_velocity(qe[k], dqe[k]) for k in range(t.size)])
    for i in range(mechanism.n):
        if dqa[:, i].max() <= 0 or dqa[:, i].min() >= 0:
            raise TrajectoryError(f"excitation moves joint {i + 1} in one direction only", chain=i)


@kernel
def _inverse_dynamics_along(P, me, qe, dqe, ddqe, use_friction):
    N = qe.shape[0]
    n = P.shape[0]
    qa = np.empty((N, n))
    tau = np.empty((N, n))
    bad = -1
    for k in range(N):
        Me, Ce, S, _, a, _, dqa, b, sing = task_model(P, me, qe[k], dqe[k])
        if b >= 0 or sing >= 0:
            bad = k
            break
        te = Me @ ddqe[k] + Ce @ dqe[k]
        tk = distribute_min_norm(S, te)
        if use_friction:
            tk = tk + _friction(P, dqa, 0.0)
        qa[k] = a
        tau[k] = tk
    return qa, tau, bad


def synthetic_log(
    mechanism,
    traj: SumOfSines,
    duration: float | None = None,
    dt: float = 0.002,
    *,
    encoder_bits: int | None = None,
    torque_noise: float = 0.0,
    internal_torque: float = 0.0,
    seed: int | None = None,
):
    """A log ``(t, qa, tau)`` of ``mechanism`` following ``traj`` exactly.

    ``tau`` is the exact inverse dynamics (eq. 1, minimum-norm distribution) plus the
    true Coulomb + viscous friction, plus a random internal (null-space) torque of
    size ``internal_torque`` [N m] that the motion cannot reveal; ``torque_noise``
    [N m] adds independent Gaussian noise to each torque and ``encoder_bits`` rounds
    the angles to ``2 pi / 2^bits`` (with a random offset of the grid). Seeded.
    Also returns the exact ``(qe, dqe, ddqe)``.
    """
    rng = np.random.default_rng(seed)
    duration = traj.duration if duration is None else float(duration)
    t = np.arange(round(duration / dt) + 1) * dt
    qe, dqe, ddqe = traj.evaluate(t)
    qa, tau, bad = _inverse_dynamics_along(
        mechanism.P,
        mechanism.me,
        np.ascontiguousarray(qe),
        np.ascontiguousarray(dqe),
        np.ascontiguousarray(ddqe),
        True,
    )
    if bad >= 0:
        raise TrajectoryError(f"trajectory leaves the workspace at t = {t[bad]:.4g} s")
    if internal_torque > 0:
        n = mechanism.n
        z = internal_torque * np.sin(2 * np.pi * 0.37 * t)[:, None] * rng.normal(size=(1, n))
        tau = tau + _null_project(mechanism, qe, z)
    if encoder_bits is not None:
        qstep = 2 * np.pi / 2.0**encoder_bits
        off = rng.uniform(0, qstep, size=(1, mechanism.n))
        qa = np.round((qa - off) / qstep) * qstep + off
    if torque_noise > 0:
        tau = tau + rng.normal(scale=torque_noise, size=tau.shape)
    return t, qa, tau, (qe, dqe, ddqe)


def _null_project(mechanism, qe, z):
    """``(I - S (S^T S)^{-1} S^T) z`` per sample: torques with ``S^T tau = 0``."""
    zero = np.zeros_like(qe)
    S = regressor_rows(mechanism.P, mechanism.me, qe, zero, zero, z)[3]
    StS = np.einsum("kia,kib->kab", S, S)
    Stz = np.einsum("kia,ki->ka", S, z)
    return z - np.einsum("kia,ka->ki", S, np.linalg.solve(StS, Stz[..., None])[..., 0])
