"""Writing results: atomically, with the settings, version and seed that made them.

Each file is written to a temporary name in the same folder and renamed into place,
so an interrupted run never leaves a half-written file under the final name;
``metrics.json`` is written last and marks a complete result set.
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


def _clean(x):
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, (np.floating, float)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def write_json(path: str | Path, obj) -> None:
    atomic_write_text(path, json.dumps(_clean(obj), indent=2, allow_nan=False) + "\n")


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


class ResultDir:
    """Collects a result set in a hidden temporary folder inside ``out`` and moves every
    file into ``out`` on :meth:`commit`, ``metrics.json`` last; on an exception the
    temporary folder is removed and ``out`` keeps no partial file."""

    def __init__(self, out):
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.tmp = Path(tempfile.mkdtemp(prefix=".partial-", dir=self.out))

    def path(self, name: str) -> Path:
        return self.tmp / name

    def commit(self) -> list[str]:
        names = sorted(p.name for p in self.tmp.iterdir())
        names.sort(key=lambda n: n == "metrics.json")
        for name in names:
            os.replace(self.tmp / name, self.out / name)
        self.tmp.rmdir()
        return names

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            for p in self.tmp.iterdir():
                p.unlink()
            self.tmp.rmdir()
        return False
