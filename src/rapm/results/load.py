"""Reading a results folder back: the runs of ``results.npz`` as :class:`RunResult`.

``results.npz`` (written by ``rapm reproduce`` and ``rapm simulate``,
:func:`.output.write_npz`) holds, for each run ``NAME`` (a controller's name, e.g.
``apd``, ``coordination_pinv``), the arrays ``NAME/FIELD`` for every ``FIELD`` of
:data:`rapm.simulation.result.SERIES` (one row per sample; documented in
docs/results.md), ``NAME/stable`` (a 0-d bool), and ``settings_json`` (a 0-d string:
the JSON of the command's settings: mechanism, trajectory, sample time, title...);
and, since the law interface, ``NAME/signal/SIGNAL`` (the controller's signals, one row
per sample), ``NAME/signal_units_json`` and ``NAME/style_json`` (its label and colour).
"""

from __future__ import annotations

import json
import zipfile
import zlib
from pathlib import Path

import numpy as np

from ..errors import RapmError
from ..simulation.result import SERIES, RunResult


class ResultsFolderError(RapmError, ValueError):
    """A results folder that lacks, or has a broken, file asked for."""


def _json(data, key) -> dict:
    return json.loads(str(data[key])) if key in data.files else {}


#: What a damaged ``.npz`` raises on the way in: cut short (``EOFError``, a bad zip
#: directory), a corrupted member (a CRC or deflate error), not an array file.
BROKEN = (KeyError, ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error)


def load_runs(path) -> tuple[dict[str, RunResult], dict]:
    """``(runs, settings)`` of ``DIR/results.npz`` (or of an ``.npz`` file). A folder
    with a ``MANIFEST.json`` is checked against it first (a ``results.npz`` changed or
    replaced since it was written is refused); an empty, truncated or corrupted file is
    a :class:`ResultsFolderError`, one line."""
    from .resultset import verify_listed

    p = Path(path)
    f = p / "results.npz" if p.is_dir() else p
    if not f.is_file():
        raise ResultsFolderError(
            f"{path}: no results.npz (written by rapm reproduce and rapm simulate)"
        )
    verify_listed(f.parent, [f.name])
    if f.stat().st_size == 0:
        raise ResultsFolderError(f"{f}: is empty (0 bytes), not a rapm results.npz")
    try:
        data = np.load(f, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):  # a bare .npy array
            raise ValueError("an array file, not an archive of runs")
        with data:
            return _read(data, f)
    except ResultsFolderError:
        raise
    except BROKEN as exc:
        raise ResultsFolderError(
            f"{f}: not a readable rapm results.npz ({type(exc).__name__}: {exc})"
        ) from None


def _read(data, f) -> tuple[dict[str, RunResult], dict]:
    settings = json.loads(str(data["settings_json"])) if "settings_json" in data else {}
    names = []
    for k in data.files:
        name, _, field = k.rpartition("/")
        if field == "stable" and name not in names:
            names.append(name)
    runs = {}
    for name in names:
        arrays = {k: np.asarray(data[f"{name}/{k}"]) for k in SERIES}
        t = arrays["t"]
        prefix = f"{name}/signal/"
        signals = {
            k[len(prefix) :]: np.asarray(data[k]) for k in data.files if k.startswith(prefix)
        }
        units = _json(data, f"{name}/signal_units_json")
        style = _json(data, f"{name}/style_json")
        runs[name] = RunResult(
            controller=name,
            stable=bool(data[f"{name}/stable"]),
            sample_time=float(settings.get("sample_time") or (t[1] - t[0])),
            signals=signals,
            signal_units=units,
            label=style.get("label", ""),
            color=style.get("color", ""),
            **{k: v for k, v in arrays.items() if k not in ("e_a", "eps_a", "e_task")},
        )
    if not runs:
        raise ResultsFolderError(f"{f}: holds no run")
    return runs, settings
