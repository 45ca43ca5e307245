"""A platform pose excitation and its exact synthetic log (the m = 3 counterpart of
:mod:`.excitation`): :class:`PoseSumOfSines` in x, y and phi, checked against the
workspace margins and for every actuated coordinate moving both ways, and the log of a
platform machine following it exactly (docs/identification.md, section 10)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..errors import TrajectoryError
from ..trajectories import Trajectory


@dataclass(frozen=True)
class PoseSumOfSines(Trajectory):
    """A platform pose path ``qe(t) = c + w(t) sum_k [a_xk sin(2 pi k f0 t + p_xk),
    a_yk sin(...), a_phik sin(...)]`` about the pose ``center`` [m, m, rad], faded in
    by the quintic ``w(t)`` of :class:`rapm.identify.excitation.SumOfSines` (it starts
    at rest). Amplitudes [m, m, rad], phases [rad], ``f0`` [Hz], ``ramp`` and
    ``duration`` [s]."""

    kind = "pose_sum_of_sines"

    center: tuple[float, float, float]
    harmonics: tuple[int, ...] = (1, 2, 3)
    amplitude_x: tuple[float, ...] = (0.030, 0.012, 0.008)
    amplitude_y: tuple[float, ...] = (0.030, 0.010, 0.010)
    amplitude_phi: tuple[float, ...] = (0.15, 0.06, 0.04)
    phase_x: tuple[float, ...] = (0.0, 1.1, 2.3)
    phase_y: tuple[float, ...] = (1.5708, 0.4, 4.0)
    phase_phi: tuple[float, ...] = (0.7, 2.9, 5.1)
    f0: float = 0.4
    ramp: float = 1.0
    duration: float = 11.0

    @property
    def period(self) -> float:
        return 1.0 / self.f0

    def _evaluate(self, t):
        f = np.zeros((t.size, 3))
        df = np.zeros_like(f)
        ddf = np.zeros_like(f)
        for j, (amps, phases) in enumerate(
            (
                (self.amplitude_x, self.phase_x),
                (self.amplitude_y, self.phase_y),
                (self.amplitude_phi, self.phase_phi),
            )
        ):
            for k, a, p in zip(self.harmonics, amps, phases, strict=True):
                w = 2.0 * math.pi * k * self.f0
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
            q, dq, ddq = g * f, dg * f + g * df, ddg * f + 2 * dg * df + g * ddf
        else:
            q, dq, ddq = f, df, ddf
        return np.asarray(self.center, dtype=float) + q, dq, ddq


def check_pose_excitation(
    mechanism, traj: PoseSumOfSines, min_transmission: float = 0.2, max_condition: float = 20.0
) -> None:
    """:class:`TrajectoryError` if ``traj`` leaves the workspace margins (scale-aware
    condition number) or some actuated coordinate's rate keeps one sign over a period."""
    t = traj.ramp + np.linspace(0.0, traj.period, 401)
    qe, dqe, _ = traj.evaluate(t)
    dqa = np.empty((t.size, mechanism.n))
    for k in range(t.size):
        if not mechanism.in_workspace(qe[k], min_transmission, max_condition):
            raise TrajectoryError(
                f"excitation leaves the workspace margins at t = {t[k]:.3f} s, "
                f"qe = {qe[k].round(4).tolist()} (m, m, rad)",
                time=float(t[k]),
            )
        dqa[k] = mechanism.active_velocity(qe[k], dqe[k])
    for i in range(mechanism.n):
        if dqa[:, i].max() <= 0 or dqa[:, i].min() >= 0:
            raise TrajectoryError(f"excitation moves joint {i + 1} in one direction only", chain=i)


def pose_excitation(mechanism, scale: float | None = None) -> PoseSumOfSines:
    """The documented platform excitation about ``mechanism.home``: harmonics 1, 2, 3 of
    0.4 Hz in x, y and phi, a 1 s fade-in, 4 periods (11 s). Position amplitudes scale
    with the characteristic length ``L`` (first harmonic ``0.5 L``), the angle's are
    0.3 rad for the first harmonic; all are halved until the path passes
    :func:`check_pose_excitation`."""
    L = mechanism.characteristic_length()
    s = 1.0 if scale is None else float(scale)
    base = PoseSumOfSines(center=tuple(float(v) for v in mechanism.home))
    ux = 0.5 * L / base.amplitude_x[0]
    uphi = 0.3 / base.amplitude_phi[0]
    trial = base
    for _ in range(6):
        trial = replace(
            base,
            amplitude_x=tuple(a * s * ux for a in base.amplitude_x),
            amplitude_y=tuple(a * s * ux for a in base.amplitude_y),
            amplitude_phi=tuple(a * s * uphi for a in base.amplitude_phi),
        )
        try:
            check_pose_excitation(mechanism, trial)
            return trial
        except TrajectoryError:
            s *= 0.5
    check_pose_excitation(mechanism, trial)
    return trial


def pose_synthetic_log(
    mechanism,
    traj: Trajectory,
    duration: float | None = None,
    dt: float = 0.002,
    *,
    torque_noise: float = 0.0,
    internal_torque: float = 0.0,
    seed: int | None = None,
):
    """A log ``(t, qa, tau)`` of the platform machine ``mechanism`` following ``traj``
    exactly: ``tau`` the model's inverse dynamics (minimum-norm distribution, the
    file's friction) plus a random internal (null-space) effort of size
    ``internal_torque`` [N m or N] and independent Gaussian noise ``torque_noise``.
    Seeded. Also returns the exact ``(qe, dqe, ddqe)``."""
    rng = np.random.default_rng(seed)
    duration = traj.duration if duration is None else float(duration)
    t = np.arange(round(duration / dt) + 1) * dt
    qe, dqe, ddqe = traj.evaluate(t)
    n = mechanism.n
    qa = np.empty((t.size, n))
    tau = np.empty((t.size, n))
    z = internal_torque * np.sin(2 * np.pi * 0.37 * t)[:, None] * rng.normal(size=(1, n))
    for k in range(t.size):
        qa[k] = mechanism.inverse_kinematics(qe[k])
        pre = z[k] if internal_torque > 0 else None
        tau[k] = mechanism.inverse_dynamics(qe[k], dqe[k], ddqe[k], preload=pre)
    if torque_noise > 0:
        tau = tau + rng.normal(scale=torque_noise, size=tau.shape)
    return t, qa, tau, (qe, dqe, ddqe)
