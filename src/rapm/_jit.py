"""The one switch between compiled and interpreted numeric kernels.

Every numeric kernel in rapm is written once, in the subset of Python and NumPy
that numba compiles, and decorated with :func:`kernel`. By default the kernels
are compiled with ``numba.njit(cache=True)``; with the environment variable
``RAPM_DISABLE_JIT=1`` they run as plain Python (the reference path, slow but
steppable in a debugger). The interpreted function of a compiled kernel stays
reachable as ``kernel_fn.py_func``, which the tests use to check that both paths
agree.
"""

from __future__ import annotations

import os

JIT_ENABLED = os.environ.get("RAPM_DISABLE_JIT", "").strip() in ("", "0", "false", "False")

if JIT_ENABLED:
    import numba

    def kernel(fn):
        """Compile ``fn`` with numba (cached on disk, no Python objects, GIL released)."""
        return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)

    def parallel_kernel(fn):
        """Compile ``fn`` with numba, with ``prange`` loops run on all cores."""
        return numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")(fn)

    prange = numba.prange
else:  # pragma: no cover - exercised by the RAPM_DISABLE_JIT test run

    def kernel(fn):
        fn.py_func = fn
        return fn

    parallel_kernel = kernel
    prange = range
