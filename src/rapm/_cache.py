"""Where compiled kernels are cached, and whether that cache is still empty (standard
library only: the CLI asks before anything imports numba).

The cache lives in ``$XDG_CACHE_HOME/rapm/numba/<hash>`` (default ``~/.cache``), where
``<hash>`` is a digest of every rapm source file (see :mod:`rapm._jit`), unless
``NUMBA_CACHE_DIR`` is set.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def _source_digest() -> str:
    h = hashlib.sha256()
    root = Path(__file__).resolve().parent
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> str:
    """Where compiled kernels are cached (see the module docstring)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "rapm", "numba", _source_digest())


def cache_is_cold() -> bool:
    """True when kernels will be compiled rather than loaded: compilation enabled and no
    compiled kernel (numba index file) in the cache directory in use yet."""
    if os.environ.get("RAPM_DISABLE_JIT", "").strip() not in ("", "0", "false", "False"):
        return False
    folder = os.environ.get("NUMBA_CACHE_DIR") or cache_dir()
    if not os.path.isdir(folder):
        return True
    for _, _, files in os.walk(folder):
        if any(f.endswith(".nbi") for f in files):
            return False
    return True
