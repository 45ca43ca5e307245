"""Writing results: atomically, with the settings, version and seed that made them.

A single file is written to a temporary name in its folder and renamed into place
(:func:`atomic_write_bytes`). A result set (a folder of files) is written through
:class:`ResultDir` (:mod:`rapm.results.resultset`): staged in a hidden sibling
folder, marked complete by ``MANIFEST.json`` written last, and switched into place in
one step, under a lock that refuses a second writer. JSON never holds NaN or
Infinity: :func:`write_json` writes non-finite floats as ``null`` and refuses complex
numbers and unknown objects.
"""

from __future__ import annotations

import io
import json
import os
import platform
import tempfile
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import ParameterError
from .resultset import ResultDir, verify_result_set

__all__ = [
    "ResultDir",
    "atomic_write_bytes",
    "atomic_write_text",
    "json_text",
    "provenance",
    "verify_result_set",
    "write_json",
    "write_npz",
]


def provenance() -> dict:
    import numba
    import scipy

    return {
        "rapm_version": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "numba": numba.__version__,
        "machine": platform.machine(),
    }


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def _clean(x, where: str = "$"):
    """``x`` with numpy scalars and arrays as Python values and non-finite floats as
    None; a :class:`ParameterError` naming the key path for complex numbers and for
    objects JSON cannot hold."""
    if isinstance(x, dict):
        return {str(k): _clean(v, f"{where}.{k}") for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v, f"{where}[{i}]") for i, v in enumerate(x)]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist(), where)
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (np.floating, float)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (complex, np.complexfloating)):
        raise ParameterError(where, x, "is complex; results must be real numbers")
    if x is None or isinstance(x, str):
        return x
    if isinstance(x, Path):
        return str(x)
    raise ParameterError(where, x, f"cannot be written as JSON ({type(x).__name__})")


def json_text(obj) -> str:
    """The JSON text :func:`write_json` writes (never NaN or Infinity)."""
    return json.dumps(_clean(obj), indent=2, allow_nan=False) + "\n"


def write_json(path: str | Path, obj) -> None:
    atomic_write_text(path, json_text(obj))


def write_npz(path: str | Path, runs: dict, settings: dict) -> None:
    arrays = {}
    for name, r in runs.items():
        for k, v in r.arrays().items():
            arrays[f"{name}/{k}"] = v
        for k, v in getattr(r, "signals", {}).items():  # the controller's own signals
            arrays[f"{name}/signal/{k}"] = np.asarray(v)
        arrays[f"{name}/stable"] = np.array(r.stable)
        arrays[f"{name}/signal_units_json"] = np.array(json.dumps(getattr(r, "signal_units", {})))
        style = {"label": getattr(r, "label", ""), "color": getattr(r, "color", "")}
        arrays[f"{name}/style_json"] = np.array(json.dumps(style))
    arrays["settings_json"] = np.array(json.dumps(_clean(settings)))
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())
