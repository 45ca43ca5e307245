"""The one switch between compiled and interpreted numeric kernels.

Every numeric kernel in rapm is written once, in the subset of Python and NumPy
that numba compiles, and decorated with :func:`kernel`. By default the kernels
are compiled with ``numba.njit(cache=True)``; with the environment variable
``RAPM_DISABLE_JIT=1`` they run as plain Python (the reference path, slow but
steppable in a debugger). The interpreted function of a compiled kernel stays
reachable as ``kernel_fn.py_func``, which the tests use to check that both paths
agree.

Specialisation: :func:`specialize` makes a copy of a *template* function (the closed
loop, the controller step) whose global names are bound to other kernels -- a law's
step, a plant's integrator -- and compiles it like any kernel. Numba inlines and caches
calls of global kernels, but not of kernels passed as arguments (those are neither
cacheable nor inlined), so this is how one loop written once serves every law and
plant at compiled speed. Each specialisation has its own cache entry, named by a digest
of what was bound (and of the bound kernels' source files).

Announcing compilation: numba fires a ``numba:compile`` event exactly when it compiles
(after finding neither a compiled overload in memory nor an entry in the on-disk cache);
a listener registered here forwards the outermost such compilation of each thread to the
reporter that :func:`rapm._cache.set_compile_reporter` installed (the CLI's), named by
:func:`describe` where the engine labelled the kernel. Nothing is reported on a cached
run, and nothing prints unless a reporter is set.

Cache: numba invalidates a cached kernel only when *its own* file changes, not when a
kernel it calls (in another file) does, which would silently run stale physics after
an edit or an upgrade. So unless ``NUMBA_CACHE_DIR`` is already set, the cache lives in
``$XDG_CACHE_HOME/rapm/numba/<hash>`` (default ``~/.cache``), where ``<hash>`` is a
digest of every rapm source file: any change to the package starts a fresh cache.
"""

from __future__ import annotations

import hashlib
import inspect
import os
import sys
import threading
import time
import types
from pathlib import Path

from . import _cache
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

    def llvm_inline_kernel(fn):
        """:func:`kernel`, compiled once by numba and inlined by LLVM into its compiled
        callers (``forceinline``: the LLVM ``alwaysinline`` attribute). For a kernel
        called from several places of one caller (the stages of an integrator): numba IR
        inlining would type the whole body again at every call site, which made one
        integrator cost a quarter of a first run's compilation; here numba types it
        once, and LLVM still removes the call (no change to the arithmetic)."""
        return numba.njit(cache=True, nogil=True, error_model="numpy", forceinline=True)(fn)

    def parallel_kernel(fn):
        """Compile ``fn`` with numba, with ``prange`` loops run on all cores."""
        return numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")(fn)

    prange = numba.prange

    from numba.core import event as _event

    class _CompileListener(_event.Listener):
        """Forwards the outermost compilation of each thread to the reporter."""

        def __init__(self):
            self._local = threading.local()

        def on_start(self, event):
            depth = getattr(self._local, "depth", 0)
            self._local.depth = depth + 1
            if depth == 0:
                self._local.t0 = time.perf_counter()
                fn = _cache.compile_reporter()
                if fn is not None:
                    fn("start", _describe_event(event), 0.0)

        def on_end(self, event):
            self._local.depth -= 1
            if self._local.depth == 0:
                fn = _cache.compile_reporter()
                if fn is not None:
                    dt = time.perf_counter() - self._local.t0
                    # numba 0.68's Event.is_failed is inverted (True without an
                    # exception); the exception details themselves are None when none
                    failed = getattr(event, "_exc_details", None) is not None
                    fn("failed" if failed else "end", _describe_event(event), dt)

    _event.register("numba:compile", _CompileListener())
else:  # pragma: no cover - exercised by the RAPM_DISABLE_JIT test run

    def kernel(fn):
        fn.py_func = fn
        return fn

    inline_kernel = kernel
    llvm_inline_kernel = kernel
    parallel_kernel = kernel
    prange = range


_DESCRIPTIONS: dict = {}


def describe(fn, what: str):
    """Name the compiled kernel ``fn`` for the compile announcement (e.g. "the closed loop
    for coordination on the rigid plant (bs3)"); returns ``fn``. No effect on what runs."""
    if JIT_ENABLED and hasattr(fn, "py_func"):
        _DESCRIPTIONS[id(fn)] = (fn, what)  # the dispatcher kept alive with its label
    return fn


def _describe_event(event):
    d = event.data.get("dispatcher") if isinstance(event.data, dict) else None
    hit = _DESCRIPTIONS.get(id(d))
    return hit[1] if hit is not None and hit[0] is d else None


def _source_of(obj) -> bytes:
    fn = getattr(obj, "py_func", obj)
    try:
        path = inspect.getsourcefile(fn)
        return Path(path).read_bytes() if path else b""
    except (TypeError, OSError):
        return b""


def _identity(obj) -> str:
    fn = getattr(obj, "py_func", obj)
    return f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', repr(fn))}"


_SPECIALIZED: dict = {}


def specializations(template) -> list:
    """The compiled specialisations of ``template`` made in this process so far."""
    return [fn for (t, _, _), (fn, _) in _SPECIALIZED.items() if t is template]


def specialize(template, compile: bool = True, inline: bool = False, **bindings):
    """``template`` with its global names ``bindings`` rebound, compiled as a kernel.

    ``template`` is a plain Python function written in numba's subset that calls
    ``bindings``' names as globals (e.g. ``LAW``); the copy shares its code object and
    sees the template module's other globals. With ``compile=False`` (or with
    ``RAPM_DISABLE_JIT=1``) the copy runs interpreted, calling whatever the names are
    bound to: Python callables, or compiled kernels from Python. Compiled
    specialisations are memoised per process on the identity of what was bound (the
    kernels of a law or a plant: a handful per process). ``inline``: False (a kernel
    called), True (:func:`inline_kernel`: numba types it again in every caller) or
    ``"llvm"`` (:func:`llvm_inline_kernel`: typed once, inlined by LLVM).
    """
    compile = compile and JIT_ENABLED
    key = (template, inline, tuple(sorted((k, id(v)) for k, v in bindings.items())))
    if compile:
        hit = _SPECIALIZED.get(key)
        if hit is not None:
            return hit[0]
    h = hashlib.sha256(_identity(template).encode())
    for name, obj in sorted(bindings.items()):
        h.update(name.encode())
        h.update(_identity(obj).encode())
        h.update(_source_of(obj))
    g = dict(template.__globals__)
    g.update(bindings)
    fn = types.FunctionType(
        template.__code__, g, template.__name__, template.__defaults__, template.__closure__
    )
    fn.__qualname__ = f"{template.__qualname__}__{h.hexdigest()[:16]}"
    fn.__module__ = template.__module__
    fn.__doc__ = template.__doc__
    if not compile:  # cheap: a new function object each time, nothing memoised
        return fn
    fn = (llvm_inline_kernel if inline == "llvm" else inline_kernel if inline else kernel)(fn)
    _SPECIALIZED[key] = (fn, tuple(bindings.values()))  # keep the bound objects alive
    return fn
