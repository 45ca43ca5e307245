"""Friction (and optionally inertial base-parameter) identification by least squares.

Model (eq. 1) per sample ``k``, with ``W_k = (S_k^T S_k)^{-1/2}`` (:func:`whitening`):

    W_k (S_k^T tau_k - Me ddqe - Ce dqe) = W_k Yf_k theta_f            (friction only)
    W_k  S_k^T tau_k                     = W_k [Yi_b,k  Yf_k] [pi_b; theta_f]   (with inertia)

``theta_f = [F_c1..F_cn, F_v1..F_vn]``, ``pi_b`` the inertial base parameters
(:mod:`.inertial`). Stacking gives ``A theta = b`` (2 equations per sample), solved by
least squares (SVD). Assumptions behind the standard errors: the equation errors have
zero mean (no model error, signs of ``dqa`` right: samples with ``|dqa_i| < deadband``
for some joint are dropped) and are stationary, possibly correlated over a few filter
lengths. The covariance is the heteroscedasticity-and-autocorrelation-consistent
(Newey-West, Bartlett weights) sandwich ``(A^T A)^{-1} S_hac (A^T A)^{-1}`` with
``hac_lags`` lags (0 gives the classical ``s^2 (A^T A)^{-1}`` up to the residual's own
scale), times ``m / (m - p)`` (``m`` equations, ``p`` unknowns). ``W`` makes the errors
of independent, equal-variance joint-torque noise white (GLS).

Identifiability: every joint ``i`` must move in both directions (else its Coulomb
column ``S_i^T sgn(dqa_i)`` and its viscous column are hard to tell apart from
each other and, with inertia, from the inertial terms); the configuration must vary
(for ``n > 3`` the ``n`` viscous columns at one fixed ``S`` are linearly dependent).
The condition number of the column-normalised regressor is reported and a rank
deficiency is refused, naming the parameters involved.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError
from ..mechanism.kernels.point import forward_kinematics
from .differentiate import Differentiator
from .inertial import IdentificationError, find_base_parameters, nominal_inertial
from .logs import Log, LogError
from .regressor import friction_names, regressor_rows, whitening

#: Samples in which some joint is slower than this are dropped [rad/s].
DEFAULT_DEADBAND = 0.05
#: Each joint must move at least this fraction of the kept samples in each direction.
MIN_DIRECTION_FRACTION = 0.05
#: How the logged torques relate to the time stamps (see :func:`identify_log`).
TORQUE_TIMINGS = ("sampled", "zoh")
#: Column-normalised condition numbers above this are refused as rank deficient.
MAX_CONDITION = 1e8


@dataclass(frozen=True)
class Identification:
    """Result of :func:`estimate` / :func:`identify_log`.

    ``names, values, stderr`` all unknowns; ``coulomb, viscous`` (n,) [N m],
    [N m s/rad] and their standard errors; ``base`` the inertial base-parameter
    reduction when inertia was identified (``None`` otherwise), with its values in
    ``inertial`` and nominal values in ``inertial_nominal``. ``condition_number`` of
    the weighted regressor as solved, ``condition_number_scaled`` with unit-norm
    columns; ``residual_rms`` [N m] of the weighted equations. Per kept sample:
    ``t``, ``measured`` = ``S^T tau`` and ``predicted`` (N, 2) [N], ``tau`` and
    ``tau_predicted`` (N, n) [N m] (the prediction keeps the measured internal,
    null-space torque, which the motion cannot determine).
    """

    names: tuple[str, ...]
    values: np.ndarray
    stderr: np.ndarray
    covariance: np.ndarray
    n: int
    condition_number: float
    condition_number_scaled: float
    residual_rms: float
    samples_used: int
    samples_total: int
    hac_lags: int
    deadband: float
    differentiator: str
    t: np.ndarray = field(repr=False)
    measured: np.ndarray = field(repr=False)
    predicted: np.ndarray = field(repr=False)
    tau: np.ndarray = field(repr=False)
    tau_predicted: np.ndarray = field(repr=False)
    base: object = None
    inertial_nominal: np.ndarray | None = None
    plausibility: dict | None = None

    def _part(self, prefix: str, arr: np.ndarray) -> np.ndarray:
        idx = [self.names.index(f"{prefix}{i + 1}") for i in range(self.n)]
        return arr[idx]

    @property
    def coulomb(self) -> np.ndarray:
        return self._part("coulomb", self.values)

    @property
    def viscous(self) -> np.ndarray:
        return self._part("viscous", self.values)

    @property
    def coulomb_stderr(self) -> np.ndarray:
        return self._part("coulomb", self.stderr)

    @property
    def viscous_stderr(self) -> np.ndarray:
        return self._part("viscous", self.stderr)

    @property
    def inertial(self) -> np.ndarray | None:
        if self.base is None:
            return None
        return self.values[: self.base.count]

    @property
    def inertial_stderr(self) -> np.ndarray | None:
        if self.base is None:
            return None
        return self.stderr[: self.base.count]

    def interval(self, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
        """Normal-theory confidence intervals ``(low, high)`` of all unknowns."""
        from scipy.stats import norm

        z = norm.ppf(0.5 + 0.5 * level)
        return self.values - z * self.stderr, self.values + z * self.stderr

    def to_dict(self) -> dict:
        """The ``identified.json`` document."""
        d = {
            "coulomb": self.coulomb.tolist(),
            "viscous": self.viscous.tolist(),
            "coulomb_stderr": self.coulomb_stderr.tolist(),
            "viscous_stderr": self.viscous_stderr.tolist(),
            "condition_number": self.condition_number,
            "condition_number_scaled": self.condition_number_scaled,
            "residual_rms": self.residual_rms,
            "samples_used": self.samples_used,
            "samples_total": self.samples_total,
            "hac_lags": self.hac_lags,
            "deadband": self.deadband,
            "differentiator": self.differentiator,
            "units": {"coulomb": "N m", "viscous": "N m s/rad", "residual_rms": "N m"},
        }
        if self.plausibility is not None:
            d["plausibility"] = dict(self.plausibility)
        if self.base is not None:
            d["inertial_base"] = {
                "names": list(self.base.base_names),
                "values": self.inertial.tolist(),
                "stderr": self.inertial_stderr.tolist(),
                "nominal": self.base.values(self.inertial_nominal).tolist(),
                "units": "kg m^2 (J1, J2, h combinations), kg (me)",
            }
        return d


def _hac_covariance(A: np.ndarray, r: np.ndarray, lags: int) -> np.ndarray:
    """Newey-West covariance of the LS estimate; ``A`` (N, 2, p), ``r`` (N, 2)."""
    N, m, p = A.shape
    g = np.einsum("kap,ka->kp", A, r)  # per-sample scores
    S = g.T @ g
    for lag in range(1, min(lags, N - 1) + 1):
        w = 1.0 - lag / (lags + 1.0)
        G = g[lag:].T @ g[:-lag]
        S += w * (G + G.T)
    A2 = A.reshape(N * m, p)
    Binv = np.linalg.pinv(A2.T @ A2)
    dof = N * m - p
    return Binv @ S @ Binv * (N * m / dof)


def estimate(
    mechanism,
    qe,
    dqe,
    ddqe,
    tau,
    *,
    t=None,
    inertial: bool = False,
    deadband: float = DEFAULT_DEADBAND,
    hac_lags: int = 0,
    differentiator: str = "exact (given)",
    samples_total: int | None = None,
    require_both_directions: bool = True,
    prefilter=None,
    usable=None,
) -> Identification:
    """Identify friction (and, if ``inertial``, base inertial parameters) from a motion.

    ``qe, dqe, ddqe`` (N, 2) [m, m/s, m/s^2] and ``tau`` (N, n) [N m] at the same
    samples. With ``inertial=False`` the inertia of ``mechanism`` is taken as known.

    ``prefilter`` (a function filtering arrays along time, axis 0), if given, is the
    *parallel filter*: it is applied to the measured ``S^T tau`` and to every column of
    the friction regressor alike (both sides of the linear equation), so torque content
    above the band in which the motion is estimated (feedback reacting to friction
    jumps, sensor noise) does not bias the fit. ``usable`` (N,) bool marks samples that
    may enter the fit (e.g. away from the filters' end transients); the prefilter runs
    over all samples first.
    Raises :class:`LogError` when a joint does not move both ways (naming it) and
    :class:`IdentificationError` when the regressor is rank deficient.
    """
    qe, dqe, ddqe = (np.ascontiguousarray(a, dtype=float) for a in (qe, dqe, ddqe))
    tau = np.ascontiguousarray(tau, dtype=float)
    N0 = qe.shape[0]
    t = np.arange(N0, dtype=float) if t is None else np.asarray(t, dtype=float)
    y, Yf, Yi, S, dqa, bad = regressor_rows(mechanism.P, mechanism.me, qe, dqe, ddqe, tau)
    if bad >= 0:
        raise LogError(
            f"sample at t = {t[bad]:.6g} s: qe = {qe[bad].round(6).tolist()} m is outside the "
            "workspace or singular for this mechanism (wrong mechanism or joint offsets?)"
        )
    usable = np.ones(N0, dtype=bool) if usable is None else np.asarray(usable, dtype=bool)
    StTau = np.einsum("kia,ki->ka", S, tau)
    if prefilter is not None:
        y = prefilter(StTau) - (StTau - y)
        StTau = prefilter(StTau)
        Yf = prefilter(Yf)
        tau = prefilter(tau)
    keep = select_samples(dqa, usable, deadband, require_both_directions)
    base = None
    pi_nom = None
    Yb = None
    if inertial:
        base = find_base_parameters(mechanism)
        pi_nom = nominal_inertial(mechanism)
        Yb = Yi[keep][:, :, list(base.independent)]
    return fit(
        S,
        Yf,
        Yb,
        y,
        StTau,
        tau,
        t,
        keep,
        base=base,
        inertial_nominal=pi_nom,
        hac_lags=hac_lags,
        deadband=deadband,
        differentiator=differentiator,
        samples_total=int(samples_total if samples_total is not None else N0),
    )


def select_samples(dqa, usable, deadband, require_both_directions: bool = True, units=None):
    """The samples ``keep`` (N,) bool in which every joint moves faster than its
    ``deadband`` (a number, or (n,) per joint); with ``require_both_directions`` each
    joint must move both ways in enough of them (:class:`LogError` naming it).
    ``units`` (n,) the rate units for the messages (default rad/s)."""
    n = dqa.shape[1]
    db = np.broadcast_to(np.asarray(deadband, dtype=float), (n,))
    units = ["rad/s"] * n if units is None else list(units)
    fast = (np.abs(dqa) >= db[None, :]) & usable[:, None]
    if require_both_directions:
        Nu = int(usable.sum())
        for i in range(n):
            pos = int(np.sum(fast[:, i] & (dqa[:, i] > 0)))
            neg = int(np.sum(fast[:, i] & (dqa[:, i] < 0)))
            need = max(10, int(MIN_DIRECTION_FRACTION * Nu))
            for cnt, word in ((pos, "positive"), (neg, "negative")):
                if cnt < need:
                    raise LogError(
                        f"joint {i + 1} is not excited in the {word} direction: only {cnt} of "
                        f"{Nu} samples have {'dqa' if word == 'positive' else '-dqa'}{i + 1} >= "
                        f"{db[i]:g} {units[i]} (need {need}); its Coulomb and viscous friction "
                        "cannot be separated. Use a motion that moves every joint both ways "
                        "(e.g. rapm.identify.excitation)"
                    )
    keep = np.all(fast, axis=1)
    if keep.sum() < 4 * n + 2:
        what = (
            f"{db[0]:g} {units[0]}"
            if len(set(db)) == 1 and len(set(units)) == 1
            else "its deadband"
        )
        raise LogError(f"only {int(keep.sum())} samples have every joint faster than {what}")
    return keep


def fit(
    S,
    Yf,
    Yb,
    y,
    StTau,
    tau,
    t,
    keep,
    *,
    base=None,
    inertial_nominal=None,
    hac_lags: int = 0,
    deadband=DEFAULT_DEADBAND,
    differentiator: str = "exact (given)",
    samples_total: int,
) -> Identification:
    """The weighted least-squares core of :func:`estimate`, for any task dimension m.

    ``S`` (N, n, m); ``Yf`` (N, m, 2n) the friction regressor; ``Yb`` (Nk, m, b) the
    inertial base-parameter regressor of the kept samples (``None``: inertia known);
    ``y`` (N, m) = ``S^T tau`` minus the known model terms, ``StTau`` (N, m) = ``S^T
    tau``; ``tau`` (N, n); ``t`` (N,); ``keep`` (N,) bool the samples that enter.
    """
    n = S.shape[1]
    W = whitening(S[keep])
    names = friction_names(n)
    if Yb is not None:
        A = np.concatenate([Yb, Yf[keep]], axis=2)
        # b = S^T tau (the inertial terms move to the unknowns)
        b = StTau[keep]
        names = list(base.base_names) + names
    else:
        A = Yf[keep]
        b = y[keep]
    Aw = np.einsum("kab,kbp->kap", W, A)
    bw = np.einsum("kab,kb->ka", W, b)
    Nk, m, p = Aw.shape
    A2 = Aw.reshape(Nk * m, p)
    b2 = bw.reshape(Nk * m)
    scale = np.linalg.norm(A2, axis=0)
    if np.any(scale == 0):
        j = int(np.flatnonzero(scale == 0)[0])
        raise IdentificationError(f"the motion does not excite '{names[j]}' at all")
    sv = np.linalg.svd(A2 / scale, compute_uv=False)
    cond_scaled = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    if cond_scaled > MAX_CONDITION:
        _, _, Vt = np.linalg.svd(A2 / scale, full_matrices=False)
        v = np.abs(Vt[-1])
        worst = [names[j] for j in np.argsort(v)[::-1][:3] if v[j] > 0.1]
        raise IdentificationError(
            f"the regressor is rank deficient (condition number {cond_scaled:.3g}): the data "
            f"cannot separate {', '.join(worst)}; excite the motion more"
        )
    sv_raw = np.linalg.svd(A2, compute_uv=False)
    theta, *_ = np.linalg.lstsq(A2, b2, rcond=None)
    r = bw - np.einsum("kap,p->ka", Aw, theta)
    cov = _hac_covariance(Aw, r, int(hac_lags))
    stderr = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    # task residual (unweighted) -> measured and predicted S^T tau, and the joint-torque
    # correction of minimum norm (in the range of S) that explains it
    raw_r = b - np.einsum("kap,p->ka", A, theta)
    meas_task = StTau[keep]
    pred_task = meas_task - raw_r
    StS = np.einsum("kia,kib->kab", S[keep], S[keep])
    corr = np.einsum("kia,kab,kb->ki", S[keep], np.linalg.inv(StS), raw_r)
    return Identification(
        names=tuple(names),
        values=theta,
        stderr=stderr,
        covariance=cov,
        n=n,
        condition_number=float(sv_raw[0] / sv_raw[-1]),
        condition_number_scaled=cond_scaled,
        residual_rms=float(np.sqrt(np.mean(r * r))),
        samples_used=int(Nk),
        samples_total=int(samples_total),
        hac_lags=int(hac_lags),
        deadband=float(np.max(deadband)),
        differentiator=differentiator,
        t=t[keep],
        measured=meas_task,
        predicted=pred_task,
        tau=tau[keep],
        tau_predicted=tau[keep] - corr,
        base=base,
        inertial_nominal=inertial_nominal,
    )


def task_motion(mechanism, log: Log, differentiator: Differentiator):
    """``(keep, qe, dqe, ddqe)``: task motion from the encoders of ``log``.

    Forward kinematics from all encoders (least squares, previous sample as the
    guess), then ``differentiator`` on ``qe``; ``keep`` (N,) drops the filter's edges.
    """
    P = mechanism.P
    N = len(log)
    qe = np.empty((N, 2))
    guess = mechanism.home.copy()
    use = False
    for k in range(N):
        x, res, _, status = forward_kinematics(P, log.qa[k], guess, use, 1e-13, 50)
        if status == 1 or not np.all(np.isfinite(x)):
            raise LogError(
                f"{log.source}: row {k + 1}: the encoder angles "
                f"{np.round(log.qa[k], 6).tolist()} rad do not assemble for mechanism "
                f"'{mechanism.name}' (wrong mechanism, units or joint offsets?)"
            )
        if np.max(np.abs(res)) > 1e-2:
            raise LogError(
                f"{log.source}: row {k + 1}: the encoders disagree by "
                f"{np.max(np.abs(res)):.3g} rad about the end-effector position "
                f"(wrong mechanism, units or joint offsets?)"
            )
        qe[k] = x
        guess = x
        use = True
    dt = log.dt
    qf, dq, ddq = differentiator.apply(qe, dt)
    trim = differentiator.trim(dt)
    keep = np.zeros(N, dtype=bool)
    keep[trim : N - trim] = True
    return keep, qf, dq, ddq


def identify_point_log(
    mechanism,
    log: Log,
    *,
    differentiator: Differentiator | None = None,
    inertial: bool = False,
    deadband: float = DEFAULT_DEADBAND,
    hac_lags: int | None = None,
    parallel: bool = True,
    torque_timing: str = "sampled",
    plausibility: bool = True,
) -> Identification:
    """Identify friction (and optionally base inertia) from an encoder/torque log.

    Velocities and accelerations by ``differentiator`` (default: zero-phase
    Butterworth, 10 Hz). With ``parallel`` (default) the same low-pass filters the
    task-space torques ``S^T tau`` and the friction regressor (see :func:`estimate`).
    ``torque_timing``: ``"sampled"`` if ``tau[k]`` is the torque at ``t[k]`` (e.g. from
    current sensors), ``"zoh"`` if it is the command a digital controller computed at
    ``t[k]`` and held until ``t[k+1]`` (zero-order hold): the torque centred on
    ``t[k]`` is then ``(tau[k-1] + tau[k]) / 2``, which removes a half-sample
    skew between torques and motion (it matters in closed loop, where the feedback
    torques change quickly). ``hac_lags`` defaults to the filter's correlation length
    (:meth:`Differentiator.correlation_samples`). With ``plausibility`` (default) the
    torques are first checked against the model's inverse dynamics on the logged motion
    (units, time shift: :func:`rapm.identify.plausibility.check_plausibility`).
    This is the point machine's; :func:`rapm.identify.from_log.identify_log` takes either
    class (a platform machine's is :func:`rapm.identify.platform.identify_platform_log`,
    same options).
    """
    if log.n != mechanism.n:
        raise LogError(
            f"{log.source}: the log has {log.n} joints, mechanism '{mechanism.name}' has "
            f"{mechanism.n}"
        )
    d = differentiator or Differentiator()
    dt = log.dt
    if len(log) < d.min_samples(dt):
        raise LogError(
            f"{log.source}: too few samples: {len(log)} rows, the filter ({d.name}) and its "
            f"edge trimming need at least {d.min_samples(dt)}"
        )
    if torque_timing not in TORQUE_TIMINGS:
        raise ParameterError("torque_timing", torque_timing, f"must be one of {TORQUE_TIMINGS}")
    tau = log.tau
    if torque_timing == "zoh":
        tau = tau.copy()
        tau[1:] = 0.5 * (log.tau[1:] + log.tau[:-1])
    keep, qe, dqe, ddqe = task_motion(mechanism, log, d)
    keep[0] = False
    check = None
    if plausibility:
        from .plausibility import check_plausibility

        check = check_plausibility(mechanism, log.source, qe, dqe, ddqe, tau, keep, dt).to_dict()
    lags = d.correlation_samples(dt) if hac_lags is None else int(hac_lags)
    result = estimate(
        mechanism,
        qe,
        dqe,
        ddqe,
        tau,
        t=log.t,
        inertial=inertial,
        deadband=deadband,
        hac_lags=lags,
        differentiator=d.name + ("; torques and regressor parallel-filtered" if parallel else ""),
        samples_total=len(log),
        prefilter=(lambda x: d.lowpass(x, dt)) if parallel else None,
        usable=keep,
    )
    if check is not None:
        from dataclasses import replace

        result = replace(result, plausibility=check)
    return result
