"""Per-run results as one table: a Parquet file (pyarrow) that loads into pandas.

One row per run, with every setting that made it, its seed, its verdicts and its
metrics (columns documented in docs/results.md):

- settings: ``index`` (the run's position in its batch), ``mechanism``, ``model``,
  ``plant``, ``engine``, ``sample_time`` [s], ``duration`` [s], ``substeps``,
  ``max_task_error`` [m], ``seed``, ``controller`` (the kind), ``scenario`` (its
  name); ``trajectory`` (its kind) and ``trajectory.<parameter>``;
  ``controller.<option>`` for each controller option; ``scenario.<field>`` for each
  scenario magnitude. A point parameter ``[x, y]`` becomes ``<name>_1``, ``<name>_2``.
- verdicts: ``stable`` (bool), ``failure`` (why a run stopped or could not run; ""
  for a stable run), ``error`` (the traceback of a run that raised; "" otherwise).
- metrics: the keys of :func:`rapm.simulation.result.metrics` over ``t >= after``
  (``window_start_s``); a per-joint list ``m`` becomes ``m_1 .. m_n``.
- extra columns a caller adds (``rapm sweep``: ``cell`` and the sweep's per-run
  scalars such as ``mean_rms_tracking_error_rad``).

The file's schema metadata holds, under ``b"rapm"``, a JSON document with the
command's settings and provenance; :func:`load_results` puts it into
``DataFrame.attrs["rapm"]``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from ..errors import RapmError
from .output import _clean, atomic_write_bytes

TABLE = "runs.parquet"

_SETTING_KEYS = (
    "mechanism",
    "model",
    "plant",
    "engine",
    "sample_time",
    "duration",
    "substeps",
    "max_task_error",
    "seed",
)


class ResultsError(RapmError, ValueError):
    """A results folder without the table asked for."""


def _scalar(v):
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    if hasattr(v, "item"):
        return v.item()
    return str(v)


def _flatten(prefix: str, value, row: dict) -> None:
    """``value`` into ``row``: a list as ``prefix_1..n``, a number/str as is."""
    if isinstance(value, (list, tuple)) or (hasattr(value, "ndim") and value.ndim == 1):
        for k, v in enumerate(value):
            row[f"{prefix}_{k + 1}"] = _scalar(v)
    elif isinstance(value, Mapping):
        row[prefix] = json.dumps(_clean(value))
    else:
        v = _scalar(value)
        row[prefix] = None if isinstance(v, float) and not math.isfinite(v) else v


def run_row(settings: Mapping, record: Mapping, extra: Mapping | None = None) -> dict:
    """One table row from an experiment's ``settings()`` dict and its metrics record."""
    row: dict = {"index": record.get("index")}
    for k in _SETTING_KEYS:
        _flatten(k, settings.get(k), row)
    row["controller"] = settings.get("controller")
    sc = dict(settings.get("scenario") or {})
    row["scenario"] = sc.pop("name", None)
    traj = dict(settings.get("trajectory") or {})
    row["trajectory"] = traj.pop("kind", None)
    for k, v in traj.items():
        _flatten(f"trajectory.{k}", v, row)
    for k, v in (settings.get("controller_options") or {}).items():
        _flatten(f"controller.{k}", v, row)
    for k, v in sc.items():
        _flatten(f"scenario.{k}", v, row)
    row["stable"] = bool(record.get("stable"))
    row["failure"] = record.get("failure") or ""
    row["error"] = record.get("error") or ""
    for k, v in record.items():
        if k in ("index", "seed", "stable", "failure", "error", "result", "note"):
            continue
        _flatten(k, v, row)
    for k, v in (extra or {}).items():
        _flatten(k, v, row)
    return row


def runs_frame(settings: Sequence[Mapping], records: Sequence[Mapping], extra=None):
    """The table (a :class:`pandas.DataFrame`) of runs with these ``settings`` dicts
    (``Experiment.settings()``) and metrics ``records``; ``extra`` optional per-row
    dicts of additional columns."""
    import pandas as pd

    if len(settings) != len(records):
        raise ResultsError(f"{len(settings)} settings for {len(records)} records")
    extra = extra or [None] * len(records)
    rows = [run_row(s, r, x) for s, r, x in zip(settings, records, extra, strict=True)]
    df = pd.DataFrame(rows)
    for c in df.columns:  # a column of ints and floats is float; all-None stays object
        if df[c].dtype == object and df[c].map(lambda v: isinstance(v, (int, float))).all():
            df[c] = df[c].astype(float)
    return df


def write_table(path, df, metadata: Mapping | None = None) -> None:
    """Write ``df`` to the Parquet file ``path`` atomically, ``metadata`` (JSON) in its
    schema under ``b"rapm"``."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta[b"rapm"] = json.dumps(_clean(dict(metadata or {}))).encode()
    table = table.replace_schema_metadata(meta)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    atomic_write_bytes(Path(path), sink.getvalue().to_pybytes())


def write_runs(path, experiments, records, metadata=None, extra=None) -> None:
    """:func:`write_table` of the runs of a batch: ``experiments`` (:class:`~.run.
    Experiment` objects or their ``settings()`` dicts) and their metrics ``records``
    (what :func:`.batch.run_batch` returns)."""
    settings = [e if isinstance(e, Mapping) else e.settings() for e in experiments]
    write_table(path, runs_frame(settings, records, extra), metadata)


def load_results(path):
    """The per-run table of a results folder (``DIR/runs.parquet``) or of a Parquet
    file, as a :class:`pandas.DataFrame`; ``df.attrs["rapm"]`` holds the settings and
    provenance the command recorded."""
    import pandas as pd
    import pyarrow.parquet as pq

    p = Path(path)
    f = p / TABLE if p.is_dir() else p
    if not f.is_file():
        raise ResultsError(
            f"{path}: no {TABLE} (written by rapm sweep, simulate and reproduce; "
            "give a results folder or a .parquet file)"
        )
    table = pq.read_table(f)
    df = table.to_pandas()
    raw = (table.schema.metadata or {}).get(b"rapm")
    df.attrs["rapm"] = json.loads(raw) if raw else {}
    if not isinstance(df, pd.DataFrame):  # pragma: no cover
        raise ResultsError(f"{f}: not a table")
    return df
