"""Platform calibration from a log: poses chosen from an encoder log, measured poses
read from a point file and checked against the nominal model, the fit of
:func:`.platform.calibrate_platform`, and the inconsistency along the whole log
(docs/calibration.md, section 6)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .estimate import CalibrationError
from .platform import (
    PlatformCalibration,
    PosePoints,
    calibrate_platform,
    gauge_count,
    layout,
    metric,
    solve_poses,
)


def min_platform_poses(params) -> int:
    """The fewest poses accepted from encoders alone: three residuals (``n - 3`` per
    pose) per identifiable combination (``p`` minus the derived gauge)."""
    p = len(layout(params)) - gauge_count(params)
    return max(10, math.ceil(3 * p / max(params.n - 3, 1)))


def inconsistency_norms(params, qa: np.ndarray) -> np.ndarray:
    """``|qa_k - IK(FK(qa_k))|`` (N,) along a log [rad or m, as the readings]."""
    return np.linalg.norm(solve_poses(params, qa)[1], axis=1)


@dataclass
class PlatformLogCalibration:
    """A :class:`PlatformCalibration` with its log and the inconsistency norms before
    and after along the whole log."""

    calibration: PlatformCalibration
    log: object
    poses: np.ndarray
    inconsistency_before: np.ndarray
    inconsistency_after: np.ndarray

    def to_dict(self) -> dict:
        d = self.calibration.to_dict()
        d["log"] = self.log.source
        d["log_samples"] = int(self.log.t.size)
        d["rms_inconsistency_along_log"] = {
            "before": float(np.sqrt(np.mean(self.inconsistency_before**2))),
            "after": float(np.sqrt(np.mean(self.inconsistency_after**2))),
        }
        return d


#: Measured poses farther than this fraction of the metric's length from where the
#: nominal model puts the platform (RMS) are in another frame or unit (as the point
#: machine's :data:`.data.POINT_FRAME_TOLERANCE`).
POSE_FRAME_TOLERANCE = 0.05
#: ... and measured angles farther than this [rad] (RMS).
POSE_ANGLE_TOLERANCE = 0.1


def read_pose_points(path, log) -> PosePoints:
    """A platform's point file: a CSV with header ``t,x,y,sigma`` (s, m, m, m: the
    platform frame's origin measured at a log sample) and optionally ``phi,sigma_phi``
    (rad, rad: its angle too), matched to the log's samples by time stamp. Refused in one
    line naming the file, row and column."""
    from pathlib import Path

    from .data import CalibrationDataError, _finite, _read_table, match_times

    path = Path(path)
    where = str(path)
    cols = _read_table(path)
    need = ["t", "x", "y", "sigma"]
    opt = ["phi", "sigma_phi"]
    missing = [c for c in need if c not in cols]
    extra = sorted(set(cols) - set(need) - set(opt))
    half = [c for c in opt if c not in cols] if any(c in cols for c in opt) else []
    if missing or extra or half:
        what = (
            f"missing '{missing[0]}'"
            if missing
            else (f"unknown column '{extra[0]}'" if extra else f"missing '{half[0]}'")
        )
        raise CalibrationDataError(
            f"{where}: the header must be t,x,y,sigma[,phi,sigma_phi] (s, m, m, m, rad, rad); "
            + what
        )
    have_phi = "phi" in cols
    names_ = need + (opt if have_phi else [])
    _finite(where, cols, names_)
    t = cols["t"]
    if t.size == 0:
        raise CalibrationDataError(f"{where}: no points (the file has a header only)")
    for c in ("sigma", "sigma_phi") if have_phi else ("sigma",):
        bad = np.flatnonzero(cols[c] <= 0)
        if bad.size:
            raise CalibrationDataError(
                f"{where}: row {bad[0] + 1}, column '{c}' = {float(cols[c][bad[0]])!r}: must be > 0"
            )
    idx = match_times(where, t, log)
    phi = cols["phi"] if have_phi else np.zeros(t.size)
    sphi = cols["sigma_phi"] if have_phi else np.full(t.size, np.inf)
    pose = np.column_stack([cols["x"], cols["y"], phi])
    sig = np.column_stack([cols["sigma"], cols["sigma"], sphi])
    return PosePoints(idx.astype(int), pose, sig)


def check_pose_frame(params, log, points: PosePoints, where: str = "--points") -> None:
    """Refuse measured poses that cannot be in the machine's frame and unit: fewer than
    2, or RMS farther than :data:`POSE_FRAME_TOLERANCE` x the metric's length (position)
    or :data:`POSE_ANGLE_TOLERANCE` (angle) from the nominal model's pose."""
    from .data import CalibrationDataError

    if len(points) < 2:
        raise CalibrationDataError(
            f"{where}: {len(points)} point(s): at least 2 are needed (one fixes no rotation)"
        )
    qe, _ = solve_poses(params, log.qa[points.index])
    d = qe - points.pose
    L = float(np.max(metric(params)))
    rms = float(np.sqrt(np.mean(np.sum(d[:, :2] ** 2, axis=1))))
    if rms > POSE_FRAME_TOLERANCE * L:
        raise CalibrationDataError(
            f"{where}: the measured positions are {rms:.4g} m (RMS) from where the nominal "
            f"model puts the platform (allowed {POSE_FRAME_TOLERANCE * L:.3g} m): another "
            "frame or unit (positions in m, in the machine's frame)?"
        )
    if np.any(np.isfinite(points.sigma[:, 2])):
        a = np.arctan2(np.sin(d[:, 2]), np.cos(d[:, 2]))
        ra = float(np.sqrt(np.mean(a * a)))
        if ra > POSE_ANGLE_TOLERANCE:
            raise CalibrationDataError(
                f"{where}: column 'phi': the measured angles are {ra:.4g} rad (RMS) from the "
                f"nominal model's (allowed {POSE_ANGLE_TOLERANCE} rad): degrees instead of "
                "radians, or another zero?"
            )


def calibrate_platform_log(
    mechanism,
    log,
    min_step: float = 2e-3,
    encoder_sigma: float | None = None,
    points: PosePoints | None = None,
) -> PlatformLogCalibration:
    """Calibrate the platform machine ``mechanism`` from an encoder log (an
    :class:`~.data.EncoderLog`) and optional measured ``points`` (indexed by log row):
    poses where some reading moved ``min_step`` [rad or m] (:func:`.data.select_poses`,
    the points' samples always kept), the fit of :func:`calibrate_platform`, and the
    inconsistency along the whole log before and after. Refused
    (:class:`~.data.CalibrationDataError`, one line): another number of chains, ``n =
    3`` without points, too few poses, readings that do not assemble, points in another
    frame."""
    from .data import CalibrationDataError, select_poses

    params = mechanism.params
    if log.n != mechanism.n:
        raise CalibrationDataError(
            f"{log.source}: {log.n} encoder columns, the mechanism '{mechanism.name}' has "
            f"{mechanism.n} chains"
        )
    if mechanism.n <= 3 and points is None:
        raise CalibrationDataError(
            f"{log.source}: '{mechanism.name}' has n = {mechanism.n} encoders for 3 degrees of "
            "freedom, so its readings carry no inconsistency: encoders alone calibrate nothing"
        )
    keep = () if points is None else points.index
    idx = select_poses(log.qa, min_step, keep)
    need = min_platform_poses(params)
    if idx.size < need:
        raise CalibrationDataError(
            f"{log.source}: too few poses: {idx.size} distinct pose(s) (samples at least "
            f"{min_step:g} apart), calibration needs at least {need}; log a longer or larger "
            "motion"
        )
    try:
        before = inconsistency_norms(params, log.qa)
    except CalibrationError as exc:
        raise CalibrationDataError(f"{log.source}: {exc}") from None
    pts = None
    if points is not None:
        check_pose_frame(params, log, points)
        pts = PosePoints(np.searchsorted(idx, points.index), points.pose, points.sigma)
    try:
        cal = calibrate_platform(params, log.qa[idx], pts, encoder_sigma)
    except CalibrationError as exc:
        raise CalibrationDataError(f"{log.source}: {exc}") from None
    return PlatformLogCalibration(
        calibration=cal,
        log=log,
        poses=idx,
        inconsistency_before=before,
        inconsistency_after=inconsistency_norms(cal.calibrated, log.qa),
    )
