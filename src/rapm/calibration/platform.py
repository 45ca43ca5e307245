"""Kinematic calibration of a platform machine: base points, attachments (platform
frame), link lengths, axis angles and encoder offsets from redundant encoder readings,
optionally with external measurements of the platform's pose; and its gauge.

Unknowns per chain (``theta``, chain-major, SI units and radians, :data:`FIELDS`):

* RRR: ``base_x, base_y`` (A_i, world), ``attach_x, attach_y`` (c_i, platform frame),
  ``active_length, passive_length``, ``encoder_offset`` (``qa = t + o``);
* PRR: ``base_x, base_y`` (a point of the guide), ``attach_x, attach_y``,
  ``axis_angle``, ``passive_length`` -- no slider offset: the slider reads its distance
  from ``base`` along the guide, so an unknown zero of the slider's scale *is* an
  unknown position of ``base`` along the guide (both together would be one more gauge);
* RPR: ``base_x, base_y``, ``attach_x, attach_y`` (the leg reads ``|C_i - A_i|``; the
  model has no leg offset).

Residuals (as the point machine's, :mod:`.residuals`): the least-squares pose ``qe_k``
of the readings ``qa_k`` leaves ``r_k = qa_k - IK_theta(qe_k)``; eliminating the pose
gives ``d r_k / d theta = -(I - S_k S_k^+) D_k``, ``D_k = d IK_theta(qe_k) / d theta``
at the fixed pose, and a pose measurement ``p_k`` adds ``qe_k - p_k`` with ``d qe_k /
d theta = -S_k^+ D_k``. ``D`` in closed form: chain i's tip ``tip_i(theta_i; g_i) =
p + R(phi) c_i`` differentiated at a fixed pose, ``J_i d theta_i = R dc_i - (d tip /
d g_i) dg_i``, so the reading's row is the first row of ``J_i^{-1}`` times ``[-I_2
(base), R(phi) (attachment), -u(t), -u(psi) (RRR lengths), -s n(alpha) (PRR axis),
-u(psi) (PRR length)]``, plus 1 for an encoder offset.

Gauge (derived in docs/calibration.md, "Platform machines"; the tests find it as the
zero singular values of the identification Jacobian). The readings do not change
under

1, 2. a translation of the world frame: every ``A_i`` moves by ``d`` (the pose by ``d``);
3.    a rotation of the world frame by ``beta``: ``A_i -> R(beta) A_i``, every RRR offset
      ``o_i -> o_i - beta``, every PRR axis ``alpha_i -> alpha_i + beta`` (RPR legs:
      nothing);
4-6.  a change of the platform frame: ``c_i -> R(gamma) c_i + e`` for every chain (the
      pose absorbs it);
7.    a common scale of every length -- only when every reading is an angle (all
      chains RRR): a slider's or a leg's reading is a length and fixes the scale.

So ``7`` unobservable combinations on an all-RRR machine and ``6`` otherwise, from the
encoders alone; measured platform positions ``(x, y)`` of the frame's origin remove all
but 4-6's rotation ``gamma`` (1 left), measured poses ``(x, y, phi)`` remove all (0 left).
With ``n = 3`` chains the readings carry no inconsistency: encoders alone calibrate
nothing, give poses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError, RapmError
from ..kinematics import platform as _kin
from .estimate import RANK_TOL, CalibrationError, principal_angles_deg

FIELDS = {
    "RRR": (
        "base_x",
        "base_y",
        "attach_x",
        "attach_y",
        "active_length",
        "passive_length",
        "encoder_offset",
    ),
    "PRR": ("base_x", "base_y", "attach_x", "attach_y", "axis_angle", "passive_length"),
    "RPR": ("base_x", "base_y", "attach_x", "attach_y"),
}
ANGLES = ("encoder_offset", "axis_angle")
GAUGE_NAMES = (
    "world_translation_x",
    "world_translation_y",
    "world_rotation",
    "platform_frame_x",
    "platform_frame_y",
    "platform_frame_rotation",
    "scale",
)


def layout(params) -> list[tuple[int, str]]:
    """``(chain, field)`` of every entry of ``theta``."""
    return [(i, f) for i, c in enumerate(params.chains) for f in FIELDS[c.kind]]


def names(params) -> list[str]:
    """``chain{i}.{field}`` in ``theta`` order (1-based chains)."""
    return [f"chain{i + 1}.{f}" for i, f in layout(params)]


def units(params) -> list[str]:
    return ["rad" if f in ANGLES else "m" for _, f in layout(params)]


def _get(c, f: str) -> float:
    if f in ("base_x", "base_y"):
        return float(c.base[f == "base_y"])
    if f in ("attach_x", "attach_y"):
        return float(c.attachment[f == "attach_y"])
    return float(getattr(c, f))


def vector(params) -> np.ndarray:
    """``theta`` of a platform machine's parameters."""
    return np.array([_get(params.chains[i], f) for i, f in layout(params)])


def with_vector(params, theta, name: str | None = None):
    """``params`` with the geometry ``theta`` (validated again by the records; a COM
    beyond a shortened link is moved to its end)."""
    theta = np.asarray(theta, dtype=float)
    vals: dict[int, dict[str, float]] = {}
    for (i, f), v in zip(layout(params), theta, strict=True):
        vals.setdefault(i, {})[f] = float(v)
    chains = []
    for i, c in enumerate(params.chains):
        v = vals[i]
        ch = {
            "base": (v["base_x"], v["base_y"]),
            "attachment": (v["attach_x"], v["attach_y"]),
        }
        if c.kind == "RRR":
            ch["active_length"] = v["active_length"]
            ch["passive_length"] = v["passive_length"]
            ch["encoder_offset"] = math.atan2(
                math.sin(v["encoder_offset"]), math.cos(v["encoder_offset"])
            )
            ch["active_com"] = min(c.active_com, v["active_length"])
            ch["passive_com"] = min(c.passive_com, v["passive_length"])
        elif c.kind == "PRR":
            ch["axis_angle"] = v["axis_angle"]
            ch["passive_length"] = v["passive_length"]
            ch["passive_com"] = min(c.passive_com, v["passive_length"])
        chains.append(c.replace(**ch))
    out = params.replace(chains=tuple(chains))
    return out.replace(name=name) if name else out


def metric(params) -> np.ndarray:
    """The diagonal of ``W``: 1 for lengths, ``L`` for angles, ``L`` the mean distance
    [m] of the bases from the home position (an angle weighed by the arc it moves a
    point at that distance through: every component of ``u = W theta`` is in metres)."""
    home = np.array(params.home[:2])
    L = float(np.mean([np.hypot(*(np.array(c.base) - home)) for c in params.chains]))
    return np.array([L if f in ANGLES else 1.0 for _, f in layout(params)])


def gauge_count(params, measured: str = "none") -> int:
    """The derived number of unobservable combinations (module docstring):
    ``measured`` = ``"none"`` (encoders only), ``"position"`` (platform positions
    measured) or ``"pose"`` (positions and angles)."""
    if measured == "pose":
        return 0
    if measured == "position":
        return 1
    return 7 if all(k == "RRR" for k in params.kinds) else 6


def gauge_directions(params) -> np.ndarray:
    """The derived gauge directions (p, 6 or 7) in ``theta`` coordinates at ``params``'s
    geometry, columns as :data:`GAUGE_NAMES` (``scale`` only on an all-RRR machine)."""
    lay = layout(params)
    allrrr = all(k == "RRR" for k in params.kinds)
    G = np.zeros((len(lay), 7 if allrrr else 6))
    for j, (i, f) in enumerate(lay):
        c = params.chains[i]
        ax, ay = c.base
        cx, cy = c.attachment
        if f == "base_x":
            G[j, 0] = 1.0
            G[j, 2] = -ay
        elif f == "base_y":
            G[j, 1] = 1.0
            G[j, 2] = ax
        elif f == "encoder_offset":
            G[j, 2] = -1.0
        elif f == "axis_angle":
            G[j, 2] = 1.0
        elif f == "attach_x":
            G[j, 3] = 1.0
            G[j, 5] = -cy
        elif f == "attach_y":
            G[j, 4] = 1.0
            G[j, 5] = cx
        if allrrr and f not in ANGLES:
            G[j, 6] = _get(c, f)
    return G


def reading_derivatives(params, qe) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(S (n, 3), D (n, p), qa (n,))`` at the pose ``qe`` (3,): ``D = d IK / d theta``
    at the fixed pose (module docstring), ``qa = IK(qe)``."""
    kin = _kin.kinematics(params, np.asarray(qe, dtype=float))
    R = _kin.rotation(float(qe[2]))
    lay = layout(params)
    D = np.zeros((params.n, len(lay)))
    for j, (i, f) in enumerate(lay):
        c = params.chains[i]
        row = kin.Jinv[i][0]
        a, b = kin.theta[i]
        if f == "base_x":
            D[i, j] = -row[0]
        elif f == "base_y":
            D[i, j] = -row[1]
        elif f == "attach_x":
            D[i, j] = row @ R[:, 0]
        elif f == "attach_y":
            D[i, j] = row @ R[:, 1]
        elif f == "active_length":
            D[i, j] = -row @ np.array([math.cos(a), math.sin(a)])
        elif f == "passive_length":
            D[i, j] = -row @ np.array([math.cos(b), math.sin(b)])
        elif f == "encoder_offset":
            D[i, j] = 1.0
        elif f == "axis_angle":
            al = c.axis_angle
            D[i, j] = -row @ (a * np.array([-math.sin(al), math.cos(al)]))
    return kin.S, D, kin.qa


@dataclass(frozen=True)
class PosePoints:
    """External measurements of the platform pose: ``index`` (m,) of the poses they
    belong to, ``pose`` (m, 3) [m, m, rad] in the machine's frame, ``sigma`` (m, 3) the
    standard uncertainties [m, m, rad]; ``inf`` marks a coordinate not measured (e.g.
    positions only: ``sigma[:, 2] = inf``)."""

    index: np.ndarray
    pose: np.ndarray
    sigma: np.ndarray

    def __len__(self) -> int:
        return int(np.asarray(self.index).shape[0])

    @property
    def measured(self) -> str:
        """``"pose"``, ``"position"`` or ``"none"`` (what :func:`gauge_count` takes)."""
        if len(self) == 0:
            return "none"
        return "pose" if np.any(np.isfinite(self.sigma[:, 2])) else "position"


def _sigmas(params, encoder_sigma: float, linear_sigma: float) -> np.ndarray:
    return np.array([encoder_sigma if k == "RRR" else linear_sigma for k in params.kinds])


def _wrap_rrr(params, r):
    rrr = np.array([k == "RRR" for k in params.kinds])
    r = np.array(r, dtype=float)
    r[..., rrr] = np.arctan2(np.sin(r[..., rrr]), np.cos(r[..., rrr]))
    return r


def solve_poses(params, qa: np.ndarray, guess=None):
    """Least-squares forward kinematics of every row of ``qa`` (N, n) under ``params``,
    each from the previous solution (the first from ``guess`` or ``home``). Returns
    ``(qe (N, 3), r (N, n))``; raises :class:`CalibrationError` naming the pose that
    does not assemble."""
    from ..mechanism.platform import PlatformMechanism

    m = PlatformMechanism(params)
    N = qa.shape[0]
    qe = np.empty((N, 3))
    r = np.empty_like(qa, dtype=float)
    g = m.home if guess is None else np.asarray(guess[0], dtype=float)
    for k in range(N):
        try:
            try:
                sol = m.forward_kinematics_lsq(qa[k], g if guess is None else guess[k])
            except RapmError:  # a poor warm start: from the previous solution, then home
                sol = m.forward_kinematics_lsq(qa[k], g if k and guess is not None else m.home)
        except RapmError as exc:
            raise CalibrationError(
                f"the least-squares forward kinematics failed at pose {k + 1} (qa = "
                f"{np.round(qa[k], 6).tolist()}): {exc}; drop the pose from the data"
            ) from None
        qe[k] = sol.qe
        r[k] = sol.inconsistency
        g = sol.qe
    return qe, r


class _Problem:
    """Weighted residuals and their Jacobian of one platform calibration data set."""

    def __init__(self, nominal, qa, points, sig):
        self.nominal = nominal
        self.qa = qa
        self.points = points
        self.sig = sig
        self._qe = None

    def evaluate(self, theta, jac: bool = True):
        params = with_vector(self.nominal, theta)
        qe, r = solve_poses(params, self.qa, self._qe)
        self._qe = qe
        res = [(r / self.sig).reshape(-1)]
        pts = self.points
        if pts is not None and len(pts):
            d = qe[pts.index] - pts.pose
            d[:, 2] = np.arctan2(np.sin(d[:, 2]), np.cos(d[:, 2]))
            res.append((d / pts.sigma).reshape(-1))
        res = np.concatenate(res)
        if not jac:
            return res, qe, r
        Js, Jp = [], []
        for k in range(qe.shape[0]):
            S, D, _ = reading_derivatives(params, qe[k])
            Sp = np.linalg.solve(S.T @ S, S.T)
            Js.append(-(D - S @ (Sp @ D)) / self.sig[:, None])
            if pts is not None and len(pts):
                Jp.append(-Sp @ D)
        J = [np.vstack(Js)]
        if pts is not None and len(pts):
            Jp = np.array(Jp)[pts.index] / pts.sigma[:, :, None]
            J.append(Jp.reshape(-1, Jp.shape[2]))
        return res, np.vstack(J), qe, r


@dataclass
class PlatformCalibration:
    """The result of :func:`calibrate_platform` (arrays in ``theta`` order, SI units)."""

    nominal: object
    calibrated: object
    theta0: np.ndarray
    theta: np.ndarray
    stderr: np.ndarray
    singular_values: np.ndarray  # of the weighted Jacobian at the nominal, in u = W theta
    identifiable: np.ndarray  # (p, r)
    unidentifiable: np.ndarray  # (p, p - r)
    gauge_derived: int
    gauge_angles_deg: list
    variance_factor: float
    encoder_sigma: float
    linear_sigma: float
    rms_inconsistency_before: float
    rms_inconsistency_after: float
    poses: int
    points: int
    measured: str

    @property
    def rank(self) -> int:
        return int(self.identifiable.shape[1])

    def to_dict(self) -> dict:
        nm = names(self.nominal)
        un = units(self.nominal)

        def combo(v):
            big = np.argsort(-np.abs(v))[:6]
            return {nm[j]: round(float(v[j]), 4) for j in big if abs(v[j]) > 0.05}

        return {
            "task": "platform",
            "parameters": {
                k: {"nominal": float(a), "calibrated": float(b), "stderr": float(s), "unit": u}
                for k, a, b, s, u in zip(nm, self.theta0, self.theta, self.stderr, un, strict=True)
            },
            "singular_values": self.singular_values.tolist(),
            "rank": self.rank,
            "null_space_dimension": int(self.unidentifiable.shape[1]),
            "gauge_derived": self.gauge_derived,
            "gauge_vs_null_space_principal_angles_deg": self.gauge_angles_deg,
            "unidentifiable_combinations": [combo(v) for v in self.unidentifiable.T],
            "measured": self.measured,
            "variance_factor": self.variance_factor,
            "encoder_sigma_rad": self.encoder_sigma,
            "linear_sigma_m": self.linear_sigma,
            "rms_inconsistency": {
                "before": self.rms_inconsistency_before,
                "after": self.rms_inconsistency_after,
                "units": "rad (RRR) and m (PRR, RPR) mixed as logged",
            },
            "poses": self.poses,
            "points": self.points,
        }


def _rms_rows(r) -> float:
    return float(np.sqrt(np.mean(np.sum(r * r, axis=1)))) if len(r) else float("nan")


def calibrate_platform(
    nominal,
    qa: np.ndarray,
    points: PosePoints | None = None,
    encoder_sigma: float | None = None,
    linear_sigma: float | None = None,
    rank_tol: float = RANK_TOL,
    max_nfev: int = 30,
) -> PlatformCalibration:
    """Calibrate a platform machine's geometry (``nominal``, its parameters) from the
    readings ``qa`` (N, n) [rad or m] at N poses and optional pose ``points``.

    The SVD of the weighted identification Jacobian at the nominal geometry (metric
    :func:`metric`) splits the unknowns into the combinations the data determine
    (singular values above ``rank_tol`` times the largest) and the null space, whose
    dimension the derivation predicts (:func:`gauge_count`); the fit moves along the
    determined ones only (the gauge fixed at the nominal values), by Levenberg-Marquardt.
    ``encoder_sigma`` [rad] (RRR) and ``linear_sigma`` [m] (PRR, RPR) weigh the
    readings; by default both are estimated from the (encoder-only) fit's residual with
    their ratio ``linear_sigma / encoder_sigma`` = the metric's length ``L``; the covariance is the
    a posteriori variance factor times the cofactor matrix either way.
    """
    from scipy.optimize import least_squares

    qa = np.asarray(qa, dtype=float)
    n = nominal.n
    npts = 0 if points is None else len(points)
    if qa.ndim != 2 or qa.shape[1] != n:
        raise ParameterError("qa", qa.shape, f"must be (N, {n}): one reading per chain")
    if n <= 3 and npts == 0:
        raise CalibrationError(
            f"the machine has n = {n} encoders for 3 degrees of freedom: its readings carry "
            "no inconsistency, so encoders alone calibrate nothing; give measured poses"
        )
    w = metric(nominal)
    L = float(np.max(w))
    est = encoder_sigma is None and linear_sigma is None
    if est and npts and n > 3:
        # weigh the readings against the points by their own noise: the encoder-only fit's
        # residual gives it (as the point machine's calibrate does)
        first = calibrate_platform(nominal, qa, None, None, None, rank_tol, max_nfev)
        encoder_sigma, linear_sigma = first.encoder_sigma, first.linear_sigma
        est = False
    es = 1.0 if encoder_sigma is None else float(encoder_sigma)
    ls = (es * L if encoder_sigma is not None else L) if linear_sigma is None else linear_sigma
    if encoder_sigma is None and linear_sigma is not None:
        es = float(linear_sigma) / L
    prob = _Problem(nominal, qa, points, _sigmas(nominal, es, float(ls)))
    theta0 = vector(nominal)
    _, J0, _, r0 = prob.evaluate(theta0)
    Ju = J0 / w
    _, sv, Vt = np.linalg.svd(Ju, full_matrices=True)
    sv_full = np.zeros(Vt.shape[0])
    sv_full[: sv.size] = sv
    rank = int(np.sum(sv_full > rank_tol * sv_full[0]))
    V = Vt[:rank].T
    N0 = Vt[rank:].T
    measured = "none" if points is None else points.measured
    G = gauge_directions(nominal) * w[:, None]
    angles = principal_angles_deg(G, N0) if measured == "none" and N0.shape[1] else []
    m_rows = qa.shape[0] * (n - 3) + (0 if points is None else int(np.isfinite(points.sigma).sum()))
    if m_rows <= rank:
        raise CalibrationError(
            f"{m_rows} residuals for {rank} identifiable combinations: too few poses"
        )

    def fun(z):
        return prob.evaluate(theta0 + (V @ z) / w, jac=False)[0]

    def jac(z):
        return (prob.evaluate(theta0 + (V @ z) / w)[1] / w) @ V

    sol = least_squares(
        fun, np.zeros(rank), jac=jac, method="lm", x_scale="jac", max_nfev=max_nfev * rank
    )
    theta = theta0 + (V @ sol.x) / w
    res1, J1, _, r1 = prob.evaluate(theta)
    Jz = (J1 / w) @ V
    vf = float(res1 @ res1 / (m_rows - rank))
    cu = V @ (vf * np.linalg.inv(Jz.T @ Jz)) @ V.T  # a posteriori variance factor x cofactor
    if est:  # the sigmas the residual implies (their ratio as assumed)
        es, ls = es * math.sqrt(vf), ls * math.sqrt(vf)
    cov = cu / np.outer(w, w)
    calibrated = with_vector(nominal, theta, name=f"{nominal.name}-calibrated")
    return PlatformCalibration(
        nominal=nominal,
        calibrated=calibrated,
        theta0=theta0,
        theta=theta,
        stderr=np.sqrt(np.maximum(np.diag(cov), 0.0)),
        singular_values=sv_full,
        identifiable=V,
        unidentifiable=N0,
        gauge_derived=gauge_count(nominal, measured),
        gauge_angles_deg=angles,
        variance_factor=vf,
        encoder_sigma=float(es),
        linear_sigma=float(ls),
        rms_inconsistency_before=_rms_rows(r0),
        rms_inconsistency_after=_rms_rows(r1),
        poses=int(qa.shape[0]),
        points=npts,
        measured=measured,
    )
