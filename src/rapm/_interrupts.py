"""SIGINT and SIGTERM for the ``rapm`` command: one line, exit 130 or 143, nothing
half-written. Standard library only (it runs before numpy is imported).

Two phases:

* **start-up** (:func:`install_early`, from ``rapm/__init__`` when the process is the
  ``rapm`` command): while the package and the numeric stack are being imported
  nothing has been written, so a signal prints ``rapm: interrupted`` and exits at
  once (``os._exit``) instead of a ``KeyboardInterrupt`` traceback out of an import.
* **running** (:func:`handling`, around a command in :func:`rapm.cli.main.main`): the
  first signal is recorded and raised as ``KeyboardInterrupt`` in the main thread, so
  ``with`` blocks unwind and a staged result set is discarded; later signals are
  ignored so that clean-up finishes. Whatever exception then reaches the command's top
  (``KeyboardInterrupt``, or the ``SystemError`` a compiled kernel can turn it into) is
  reported as the interrupt. A watchdog ends the process :data:`GRACE_SECONDS` after
  the signal if clean-up hangs (worker threads finishing their runs, numba compiling),
  after removing what registered with :func:`at_give_up` (a staging folder and its
  lock); a result set is only ever switched into place whole.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

SIGNALS = (signal.SIGINT, signal.SIGTERM)
GRACE_SECONDS = 5.0

#: The signal received while a command runs (None: none).
received: int | None = None

#: What the watchdog runs before it ends the process (a result set's staging folder and
#: lock: :class:`rapm.results.resultset.ResultDir` registers its ``close``), so that a
#: clean-up that hangs (a worker thread in a compiled run, numba compiling) still leaves
#: neither behind.
_at_give_up: list = []


def at_give_up(fn) -> None:
    """Run ``fn()`` if the watchdog has to end the process (see :data:`_at_give_up`)."""
    _at_give_up.append(fn)


def cancel_give_up(fn) -> None:
    """Forget ``fn`` (registered with :func:`at_give_up`)."""
    try:
        _at_give_up.remove(fn)
    except ValueError:
        pass


def exit_status(signum: int) -> int:
    """128 + the signal number: 130 for SIGINT, 143 for SIGTERM."""
    return 128 + int(signum)


def _name(signum: int) -> str:
    return signal.Signals(signum).name


def _early(signum, frame):  # pragma: no cover - exercised by subprocess tests
    try:
        os.write(2, f"rapm: interrupted ({_name(signum)}) while starting\n".encode())
    finally:
        os._exit(exit_status(signum))


def is_cli_process() -> bool:
    """Whether this process is the ``rapm`` command (console script or ``-m``)."""
    argv0 = os.path.basename(sys.argv[0]) if sys.argv else ""
    if argv0 == "rapm":
        return True
    orig = getattr(sys, "orig_argv", [])
    if "-m" in orig:
        i = orig.index("-m")
        return i + 1 < len(orig) and orig[i + 1] in ("rapm", "rapm.cli", "rapm.cli.main")
    return False


def install_early() -> None:
    """Exit cleanly on SIGINT/SIGTERM while starting (only in the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        return
    for s in SIGNALS:
        signal.signal(s, _early)


class handling:
    """Context manager: the running-phase handlers (module docstring); restores the
    previous handlers on exit. ``label`` prefixes the one line printed."""

    def __init__(self, label: str = "rapm"):
        self.label = label
        self.previous = {}

    def _handler(self, signum, frame):
        global received
        if received is not None:
            return  # clean-up in progress: let it finish
        received = signum
        timer = threading.Timer(GRACE_SECONDS, self._give_up, args=(signum,))
        timer.daemon = True
        timer.start()
        raise KeyboardInterrupt

    def _give_up(self, signum):  # pragma: no cover - only when clean-up hangs
        try:
            for fn in list(_at_give_up):
                try:
                    fn()
                except BaseException:
                    pass
            os.write(2, f"{self.label}: interrupted ({_name(signum)})\n".encode())
            sys.stdout.flush()
        finally:
            os._exit(exit_status(signum))

    def __enter__(self):
        global received
        received = None
        if threading.current_thread() is threading.main_thread():
            for s in SIGNALS:
                self.previous[s] = signal.signal(s, self._handler)
        # a signal that lands in a C callback (numba's cache notification, a ctypes
        # callback) raises there and is "ignored" by Python: keep it quiet; ``received``
        # still says it came, and the entry point and ResultDir.commit check that
        self._unraisable = sys.unraisablehook
        sys.unraisablehook = self._unraisable_hook
        return self

    def _unraisable_hook(self, unraisable):
        if isinstance(unraisable.exc_value, KeyboardInterrupt) and received is not None:
            return
        self._unraisable(unraisable)

    def __exit__(self, *exc):
        for s, h in self.previous.items():
            signal.signal(s, h)
        sys.unraisablehook = self._unraisable
        return False
