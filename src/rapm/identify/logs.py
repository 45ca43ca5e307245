"""Measurement logs ``(t, qa, tau)``: reading, validating and writing.

A log is a CSV file whose header is exactly ``t,qa1,...,qan,tau1,...,taun`` (in any
order; seconds, radians, N m), one sample per row, or an NPZ archive with 1-D arrays
of those names. Columns whose names start with ``rt_`` are annotations and ignored
(``rapm run`` logs its timing there, see docs/hardware.md). Every problem is reported
with the column, row or joint it concerns:
rows are numbered from 1 for the first data row (file line = row + 1 in a CSV).
"""

from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputFileError, RapmError
from ..files import read_bytes

#: Relative deviation of a sample interval from the median one that is refused.
DEFAULT_DT_TOLERANCE = 0.01


class LogError(RapmError, ValueError):
    """A measurement log is unreadable, malformed or cannot support identification."""


@dataclass(frozen=True)
class Log:
    """A validated log: ``t`` (N,) [s], ``qa`` (N, n) [rad], ``tau`` (N, n) [N m]."""

    t: np.ndarray
    qa: np.ndarray
    tau: np.ndarray
    source: str = "<memory>"

    @property
    def n(self) -> int:
        return self.qa.shape[1]

    @property
    def dt(self) -> float:
        return float(np.median(np.diff(self.t)))

    def __len__(self) -> int:
        return self.t.shape[0]


def column_names(n: int) -> list[str]:
    return ["t"] + [f"qa{i + 1}" for i in range(n)] + [f"tau{i + 1}" for i in range(n)]


#: Columns with this prefix are annotations (e.g. a real-time runner's timing), ignored.
ANNOTATION_PREFIX = "rt_"


def _check_columns(names: list[str], n: int | None, where: str) -> int:
    seen = set()
    for c in names:
        if c in seen:
            raise LogError(f"{where}: column '{c}' appears twice")
        seen.add(c)
    names = [c for c in names if not c.startswith(ANNOTATION_PREFIX)]
    seen = set(names)
    pat = re.compile(r"^(t|qa[1-9][0-9]*|tau[1-9][0-9]*)$")
    unknown = [c for c in names if not pat.match(c)]
    if n is None:
        n = sum(1 for c in names if c.startswith("qa") and pat.match(c))
    expected = column_names(n)
    if unknown:
        raise LogError(
            f"{where}: unknown column '{unknown[0]}' (the header must be "
            f"{','.join(expected)}; names are case-sensitive)"
        )
    missing = [c for c in expected if c not in seen]
    if missing:
        raise LogError(
            f"{where}: missing column '{missing[0]}'"
            + (f" (and {', '.join(missing[1:])})" if missing[1:] else "")
            + f"; the header must be {','.join(expected)} for {n} joints"
        )
    extra = [c for c in names if c not in expected]
    if extra:
        raise LogError(
            f"{where}: column '{extra[0]}' does not belong to a {n}-joint mechanism "
            f"(expected {','.join(expected)})"
        )
    return n


def _looks_complex(s: str) -> bool:
    try:
        complex(s)
    except ValueError:
        return False
    return True


def _real(name: str, x, source: str) -> np.ndarray:
    try:
        a = np.asarray(x)
    except (ValueError, TypeError):
        raise LogError(f"{source}: {name} is not an array of numbers (ragged?)") from None
    if a.dtype.kind == "c":
        raise LogError(f"{source}: {name} is complex; a log holds real numbers")
    if a.dtype.kind not in "iuf":
        raise LogError(f"{source}: {name} is not numeric (dtype {a.dtype})")
    return a.astype(float)


def read_log(path: str | Path, n: int | None = None, **validate_kw) -> Log:
    """Read and validate a CSV or NPZ log; ``n`` = the mechanism's number of joints."""
    try:
        raw = read_bytes(path, "--log")
    except InputFileError as exc:
        raise LogError(str(exc)) from None
    path = Path(path)
    where = str(path)
    if path.suffix.lower() == ".npz":
        try:
            with np.load(io.BytesIO(raw), allow_pickle=False) as z:
                data = {k: np.asarray(z[k]) for k in z.files}
        except Exception as exc:
            msg = " ".join(str(exc).split())[:120]
            raise LogError(f"{where}: not a readable NPZ archive ({msg})") from None
        names = list(data)
        n = _check_columns(names, n, where)
        cols = {}
        for c in column_names(n):
            a = data[c]
            if a.ndim != 1:
                raise LogError(f"{where}: array '{c}' must be 1-D, has shape {a.shape}")
            if a.dtype.kind == "c":
                raise LogError(f"{where}: array '{c}' is complex; a log holds real numbers")
            if a.dtype.kind not in "iuf":
                raise LogError(f"{where}: array '{c}' is not numeric (dtype {a.dtype})")
            try:
                cols[c] = a.astype(float)
            except (TypeError, ValueError):
                raise LogError(f"{where}: array '{c}' is not numeric") from None
        lengths = {c: a.shape[0] for c, a in cols.items()}
        if len(set(lengths.values())) > 1:
            raise LogError(f"{where}: arrays differ in length: {lengths}")
    else:
        if b"\x00" in raw:
            raise LogError(f"{where}: binary file (NUL bytes), expected a CSV text log")
        try:
            text = raw.decode("utf-8").removeprefix("\ufeff")
        except UnicodeDecodeError as exc:
            raise LogError(
                f"{where}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})"
            ) from None
        with io.StringIO(text, newline="") as fh:
            reader = csv.reader(fh)
            try:
                header = next(reader)
            except StopIteration:
                raise LogError(f"{where}: empty file (expected a header line)") from None
            names = [h.strip() for h in header]
            n = _check_columns(names, n, where)
            idx = [names.index(c) for c in column_names(n)]
            rows = []
            for r, line in enumerate(reader, start=1):
                if not line or all(not s.strip() for s in line):
                    continue
                if len(line) != len(names):
                    raise LogError(
                        f"{where}: row {r} (line {r + 1}) has {len(line)} fields, "
                        f"the header has {len(names)}"
                    )
                vals = []
                for j in idx:
                    s = line[j].strip()
                    try:
                        vals.append(float(s))
                    except ValueError:
                        kind = "a complex number" if _looks_complex(s) else "not a number"
                        raise LogError(
                            f"{where}: row {r} (line {r + 1}), column '{names[j]}': "
                            f"{s[:40]!r} is {kind}"
                        ) from None
                rows.append(vals)
        arr = np.array(rows, dtype=float).reshape(len(rows), 2 * n + 1)
        cols = {c: arr[:, k] for k, c in enumerate(column_names(n))}
    t = cols["t"]
    qa = np.column_stack([cols[f"qa{i + 1}"] for i in range(n)]) if len(t) else np.zeros((0, n))
    tau = np.column_stack([cols[f"tau{i + 1}"] for i in range(n)]) if len(t) else np.zeros((0, n))
    return validate_log(t, qa, tau, source=where, **validate_kw)


def validate_log(
    t,
    qa,
    tau,
    source: str = "<memory>",
    min_samples: int = 100,
    dt_tolerance: float = DEFAULT_DT_TOLERANCE,
) -> Log:
    """Check a log and return it as a :class:`Log`, or raise :class:`LogError`.

    Refused: non-finite values (naming the row and column), fewer than
    ``min_samples`` rows, time stamps that do not increase, and sample intervals
    deviating from the median by more than ``dt_tolerance`` (relative): the filters
    need uniform sampling, so resample an irregular log first.
    """
    t = _real("t", t, source).reshape(-1)
    qa = _real("qa", qa, source)
    tau = _real("tau", tau, source)
    N = t.shape[0]
    if qa.ndim != 2 or tau.shape != qa.shape or qa.shape[0] != N:
        raise LogError(
            f"{source}: t {t.shape}, qa {qa.shape} and tau {tau.shape} must be (N,), (N, n), (N, n)"
        )
    n = qa.shape[1]
    names = column_names(n)
    block = np.column_stack([t, qa, tau]) if N else np.zeros((0, 2 * n + 1))
    bad = ~np.isfinite(block)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        count = int(bad.any(axis=1).sum())
        raise LogError(
            f"{source}: row {r + 1}, column '{names[c]}' is {block[r, c]} "
            f"({count} row(s) with NaN/inf values in all); remove or repair them"
        )
    if N < min_samples:
        raise LogError(
            f"{source}: too few samples: {N} rows, identification needs at least {min_samples}"
        )
    d = np.diff(t)
    nz = np.flatnonzero(d <= 0)
    if nz.size:
        r = int(nz[0]) + 2
        raise LogError(
            f"{source}: column 't' does not increase at row {r}: t = {t[r - 1]!r} s after "
            f"t = {t[r - 2]!r} s at row {r - 1}"
        )
    med = float(np.median(d))
    dev = np.abs(d - med) / med
    irr = np.flatnonzero(dev > dt_tolerance)
    if irr.size:
        r = int(irr[0]) + 2
        raise LogError(
            f"{source}: irregular time stamps in column 't': the interval before row {r} is "
            f"{d[r - 2]:.6g} s, the median interval is {med:.6g} s ({irr.size} interval(s) off "
            f"by more than {100 * dt_tolerance:g}%); the filters need uniform sampling, "
            "resample the log first"
        )
    return Log(t.copy(), qa.copy(), tau.copy(), source)


def write_log(path: str | Path, t, qa, tau) -> Path:
    """Write a log as CSV (``.csv``) or NPZ (``.npz``) with the standard column names."""
    path = Path(path)
    qa = np.asarray(qa, dtype=float)
    tau = np.asarray(tau, dtype=float)
    n = qa.shape[1]
    names = column_names(n)
    block = np.column_stack([np.asarray(t, dtype=float), qa, tau])
    if path.suffix.lower() == ".npz":
        np.savez(path, **{c: block[:, k] for k, c in enumerate(names)})
    else:
        np.savetxt(path, block, delimiter=",", header=",".join(names), comments="", fmt="%.17g")
    return path
