"""The one switch between compiled and interpreted numeric kernels.

Every numeric kernel in rapm is written once, in the subset of Python and NumPy
that numba compiles, and decorated with :func:`kernel`. By default the kernels
are compiled with ``numba.njit(cache=True)``; with the environment variable
``RAPM_DISABLE_JIT=1`` they run as plain Python (the reference path, slow but
steppable in a debugger). The interpreted function of a compiled kernel stays
reachable as ``kernel_fn.py_func``, which the tests use to check that both paths
agree.

Cache: numba invalidates a cached kernel only when *its own* file changes, not when a
kernel it calls (in another file) does, which would silently run stale physics after
an edit or an upgrade. So unless ``NUMBA_CACHE_DIR`` is already set, the cache lives in
``$XDG_CACHE_HOME/rapm/numba/<hash>`` (default ``~/.cache``), where ``<hash>`` is a
digest of every rapm source file: any change to the package starts a fresh cache.
"""

from __future__ import annotations

import os
import sys

from ._cache import _source_digest, cache_dir  # noqa: F401  (re-exported)

JIT_ENABLED = os.environ.get("RAPM_DISABLE_JIT", "").strip() in ("", "0", "false", "False")


if JIT_ENABLED:
    if "NUMBA_CACHE_DIR" not in os.environ:
        os.environ["NUMBA_CACHE_DIR"] = cache_dir()
        if "numba" in sys.modules:  # imported before rapm: make it see the new setting
            sys.modules["numba"].core.config.reload_config()
    import numba

    def kernel(fn):
        """Compile ``fn`` with numba (cached on disk, no Python objects, GIL released)."""
        return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)

    def inline_kernel(fn):
        """:func:`kernel`, and inlined into its compiled callers (numba IR inlining): for
        the small scalar kernels of the inner loops, where a call would cost more than
        the body (argument passing, array reference counting)."""
        return numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")(fn)

    def parallel_kernel(fn):
        """Compile ``fn`` with numba, with ``prange`` loops run on all cores."""
        return numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")(fn)

    prange = numba.prange
else:  # pragma: no cover - exercised by the RAPM_DISABLE_JIT test run

    def kernel(fn):
        fn.py_func = fn
        return fn

    inline_kernel = kernel
    parallel_kernel = kernel
    prange = range
