"""Calibration data: encoder logs and external point files, read and checked.

An encoder log is the format ``rapm identify --log`` reads
(:mod:`rapm.identify.logs`): a CSV with header ``t,qa1..qan[,tau1..taun]`` or an NPZ
with those 1-D arrays; calibration needs only ``t`` and the ``qa`` columns (torque
columns may be there and are ignored). A point file is a CSV with header
``t,x,y,sigma``: the time stamp of a log sample [s], the end-effector position the
external instrument measured then [m, in the mechanism's frame] and its standard
uncertainty per coordinate [m].

Every refusal is one :class:`CalibrationDataError` line naming the file, the row or
column and what is allowed.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import RapmError
from ..identify.logs import ANNOTATION_PREFIX
from .estimate import Points

#: A pose is kept from a log when some encoder moved at least this far [rad] since the
#: last kept pose (about 40 counts of a 17-bit encoder: consecutive samples of a slow
#: motion carry nearly the same quantization error, and would count it many times).
DEFAULT_MIN_STEP = 2e-3
#: The smallest range [rad] of some encoder over the log that counts as motion.
MIN_MOTION = 1e-2


class CalibrationDataError(RapmError, ValueError):
    """An encoder log or point file cannot be used for calibration."""


@dataclass(frozen=True)
class EncoderLog:
    """``t`` (N,) [s] and ``qa`` (N, n) [rad]."""

    t: np.ndarray
    qa: np.ndarray
    source: str = "<memory>"

    @property
    def n(self) -> int:
        return self.qa.shape[1]


def _read_table(path: Path) -> dict[str, np.ndarray]:
    where = str(path)
    if not path.is_file():
        raise CalibrationDataError(f"{where}: file not found")
    if path.suffix.lower() == ".npz":
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: np.asarray(z[k]) for k in z.files}
        except Exception as exc:
            raise CalibrationDataError(f"{where}: not a readable NPZ archive ({exc})") from None
        out = {}
        for k, a in data.items():
            if a.ndim != 1:
                raise CalibrationDataError(f"{where}: array '{k}' must be 1-D, has shape {a.shape}")
            try:
                out[k] = a.astype(float)
            except (TypeError, ValueError):
                raise CalibrationDataError(f"{where}: array '{k}' is not numeric") from None
        if len({a.shape[0] for a in out.values()}) > 1:
            raise CalibrationDataError(f"{where}: arrays differ in length")
        return out
    try:
        fh = open(path, newline="")
    except OSError as exc:
        raise CalibrationDataError(f"{where}: cannot be read: {exc.strerror}") from None
    with fh:
        reader = csv.reader(fh)
        try:
            names = [h.strip() for h in next(reader)]
        except StopIteration:
            raise CalibrationDataError(f"{where}: empty file (expected a header line)") from None
        if len(set(names)) != len(names):
            raise CalibrationDataError(f"{where}: a column name appears twice in {names}")
        rows = []
        for r, line in enumerate(reader, start=1):
            if not line or all(not s.strip() for s in line):
                continue
            if len(line) != len(names):
                raise CalibrationDataError(
                    f"{where}: row {r} (line {r + 1}) has {len(line)} fields, "
                    f"the header has {len(names)}"
                )
            vals = []
            for j, s in enumerate(line):
                try:
                    vals.append(float(s))
                except ValueError:
                    raise CalibrationDataError(
                        f"{where}: row {r} (line {r + 1}), column '{names[j]}': "
                        f"{s.strip()!r} is not a number"
                    ) from None
            rows.append(vals)
    arr = np.array(rows, dtype=float).reshape(len(rows), len(names))
    return {c: arr[:, j] for j, c in enumerate(names)}


def _finite(where: str, cols: dict[str, np.ndarray], names: list[str]) -> None:
    for c in names:
        bad = np.flatnonzero(~np.isfinite(cols[c]))
        if bad.size:
            raise CalibrationDataError(
                f"{where}: row {bad[0] + 1}, column '{c}' is {cols[c][bad[0]]} "
                f"({bad.size} such row(s)); remove or repair them"
            )


def read_encoder_log(path: str | Path, n: int) -> EncoderLog:
    """Read the ``t`` and ``qa1..qan`` columns of a CSV or NPZ log (see the module
    docstring), refusing missing or unknown columns, NaN and non-increasing time."""
    path = Path(path)
    where = str(path)
    cols = _read_table(path)
    need = ["t"] + [f"qa{i + 1}" for i in range(n)]
    allowed = set(need) | {f"tau{i + 1}" for i in range(n)}
    missing = [c for c in need if c not in cols]
    if missing:
        raise CalibrationDataError(
            f"{where}: missing column '{missing[0]}'; a {n}-joint log needs the columns "
            f"{','.join(need)} (tau1..tau{n} may follow and are ignored)"
        )
    # `rapm run --log` annotates its samples with rt_* timing columns: ignored here too
    extra = sorted(c for c in set(cols) - allowed if not c.startswith(ANNOTATION_PREFIX))
    if extra:
        raise CalibrationDataError(
            f"{where}: column '{extra[0]}' does not belong to a {n}-joint log (allowed: "
            f"{','.join(need)},tau1..tau{n} and {ANNOTATION_PREFIX}* annotations)"
        )
    _finite(where, cols, need)
    t = cols["t"]
    qa = np.column_stack([cols[f"qa{i + 1}"] for i in range(n)]) if t.size else np.zeros((0, n))
    d = np.diff(t)
    nz = np.flatnonzero(d <= 0)
    if nz.size:
        r = int(nz[0]) + 2
        raise CalibrationDataError(
            f"{where}: column 't' does not increase at row {r}: t = {float(t[r - 1])!r} s after "
            f"t = {float(t[r - 2])!r} s"
        )
    return EncoderLog(t.copy(), qa.copy(), where)


def read_points(path: str | Path, log: EncoderLog) -> Points:
    """Read a point file and match each row to the log sample with its time stamp
    (within a quarter of the log's median sample interval)."""
    path = Path(path)
    where = str(path)
    cols = _read_table(path)
    need = ["t", "x", "y", "sigma"]
    missing = [c for c in need if c not in cols]
    extra = sorted(set(cols) - set(need))
    if missing or extra:
        raise CalibrationDataError(
            f"{where}: the header must be t,x,y,sigma (s, m, m, m); "
            + (f"missing '{missing[0]}'" if missing else f"unknown column '{extra[0]}'")
        )
    _finite(where, cols, need)
    t, sig = cols["t"], cols["sigma"]
    if t.size == 0:
        raise CalibrationDataError(f"{where}: no points (the file has a header only)")
    bad = np.flatnonzero(sig <= 0)
    if bad.size:
        raise CalibrationDataError(
            f"{where}: row {bad[0] + 1}, column 'sigma' = {float(sig[bad[0]])!r}: must be > 0 [m]"
        )
    idx = match_times(where, t, log)
    return Points(idx.astype(int), np.column_stack([cols["x"], cols["y"]]), sig.copy())


def match_times(where: str, t: np.ndarray, log: EncoderLog) -> np.ndarray:
    """The log sample of each time stamp ``t`` (within a quarter of the log's median
    sample interval, one point per sample), or :class:`CalibrationDataError`."""
    dt = float(np.median(np.diff(log.t))) if log.t.size > 1 else math.inf
    idx = np.clip(np.searchsorted(log.t, t), 0, log.t.size - 1)
    lo = np.clip(idx - 1, 0, log.t.size - 1)
    idx = np.where(np.abs(log.t[lo] - t) < np.abs(log.t[idx] - t), lo, idx)
    off = np.abs(log.t[idx] - t)
    bad = np.flatnonzero(off > 0.25 * dt)
    if bad.size:
        k = int(bad[0])
        raise CalibrationDataError(
            f"{where}: row {k + 1}, t = {float(t[k])!r} s matches no sample of the log "
            f"{log.source} "
            f"(nearest {float(log.t[idx[k]])!r} s; allowed within {0.25 * dt:.3g} s): mismatched "
            "time stamps"
        )
    if np.unique(idx).size != idx.size:
        k = int(np.flatnonzero(np.bincount(idx) > 1)[0])
        raise CalibrationDataError(
            f"{where}: two points at the log sample t = {float(log.t[k])!r} s"
        )
    return idx


def select_poses(qa: np.ndarray, min_step: float = DEFAULT_MIN_STEP, keep=()) -> np.ndarray:
    """Indices of the samples kept as calibration poses: the first, then each one where
    some encoder has moved at least ``min_step`` [rad] since the last kept one; the
    indices in ``keep`` (external points) are always kept."""
    out = []
    last = None
    for k in range(qa.shape[0]):
        d = qa[k] - last if last is not None else None
        if d is None or np.max(np.abs(np.arctan2(np.sin(d), np.cos(d)))) >= min_step:
            out.append(k)
            last = qa[k]
    return np.union1d(np.array(out, dtype=int), np.asarray(list(keep), dtype=int))


def check_poses(
    mechanism,
    log: EncoderLog,
    index: np.ndarray,
    min_poses: int,
    min_transmission: float = 0.05,
    max_condition: float = 100.0,
) -> np.ndarray:
    """Check the chosen poses and return their FK under the nominal ``mechanism``.

    Refused: a log without motion, fewer than ``min_poses`` distinct poses, and a
    pose whose readings do not assemble or lie outside the workspace margins
    (``|sin(phi - qa)| >= min_transmission``, ``cond(S) <= max_condition``)."""
    where = log.source
    if log.qa.shape[0] == 0:
        raise CalibrationDataError(f"{where}: the log has no samples")
    span = np.ptp(np.unwrap(log.qa, axis=0), axis=0)
    if np.max(span) < MIN_MOTION:
        raise CalibrationDataError(
            f"{where}: no motion: every encoder stays within {np.max(span):.3g} rad "
            f"(< {MIN_MOTION} rad); calibration needs the machine moved through its workspace"
        )
    if index.size < min_poses:
        raise CalibrationDataError(
            f"{where}: too few poses: {index.size} distinct pose(s) (samples at least "
            f"{DEFAULT_MIN_STEP} rad apart), calibration needs at least {min_poses}; "
            "log a longer or larger motion"
        )
    from ..errors import SingularityError, WorkspaceError

    qe = np.empty((index.size, 2))
    guess = None
    for j, k in enumerate(index):
        try:
            qe[j] = mechanism.forward_kinematics(log.qa[k], guess)
        except (WorkspaceError, SingularityError):
            try:
                qe[j] = mechanism.forward_kinematics(log.qa[k])
            except (WorkspaceError, SingularityError) as exc:
                raise CalibrationDataError(
                    f"{where}: row {k + 1} (t = {float(log.t[k])!r} s): the readings are outside "
                    f"the workspace of '{mechanism.name}' ({exc})"
                ) from None
        if not mechanism.in_workspace(qe[j], min_transmission, max_condition):
            raise CalibrationDataError(
                f"{where}: row {k + 1} (t = {float(log.t[k])!r} s): pose qe = "
                f"{np.round(qe[j], 5).tolist()} m is outside the workspace margins of "
                f"'{mechanism.name}' (|sin(phi - qa)| >= {min_transmission}, cond(S) <= "
                f"{max_condition})"
            )
        guess = qe[j]
    return qe


#: External points farther than this fraction of the shortest active link from where the
#: nominal model puts the end effector (RMS over the points) are in another frame or unit:
#: a calibration corrects errors of a millimetre or so, and would "explain" a frame
#: offset by moving the whole machine.
POINT_FRAME_TOLERANCE = 0.05
#: Points whose spread about their centroid differs from the nominal model's by more than
#: this fraction are in another unit or scale (mm for m, a mirrored axis...).
POINT_SCALE_TOLERANCE = 0.2
MIN_POINTS = 2


def check_point_frame(mechanism, log: EncoderLog, points, where: str = "--points") -> dict:
    """Refuse external points that cannot be in the mechanism's frame and unit, before the
    fit: fewer than :data:`MIN_POINTS` (one point fixes no rotation of the frame), an RMS
    distance to the nominal forward kinematics at their samples above
    :data:`POINT_FRAME_TOLERANCE` x the shortest active link, or a spread about their
    centroid scaled by more than :data:`POINT_SCALE_TOLERANCE` from the nominal one.
    Returns ``{"rms_offset_m", "mean_offset_m", "scale"}`` (the nominal model's view)."""
    k = len(points)
    if k < MIN_POINTS:
        raise CalibrationDataError(
            f"{where}: {k} point: at least {MIN_POINTS} external points are needed (one "
            "point cannot fix the rotation of the frame); give more, or none"
        )
    fk = np.array([mechanism.forward_kinematics(log.qa[i]) for i in points.index])
    xy = np.asarray(points.xy, dtype=float)
    d = xy - fk
    rms = float(np.sqrt(np.mean(np.sum(d * d, axis=1))))
    mean = [float(v) for v in np.mean(d, axis=0)]
    link = float(np.min(np.asarray(mechanism.P)[:, 2]))
    cf = fk - fk.mean(axis=0)
    spread = float(np.sum(cf * cf))
    scale = float("nan")
    if spread > 0:
        scale = float(np.sum((xy - xy.mean(axis=0)) * cf) / spread)
    if spread > (10.0 * float(np.max(points.sigma))) ** 2 * k and not (
        abs(scale - 1.0) <= POINT_SCALE_TOLERANCE
    ):
        raise CalibrationDataError(
            f"{where}: the points' spread is {scale:.3g} x the nominal model's (allowed "
            f"1 ± {POINT_SCALE_TOLERANCE:g}): another unit or scale (x, y must be in metres, "
            f"in the mechanism's frame)"
        )
    if rms > POINT_FRAME_TOLERANCE * link:
        raise CalibrationDataError(
            f"{where}: the points lie {rms * 1e3:.4g} mm (RMS; mean offset "
            f"[{mean[0] * 1e3:.4g}, {mean[1] * 1e3:.4g}] mm) from where the nominal model puts "
            f"the end effector, more than {POINT_FRAME_TOLERANCE:g} x the shortest link "
            f"({POINT_FRAME_TOLERANCE * link * 1e3:.3g} mm): another frame or unit (x, y must "
            "be in metres, in the mechanism's frame)"
        )
    return {"rms_offset_m": rms, "mean_offset_m": mean, "scale": scale}
