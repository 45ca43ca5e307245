"""Bounded work: estimate a command's time and memory from its arguments, refuse the
absurd before starting.

The estimates are deliberately simple and stated (they are estimates, measured on the
benchmark machine of BENCHMARKS.md, not guarantees): a closed-loop sample costs
:data:`SECONDS_PER_SAMPLE` of one core (the compiled rigid loop at 10 RK4 substeps,
scaled by the substeps; the Python loop; MuJoCo), a run a fixed
:data:`SECONDS_PER_RUN` of setup, runs share the machine's cores; a run held in
memory keeps :data:`BYTES_PER_SAMPLE_PER_JOINT` per sample and joint plus a fixed part,
and every experiment record of a batch :data:`BYTES_PER_RECORD`.

A command whose estimate exceeds the limits is refused with :class:`WorkLimitError`
before any work. The limits are :data:`DEFAULT_MAX_SECONDS` (one hour) and
:data:`DEFAULT_MAX_MEMORY` (4 GiB); raise them with the environment variables
``RAPM_MAX_SECONDS`` and ``RAPM_MAX_MEMORY_GB`` or the CLI's ``rapm --max-seconds S
--max-memory GB COMMAND ...``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from ..errors import ParameterError, WorkLimitError

DEFAULT_MAX_SECONDS = 3600.0
DEFAULT_MAX_MEMORY = 4 * 1024**3
ENV_SECONDS = "RAPM_MAX_SECONDS"
ENV_MEMORY = "RAPM_MAX_MEMORY_GB"

#: One core's time per closed-loop sample [s], by engine/plant (estimates, see above).
SECONDS_PER_SAMPLE = {"fast": 10e-6, "python": 50e-6, "mujoco": 700e-6}
SECONDS_PER_RUN = 2e-3
#: One core's time per sample of the trajectory check (workspace and singularities),
#: done when the experiment is loaded and again when it is built.
CHECK_SECONDS_PER_SAMPLE = 2e-6
#: Memory of a run's series: per sample, (12 + 4 n) floats of 8 bytes, doubled for
#: the loop's working arrays.
BYTES_PER_SAMPLE_PER_JOINT = 64
BYTES_PER_SAMPLE_FIXED = 192
BYTES_PER_RECORD = 4096

HOW = (
    f"raise the limit with {ENV_SECONDS}=S / {ENV_MEMORY}=GB or "
    "`rapm --max-seconds S --max-memory GB COMMAND ...` if you mean it"
)


def _env_limit(name: str, default: float, scale: float) -> float:
    text = os.environ.get(name)
    if text is None or not text.strip():
        return default
    try:
        v = float(text)
    except ValueError:
        raise ParameterError(name, text, "must be a number > 0") from None
    if not (math.isfinite(v) and v > 0):
        raise ParameterError(name, text, "must be a finite number > 0")
    return v * scale


def limits() -> tuple[float, float]:
    """``(max_seconds, max_bytes)`` in force (the environment, else the defaults)."""
    return (
        _env_limit(ENV_SECONDS, DEFAULT_MAX_SECONDS, 1.0),
        _env_limit(ENV_MEMORY, DEFAULT_MAX_MEMORY, 1024**3),
    )


def _fmt_seconds(s: float) -> str:
    if s < 120:
        return f"{s:.3g} s"
    if s < 7200:
        return f"{s / 60:.3g} min"
    if s < 2 * 86400:
        return f"{s / 3600:.3g} h"
    return f"{s / 86400:.3g} days"


def _fmt_bytes(b: float) -> str:
    for unit, size in (("TiB", 1024**4), ("GiB", 1024**3), ("MiB", 1024**2)):
        if b >= size:
            return f"{b / size:.3g} {unit}"
    return f"{b / 1024:.3g} KiB"


@dataclass(frozen=True)
class Estimate:
    """What a command will cost: ``seconds`` of wall time, ``bytes`` of memory."""

    seconds: float
    bytes: float

    def __add__(self, other: Estimate) -> Estimate:
        return Estimate(self.seconds + other.seconds, max(self.bytes, other.bytes))


def cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def samples(duration: float, sample_time: float) -> int:
    """Samples of one run (``duration / sample_time + 1``), computed without overflow."""
    return math.floor(min(duration / sample_time, 1e18)) + 1


#: Cost of a default ``bs3`` sample in RK4 substeps of the same work (measured on the
#: paper run: 10.3 ms against 15.9 ms per run for RK4 with 10 substeps, an estimate).
BS3_AS_RK4_SUBSTEPS = 6


def _rk4_equivalent(exp) -> int:
    """The experiment's plant work in RK4 substeps per sample (an estimate)."""
    integrator = getattr(exp, "integrator", "rk4")
    if integrator in ("rk4", "semi_implicit"):
        return exp.steps_per_sample
    return BS3_AS_RK4_SUBSTEPS


def runs_estimate(
    n_runs: int,
    n_samples: int,
    n_joints: int = 3,
    engine: str = "fast",
    substeps: int = 10,
    kept: int = 1,
    workers: int | None = None,
    records: int = 0,
) -> Estimate:
    """``n_runs`` runs of ``n_samples`` samples each; ``kept`` of them held in memory at
    once, ``records`` experiment records listed up front; on ``workers`` cores."""
    per = SECONDS_PER_SAMPLE.get(engine, SECONDS_PER_SAMPLE["python"])
    if engine == "fast":
        per *= max(1, substeps) / 10
    w = min(workers or cores(), max(1, n_runs))
    seconds = n_runs * (n_samples * per + SECONDS_PER_RUN) / w
    per_run = n_samples * (BYTES_PER_SAMPLE_FIXED + BYTES_PER_SAMPLE_PER_JOINT * n_joints)
    memory = max(kept, min(w, n_runs)) * per_run + records * BYTES_PER_RECORD
    return Estimate(seconds, memory)


def check(field: str, value, estimate: Estimate) -> Estimate:
    """Refuse ``estimate`` if it exceeds :func:`limits`; ``field = value`` is the argument
    that makes it so large (named in the one-line message)."""
    max_s, max_b = limits()
    if not estimate.bytes <= max_b:
        raise WorkLimitError(
            field, value, "memory", _fmt_bytes(estimate.bytes), _fmt_bytes(max_b), HOW
        )
    if not estimate.seconds <= max_s:
        raise WorkLimitError(
            field, value, "time", _fmt_seconds(estimate.seconds), _fmt_seconds(max_s), HOW
        )
    return estimate


def check_experiment_work(
    exp,
    n_runs: int = 1,
    field: str | None = None,
    value=None,
    records: int | None = None,
    workers: int | None = None,
) -> Estimate:
    """The work of ``n_runs`` runs of the experiment record ``exp`` (``records`` of
    them listed up front, default all), checked."""
    T = exp.duration if exp.duration is not None else exp.trajectory.duration
    n = samples(T, exp.sample_time)
    engine = "mujoco" if exp.plant == "mujoco" else exp.engine
    est = runs_estimate(
        n_runs,
        n,
        engine=engine,
        substeps=_rk4_equivalent(exp),
        records=n_runs if records is None else records,
        workers=workers,
    )
    n_check = samples(exp.trajectory.duration, exp.sample_time)
    est = Estimate(est.seconds + 2 * n_check * CHECK_SECONDS_PER_SAMPLE, est.bytes)
    if field is None:
        field, value = (
            "experiment.duration / experiment.sample_time",
            f"{T:g} s / {exp.sample_time:g} s",
        )
    return check(field, value, est)


#: One frame of ``rapm animate`` at 100 dpi: its drawing [s] per column of the figure
#: (matplotlib's Agg, an estimate), and its encoded size [bytes] (an HTML player keeps
#: every frame, base64, in memory); both scale with the pixels, (dpi / 100)².
SECONDS_PER_FRAME = 0.02
BYTES_PER_FRAME = 256 * 1024


def frames_estimate(
    frames: int, columns: int = 1, dpi: float = 100.0, kept: bool = True
) -> Estimate:
    """Drawing and encoding ``frames`` frames of ``columns`` runs at ``dpi``; ``kept``:
    the writer holds every frame until the end (HTML, GIF), else one at a time (MP4)."""
    scale = (float(dpi) / 100.0) ** 2 * max(1, columns)
    held = frames if kept else 1
    return Estimate(frames * SECONDS_PER_FRAME * scale, held * BYTES_PER_FRAME * scale)
