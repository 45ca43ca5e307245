"""Where compiled kernels are cached, and who is told when numba compiles (standard
library only: the CLI sets the reporter before anything imports numba).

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


# ------------------------------------------------------- announcing compilation
#: The process's compile reporter (None: silent), set by the CLI; see
#: :func:`set_compile_reporter`.
_reporter = None


def set_compile_reporter(fn) -> None:
    """Have ``fn(event, what, seconds)`` called around every compilation that numba
    actually does in this process (a kernel neither compiled in memory nor found in the
    on-disk cache): ``fn("start", what, 0.0)`` before it starts and ``fn("end", what,
    seconds)`` after it [s, wall] (``"failed"`` if it raised), for the outermost kernel
    being compiled only (its callees compile inside it). ``what`` names it (e.g. "the
    closed loop for coordination on the rigid plant (bs3)", see
    :func:`rapm._jit.describe`), or is None for a kernel without a description (the
    setup's helpers). ``None`` switches reporting off.

    The numerics never print: the engine only labels what it compiles; what is said,
    and where, is the reporter's (the CLI prints on stderr)."""
    global _reporter
    _reporter = fn


def compile_reporter():
    """The reporter set by :func:`set_compile_reporter`, or None."""
    return _reporter
