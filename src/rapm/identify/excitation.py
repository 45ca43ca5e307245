"""Excitation trajectories for identification, and synthetic logs from the true model.

:class:`SumOfSines` is a periodic task-space path inside the workspace,

    qe(t) = c + w(t) sum_k [a_xk sin(2 pi k f0 t + p_xk), a_yk sin(2 pi k f0 t + p_yk)],

faded in by the quintic ``w(t) = 10 s^3 - 15 s^4 + 6 s^5``, ``s = min(t / T_ramp, 1)``,
so that it starts at rest at ``c`` with zero acceleration. Several harmonics of
different phase in x and y make the path cross itself in many directions, so the
configuration (hence ``S``) varies and, the motion being periodic about ``c``, every
joint velocity takes both signs every period (:func:`check_excitation` verifies it,
with the workspace margins, on a fine grid).

:func:`default_excitation` is small and slow: enough for friction, not for the inertia.
:func:`rich_excitation` (harmonics 2, 3, 5, 7 of 0.4 Hz, as large as the workspace
margins allow, chosen among seeded random candidates for the condition number of the
inertial + friction regressor, :func:`excitation_quality`) identifies every inertial
base parameter; identify its logs with :func:`identification_settings` ``("rich")``.
See docs/identification.md, section 5.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .._jit import kernel
from ..errors import ParameterError, TrajectoryError
from ..mechanism.kernels.actuators import distribute_min_norm
from ..mechanism.kernels.actuators import friction as _friction
from ..mechanism.kernels.point import task_model
from ..model.layout import FC, FV
from ..trajectories import Trajectory, check_trajectory
from .inertial import find_base_parameters, nominal_inertial
from .regressor import friction_names, regressor_rows, whitening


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


# --------------------------------------------------------------------------- rich
#: Harmonics of the rich excitation's base frequency: pairwise coprime, so no two
#: components share a period shorter than the whole one (the path does not retrace
#: itself within a period, and the products of components that enter the regressor
#: through the nonlinear kinematics fall on many distinct frequencies).
RICH_HARMONICS = (2, 3, 5, 7)
#: Base frequency of the rich excitation [Hz]: period 2.5 s, components 0.8-2.8 Hz.
RICH_F0 = 0.4
#: Fraction of the largest admissible amplitude scale the rich excitation uses.
RICH_MARGIN = 0.85
#: Identification settings for logs of the rich excitation. Its joint-space motion
#: (the task harmonics up to 2.8 Hz through the nonlinear kinematics) has content the
#: default 10 Hz differentiator already bends, which biases the inertial terms: 20 Hz
#: keeps it. It passes the velocity reversals fast, so a 0.2 rad/s dead-band removes the
#: closed-loop transients after each Coulomb-friction reversal (and the Stribeck
#: region) while keeping about 60 % of the samples.
RICH_CUTOFF_HZ = 20.0
RICH_DEADBAND = 0.2


def regressor_matrix(
    mechanism, traj: SumOfSines, dt: float = 0.01, deadband: float = 0.05, base=None
) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """The weighted inertial-base + friction regressor of ``traj`` (exact motion).

    ``(A, theta, names)``: ``A`` (2N, 2n+1 + 2n), rows ``W_k [Yi_b,k Yf_k]`` of the
    samples ``t = ramp + k dt`` over the rest of the run in which every joint is faster
    than ``deadband`` (as :func:`rapm.identify.estimate` with ``inertial=True`` builds
    it), ``theta`` the nominal values of the unknowns (base parameters of
    ``mechanism``'s inertia, then its Coulomb and viscous friction), ``names`` theirs.
    ``base``: the :func:`~rapm.identify.find_base_parameters` reduction, if known.
    """
    t = np.arange(traj.ramp, traj.duration + 0.5 * dt, dt)
    qe, dqe, ddqe = (np.ascontiguousarray(a) for a in traj.evaluate(t))
    n = mechanism.n
    _, Yf, Yi, S, dqa, bad = regressor_rows(
        mechanism.P, mechanism.me, qe, dqe, ddqe, np.zeros((t.size, n))
    )
    if bad >= 0:
        raise TrajectoryError(f"excitation leaves the workspace at t = {t[bad]:.4g} s")
    keep = np.all(np.abs(dqa) >= deadband, axis=1)
    base = find_base_parameters(mechanism) if base is None else base
    A = np.concatenate([Yi[keep][:, :, list(base.independent)], Yf[keep]], axis=2)
    Aw = np.einsum("kab,kbp->kap", whitening(S[keep]), A).reshape(-1, A.shape[2])
    theta = np.r_[base.values(nominal_inertial(mechanism)), mechanism.P[:, FC], mechanism.P[:, FV]]
    return Aw, theta, (*base.base_names, *friction_names(n))


def excitation_quality(
    mechanism, traj: SumOfSines, dt: float = 0.01, *, base=None, brief: bool = False
) -> dict:
    """Identifiability measures of ``traj`` for the inertial + friction regression.

    ``condition_number``: of the weighted regressor (:func:`regressor_matrix`) with
    unit-norm columns (``condition_number_scaled`` of :func:`rapm.identify.estimate`);
    ``relative_condition_number``: with the columns scaled by the nominal parameter
    values instead (how unevenly the *relative* errors are determined);
    ``relative_stderr``: per unknown, the standard error relative to its nominal value
    for white joint-torque noise of 1 N m sampled every 2 ms over the run (the
    errors scale with the noise level and as ``1/sqrt(duration)``);
    ``samples_kept``: fraction of samples outside the dead-band;
    ``peak_joint_rate`` [rad/s], ``peak_task_speed`` [m/s], ``peak_task_acceleration``
    [m/s^2] and ``peak_torque`` [N m] (minimum-norm inverse dynamics plus friction).
    ``brief``: the column-normalised condition number only.
    """
    A, theta, names = regressor_matrix(mechanism, traj, dt, base=base)
    sv = np.linalg.svd(A / np.linalg.norm(A, axis=0), compute_uv=False)
    out = {"condition_number": float(sv[0] / sv[-1])}
    if brief:
        return out
    t = np.arange(traj.ramp, traj.duration + 0.5 * dt, dt)
    Ar = A * np.abs(theta)
    svr = np.linalg.svd(Ar, compute_uv=False)
    cov = np.linalg.inv(A.T @ A) * (dt / 0.002) ** -1  # per-2-ms-sample noise of 1 N m
    qe, dqe, ddqe = (np.ascontiguousarray(a) for a in traj.evaluate(t))
    _, tau, _ = _inverse_dynamics_along(mechanism.P, mechanism.me, qe, dqe, ddqe, True)
    dqa = regressor_rows(mechanism.P, mechanism.me, qe, dqe, ddqe, tau)[4]
    return {
        **out,
        "relative_condition_number": float(svr[0] / svr[-1]),
        "relative_stderr": dict(
            zip(names, (np.sqrt(np.diag(cov)) / np.abs(theta)).tolist(), strict=True)
        ),
        "samples_kept": float(A.shape[0] / (2 * t.size)),
        "peak_joint_rate": float(np.max(np.abs(dqa))),
        "peak_task_speed": float(np.max(np.linalg.norm(dqe, axis=1))),
        "peak_task_acceleration": float(np.max(np.linalg.norm(ddqe, axis=1))),
        "peak_torque": float(np.max(np.abs(tau))),
    }


def _passes(mechanism, traj: SumOfSines, dt: float, full: bool = False) -> bool:
    """Inside the margins at every sample (compiled check); with ``full`` also
    :func:`check_excitation` (every joint reverses)."""
    try:
        check_trajectory(mechanism, traj, dt)
        if full:
            check_excitation(mechanism, traj)
    except TrajectoryError:
        return False
    return True


def _largest_scale(mechanism, shape: SumOfSines, dt: float, hi: float = 1.0) -> float:
    """The largest ``s <= hi`` (to 1 %) with ``shape`` scaled by ``s`` inside the margins."""

    def scaled(s):
        return replace(
            shape,
            amplitude_x=tuple(a * s for a in shape.amplitude_x),
            amplitude_y=tuple(a * s for a in shape.amplitude_y),
        )

    if _passes(mechanism, scaled(hi), dt):
        return hi
    lo = 0.0
    while hi - lo > 0.01 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _passes(mechanism, scaled(mid), dt) else (lo, mid)
    return lo


def rich_excitation(
    mechanism,
    candidates: int = 24,
    seed: int = 0,
    *,
    margin: float = RICH_MARGIN,
    max_acceleration: float = 10.0,
    sample_time: float = 0.002,
    f0: float = RICH_F0,
    objective: str = "relative_condition_number",
) -> SumOfSines:
    """An excitation that identifies every inertial base parameter, not only friction.

    Harmonics :data:`RICH_HARMONICS` of ``f0 = 0.4`` Hz (0.8, 1.2, 2.0, 2.8 Hz; period
    2.5 s), 1 s fade-in, 8 periods (21 s, as the default). ``candidates`` random shapes
    (seeded): per axis and harmonic a phase uniform in ``[0, 2 pi)`` and an amplitude
    ``u / k`` (``u`` uniform in ``[0.3, 1]``: roughly equal velocity per component, the
    acceleration rising with ``k``). Each shape is scaled (bisection) to the largest
    size whose every ``sample_time`` sample stays inside the workspace margins of
    :func:`rapm.trajectories.check_trajectory` (``|sin(phi - qa)| >= 0.2``,
    ``cond(S) <= 20``), times ``margin`` (0.85), capped so the peak task acceleration is
    at most ``max_acceleration`` [m/s^2] (10: keeps the tracking errors, hence the
    feedback torques, moderate), and must pass :func:`check_excitation`. The candidate
    whose weighted inertial + friction regressor has the smallest ``objective`` of
    :func:`excitation_quality` is returned: by default the condition number with the
    columns scaled by the nominal parameter values, which bounds how unevenly the
    *relative* errors are determined (the small ``h - r J2`` combinations are what a
    poor excitation loses); ``"condition_number"`` ranks by the column-normalised one.
    Deterministic for a given ``seed`` (the default takes about 1 s once compiled).
    """
    rng = np.random.default_rng(seed)
    base = find_base_parameters(mechanism)
    c = tuple(float(v) for v in mechanism.home)
    l = float(np.min(mechanism.P[:, 2]))
    K = len(RICH_HARMONICS)
    best, best_cond = None, math.inf
    for _ in range(int(candidates)):
        u = rng.uniform(0.3, 1.0, (2, K)) / np.array(RICH_HARMONICS)
        ph = rng.uniform(0.0, 2 * math.pi, (2, K))
        # unit shape: first component ~ 0.5 l, bisection finds the admissible size
        shape = SumOfSines(
            center=c,
            harmonics=RICH_HARMONICS,
            amplitude_x=tuple(float(a) for a in 0.5 * l * u[0]),
            amplitude_y=tuple(float(a) for a in 0.5 * l * u[1]),
            phase_x=tuple(float(p) for p in ph[0]),
            phase_y=tuple(float(p) for p in ph[1]),
            f0=f0,
            ramp=1.0,
            duration=21.0,
        )
        s = margin * _largest_scale(mechanism, shape, sample_time)
        if s <= 0:
            continue
        trial = replace(
            shape,
            amplitude_x=tuple(a * s for a in shape.amplitude_x),
            amplitude_y=tuple(a * s for a in shape.amplitude_y),
        )
        tt = np.linspace(trial.ramp, trial.ramp + trial.period, 2001)
        acc = float(np.max(np.linalg.norm(trial.evaluate(tt)[2], axis=1)))
        if acc > max_acceleration:
            r = max_acceleration / acc
            trial = replace(
                trial,
                amplitude_x=tuple(a * r for a in trial.amplitude_x),
                amplitude_y=tuple(a * r for a in trial.amplitude_y),
            )
        if not _passes(mechanism, trial, sample_time, full=True):
            continue
        try:
            q = excitation_quality(
                mechanism, trial, base=base, brief=objective == "condition_number"
            )
            cond = q[objective]
        except (TrajectoryError, np.linalg.LinAlgError):  # pragma: no cover
            continue
        if cond < best_cond:
            best, best_cond = trial, cond
    if best is None:
        raise TrajectoryError(
            f"no rich excitation candidate of {candidates} fits the workspace of "
            f"'{mechanism.name}' about home"
        )
    return best


EXCITATIONS = ("default", "rich")


def identification_settings(name: str) -> dict:
    """``{"cutoff_hz", "deadband"}`` to identify from a log of the excitation ``name``:
    10 Hz and 0.05 rad/s for ``"default"``, :data:`RICH_CUTOFF_HZ` and
    :data:`RICH_DEADBAND` for ``"rich"``."""
    if name == "rich":
        return {"cutoff_hz": RICH_CUTOFF_HZ, "deadband": RICH_DEADBAND}
    if name == "default":
        return {"cutoff_hz": 10.0, "deadband": 0.05}
    raise ParameterError("excitation", name, f"must be one of {EXCITATIONS}")


def named_excitation(mechanism, name: str) -> SumOfSines:
    """:func:`default_excitation` (``"default"``) or :func:`rich_excitation` (``"rich"``)."""
    if name == "default":
        return default_excitation(mechanism)
    if name == "rich":
        return rich_excitation(mechanism)
    raise ParameterError("excitation", name, f"must be one of {EXCITATIONS}")
