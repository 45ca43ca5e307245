"""Kinematic calibration by nonlinear least squares, with its identifiability analysis.

:func:`calibrate` fits the geometry ``theta`` (:mod:`.geometry`) to encoder readings
at many poses (the inconsistency of :mod:`.residuals`, weighted by the encoder noise
``sigma_q``) and, optionally, to external end-effector measurements ``p_k`` with
standard uncertainty ``sigma_k`` per coordinate, by ``scipy.optimize.least_squares``.

Identifiability: the SVD of the weighted identification Jacobian at the nominal
geometry, in the metric ``u = W theta`` (:func:`.geometry.metric`), splits the
parameter space into the directions the data determine (singular values above
``rank_tol`` times the largest) and its null space, the unidentifiable combinations.
The fit moves only along the determined directions, so the null-space components
stay at their nominal values: that is the explicit gauge fixing. Standard errors
``sqrt(diag(cov))`` with ``cov = s^2 W^-1 V (Jz^T Jz)^-1 V^T W^-1`` (``s^2`` the a
posteriori variance factor) are those of this gauge; gauge-free statements are about
the combinations ``z = V^T W (theta - theta0)``, whose covariance is
``s^2 (Jz^T Jz)^-1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import RapmError
from ..model.parameters import MechanismParameters
from . import geometry as geo
from .residuals import (
    block_diagonal,
    derivatives,
    inconsistency_jacobian,
    point_jacobian,
    solve_poses,
)

#: Singular values below this fraction of the largest count as zero (unidentifiable):
#: the gauge's are ~1e-16 of the largest; a direction a million times weaker than the
#: best is fixed at its nominal value too (explicit regularisation by truncation)
#: rather than fitted to noise.
RANK_TOL = 1e-6


class CalibrationError(RapmError, ValueError):
    """Calibration data cannot determine the geometry (or the fit failed)."""


@dataclass(frozen=True)
class Points:
    """External end-effector measurements: ``index`` (m,) of the poses they belong to,
    positions ``xy`` (m, 2) [m] in the mechanism's frame, and standard uncertainty
    ``sigma`` (m,) [m] per coordinate."""

    index: np.ndarray
    xy: np.ndarray
    sigma: np.ndarray

    def __len__(self) -> int:
        return int(self.index.shape[0])


@dataclass
class Calibration:
    """The result of :func:`calibrate` (every array in ``theta`` order, SI units)."""

    nominal: MechanismParameters
    calibrated: MechanismParameters
    theta0: np.ndarray
    theta: np.ndarray
    stderr: np.ndarray
    cov: np.ndarray
    singular_values: np.ndarray  # of the weighted Jacobian at the nominal geometry, in u
    identifiable: np.ndarray  # (p, r) directions in u the data determine
    unidentifiable: np.ndarray  # (p, p - r) the null space
    combo_values: np.ndarray  # z = V^T W (theta - theta0) (r,)
    combo_stderr: np.ndarray  # (r,)
    combo_cov: np.ndarray
    variance_factor: float
    encoder_sigma: float
    rms_inconsistency_before: float
    rms_inconsistency_after: float
    rms_point_error_before: float | None
    rms_point_error_after: float | None
    poses: int
    points: int
    iterations: int
    gauge_angles_deg: list = field(default_factory=list)

    @property
    def condition_number(self) -> float:
        s = self.singular_values[: self.identifiable.shape[1]]
        return float(s[0] / s[-1])

    def to_dict(self) -> dict:
        n = self.nominal.n
        nm = geo.names(n)
        w = geo.metric(self.nominal)

        def combo(v):
            big = np.argsort(-np.abs(v))[:6]
            return {nm[j]: round(float(v[j]), 4) for j in big if abs(v[j]) > 0.05}

        return {
            "parameters": {
                k: {
                    "nominal": float(a),
                    "calibrated": float(b),
                    "stderr": float(s),
                    "unit": geo.UNITS[j % geo.NPAR],
                }
                for j, (k, a, b, s) in enumerate(
                    zip(nm, self.theta0, self.theta, self.stderr, strict=True)
                )
            },
            "metric_note": "u = W theta: offsets weighted by the mean active length "
            f"{w[4]:.6g} m (so every component of u is in metres)",
            "singular_values": self.singular_values.tolist(),
            "rank": int(self.identifiable.shape[1]),
            "condition_number": self.condition_number,
            "unidentifiable_combinations": [combo(v) for v in self.unidentifiable.T],
            "gauge_vs_null_space_principal_angles_deg": self.gauge_angles_deg,
            "identified_combinations": {
                "values_m": self.combo_values.tolist(),
                "stderr_m": self.combo_stderr.tolist(),
                "directions": [combo(v) for v in self.identifiable.T],
            },
            "variance_factor": self.variance_factor,
            "encoder_sigma_rad": self.encoder_sigma,
            "rms_inconsistency_rad": {
                "before": self.rms_inconsistency_before,
                "after": self.rms_inconsistency_after,
            },
            "rms_point_error_m": {
                "before": self.rms_point_error_before,
                "after": self.rms_point_error_after,
            },
            "poses": self.poses,
            "points": self.points,
            "iterations": self.iterations,
        }


def principal_angles_deg(A: np.ndarray, B: np.ndarray) -> list[float]:
    """Principal angles [deg] between the column spans of ``A`` and ``B``."""
    if A.shape[1] == 0 or B.shape[1] == 0:
        return []
    qa, _ = np.linalg.qr(A)
    qb, _ = np.linalg.qr(B)
    s = np.clip(np.linalg.svd(qa.T @ qb, compute_uv=False), -1.0, 1.0)
    return np.degrees(np.arccos(s)).tolist()


class _Problem:
    """Residuals and Jacobian of one calibration data set (weights applied)."""

    def __init__(self, nominal, qa, points, sigma_q):
        self.nominal = nominal
        self.P0 = np.array(nominal.packed)
        self.theta0 = geo.vector(nominal)
        self.w = geo.metric(nominal)
        self.qa = qa
        self.points = points
        self.sigma_q = sigma_q
        self._qe = None

    def evaluate(self, theta, jac: bool = True):
        P = geo.packed_with(self.P0, theta)
        qe, r, status = solve_poses(P, self.qa, self._qe)
        if np.any(status != 0):
            k = int(np.flatnonzero(status != 0)[0])
            raise CalibrationError(
                f"the least-squares FK failed at pose {k + 1} (qa = "
                f"{np.round(self.qa[k], 6).tolist()} rad) during the fit: the pose is near "
                "a singularity or outside the workspace; drop it from the data"
            )
        self._qe = qe
        res = [r.reshape(-1) / self.sigma_q]
        if self.points is not None and len(self.points):
            d = (qe[self.points.index] - self.points.xy) / self.points.sigma[:, None]
            res.append(d.reshape(-1))
        res = np.concatenate(res)
        if not jac:
            return res, qe, r
        S, d = derivatives(P, qe)
        D = block_diagonal(d)
        J = [inconsistency_jacobian(S, D).reshape(-1, D.shape[2]) / self.sigma_q]
        if self.points is not None and len(self.points):
            i = self.points.index
            Jp = point_jacobian(S[i], D[i]) / self.points.sigma[:, None, None]
            J.append(Jp.reshape(-1, D.shape[2]))
        return res, np.vstack(J), qe, r


def _rms_rows(r):
    return float(np.sqrt(np.mean(np.sum(r * r, axis=1)))) if len(r) else float("nan")


def calibrate(
    nominal: MechanismParameters,
    qa: np.ndarray,
    points: Points | None = None,
    encoder_sigma: float | None = None,
    rank_tol: float = RANK_TOL,
    max_nfev: int = 50,
) -> Calibration:
    """Calibrate ``nominal``'s geometry from encoder readings ``qa`` (N, n) [rad] at N
    poses and optional external ``points`` (see the module docstring).

    ``encoder_sigma`` [rad]: the encoders' noise standard deviation; by default it is
    estimated from the encoder-only fit's residual (``E|r_k|^2 = (n - 2) sigma^2``).
    Raises :class:`CalibrationError` when the data cannot support the fit.
    """
    from scipy.optimize import least_squares

    qa = np.asarray(qa, dtype=float)
    n = nominal.n
    npts = 0 if points is None else len(points)
    if n < 3 and npts == 0:
        raise CalibrationError(
            f"the mechanism has n = {n} encoders for 2 degrees of freedom: encoder readings "
            "alone carry no inconsistency; give external points"
        )
    if encoder_sigma is None and n >= 3:
        first = calibrate(nominal, qa, None, 1.0, rank_tol, max_nfev)
        dof = qa.shape[0] * (n - 2) - first.identifiable.shape[1]
        encoder_sigma = math.sqrt(max(first.variance_factor * dof, 1e-300) / max(dof, 1))
        encoder_sigma = max(encoder_sigma, 1e-12)
        if npts == 0:
            return calibrate(nominal, qa, None, encoder_sigma, rank_tol, max_nfev)
    elif encoder_sigma is None:
        encoder_sigma = 1.0
    prob = _Problem(nominal, qa, points, float(encoder_sigma))
    theta0, w = prob.theta0, prob.w
    _, J0, qe0, r0 = prob.evaluate(theta0)
    Ju = J0 / w  # d res / d u
    _, sv, Vt = np.linalg.svd(Ju, full_matrices=Ju.shape[0] < Ju.shape[1])
    sv_full = np.zeros(Vt.shape[0])
    sv_full[: sv.size] = sv
    rank = int(np.sum(sv_full > rank_tol * sv_full[0]))
    V = Vt[:rank].T
    N0 = Vt[rank:].T
    gauge = geo.gauge_directions(theta0) * w[:, None]
    angles = principal_angles_deg(gauge, N0) if N0.shape[1] else []
    # each pose's inconsistency lies in the (n - 2)-dimensional null space of S^T
    m_rows = qa.shape[0] * (n - 2) + 2 * npts
    if m_rows <= rank:
        raise CalibrationError(
            f"{m_rows} residuals for {rank} identifiable combinations: too few poses"
        )

    def fun(z):
        return prob.evaluate(theta0 + (V @ z) / w, jac=False)[0]

    def jac(z):
        _, J, _, _ = prob.evaluate(theta0 + (V @ z) / w)
        return (J / w) @ V

    sol = least_squares(
        fun, np.zeros(rank), jac=jac, method="lm", x_scale="jac", max_nfev=max_nfev * rank
    )
    z = sol.x
    theta = theta0 + (V @ z) / w
    res1, J1, qe1, r1 = prob.evaluate(theta)
    Jz = (J1 / w) @ V
    dof = m_rows - rank
    vf = float(res1 @ res1 / dof)
    cz = vf * np.linalg.inv(Jz.T @ Jz)
    cu = V @ cz @ V.T
    cov = cu / np.outer(w, w)
    calibrated = geo.with_vector(nominal, theta, name=f"{nominal.name} (calibrated)")
    pe0 = pe1 = None
    if npts:
        pe0 = _rms_rows(qe0[points.index] - points.xy)
        pe1 = _rms_rows(qe1[points.index] - points.xy)
    return Calibration(
        nominal=nominal,
        calibrated=calibrated,
        theta0=theta0,
        theta=theta,
        stderr=np.sqrt(np.maximum(np.diag(cov), 0.0)),
        cov=cov,
        singular_values=sv_full,
        identifiable=V,
        unidentifiable=N0,
        combo_values=z,
        combo_stderr=np.sqrt(np.diag(cz)),
        combo_cov=cz,
        variance_factor=vf,
        encoder_sigma=float(encoder_sigma),
        rms_inconsistency_before=_rms_rows(r0),
        rms_inconsistency_after=_rms_rows(r1),
        rms_point_error_before=pe0,
        rms_point_error_after=pe1,
        poses=int(qa.shape[0]),
        points=npts,
        iterations=int(sol.nfev),
        gauge_angles_deg=angles,
    )


def combination_errors(cal: Calibration, truth: MechanismParameters) -> dict:
    """The identified combinations against a known truth.

    Without external points the truth is first moved along the gauge (the finite
    transform of :func:`.geometry.align_gauge`) to the member of its equivalence class
    closest to the estimate: encoder data cannot tell those apart. Returns the errors
    ``e = V^T W (theta - theta_true')``, their z-scores ``e / se`` and the Mahalanobis
    ``d^2 = e^T C^-1 e`` (chi-squared with ``rank`` degrees of freedom if the standard
    errors are right).
    """
    w = geo.metric(cal.nominal)
    t_true = geo.vector(truth)
    g = np.zeros(4)
    if cal.points == 0 and cal.unidentifiable.shape[1] > 0:
        t_true, g = geo.align_gauge(t_true, cal.theta, w)
    d = cal.theta - t_true
    d[4 :: geo.NPAR] = np.arctan2(np.sin(d[4 :: geo.NPAR]), np.cos(d[4 :: geo.NPAR]))
    e = cal.identifiable.T @ (w * d)
    zs = e / cal.combo_stderr
    d2 = float(e @ np.linalg.solve(cal.combo_cov, e))
    return {
        "errors_m": e.tolist(),
        "z": zs.tolist(),
        "mahalanobis2": d2,
        "rank": int(e.size),
        "gauge_to_truth": g.tolist(),
        "parameter_errors": (cal.theta - geo.vector(truth)).tolist(),
        "parameter_errors_after_gauge": d.tolist(),
    }
