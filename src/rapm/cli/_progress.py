"""Progress for long commands: a bar on a terminal, log lines everywhere else.

:func:`progress` yields an ``update(k)`` callable. On a terminal it drives a tqdm bar
on stderr; when stderr is a file or a pipe (a batch job's log, CI) it prints one line
every ``interval`` seconds and at the end: ``DESC: done/total unit (pct %), rate
unit/s, ETA``. :class:`CompileAnnouncer` says what numba is about to compile, when it
really compiles (a cold cache), and how long it took.
"""

from __future__ import annotations

import os
import sys
import time
from contextlib import contextmanager

from .._cache import cache_dir

#: Seconds between two log lines when stderr is not a terminal.
LOG_INTERVAL = 5.0


def _duration(s: float) -> str:
    """A length of time in words (``"6 s"``, ``"20 min 41 s"``, ``"1 h 02 min"``), never a
    clock reading: ``"ETA 13:53"`` read as a time of day."""
    if s != s or s == float("inf"):
        return "?"
    s = round(s)
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    if h:
        return f"{h} h {m:02d} min"
    return f"{m} min {sec:02d} s" if m else f"{sec} s"


#: numba compilations running now, and when the last one ended (``time.monotonic``),
#: kept by :class:`CompileAnnouncer`: a rate measured across a compilation is no rate.
_compiling = {"active": 0, "ended": -float("inf")}


class LogProgress:
    """``update(k)`` adds ``k`` done; a line at most every ``interval`` s, and at the end."""

    def __init__(self, total: int, desc: str, unit: str, stream, interval: float = LOG_INTERVAL):
        self.total, self.desc, self.unit, self.stream = int(total), desc, unit, stream
        self.interval = float(interval)
        self.done = 0
        self.t0 = time.monotonic()
        self.last = self.t0
        self.shown = -1  # the count the last line showed
        self.base = (self.t0, 0)  # (time, count) the rate is measured from

    def line(self) -> str:
        now = time.monotonic()
        el = now - self.t0
        t_base, n_base = self.base
        rate = (self.done - n_base) / (now - t_base) if now > t_base else float("nan")
        left = (self.total - self.done) / rate if rate > 0 else float("inf")
        pct = 100.0 * self.done / self.total if self.total else 100.0
        eta = f"ETA {_duration(left)}"
        if _compiling["active"]:
            eta = "ETA ? (compiling)"
        elif self.done < self.total and self.done == n_base:
            eta = "ETA ?"
        return (
            f"{self.desc}: {self.done}/{self.total} {self.unit}s ({pct:.0f} %), "
            f"{rate:.3g} {self.unit}/s, elapsed {_duration(el)}, {eta}"
        )

    def update(self, k: int = 1) -> None:
        now = time.monotonic()
        ended = _compiling["ended"]
        if self.base[0] < ended <= now:  # the rate from the first item done after compiling
            self.base = (ended, self.done)
        self.done += int(k)
        if now - self.last >= self.interval:
            self.show(now)

    def show(self, now=None) -> None:
        self.last = time.monotonic() if now is None else now
        self.shown = self.done
        print(self.line(), file=self.stream, flush=True)

    def close(self) -> None:
        # the last count, unless already shown or the whole job took under one interval
        quick = self.shown < 0 and time.monotonic() - self.t0 < self.interval
        if self.shown != self.done and not quick:
            self.show()


@contextmanager
def progress(total: int, desc: str, unit: str = "run", stream=None, interval=LOG_INTERVAL):
    """An ``update(k)`` for ``total`` items: a tqdm bar on a terminal, else log lines."""
    stream = sys.stderr if stream is None else stream
    if getattr(stream, "isatty", lambda: False)():
        from tqdm import tqdm  # here: tqdm only for a bar on a terminal (start-up time)

        with tqdm(total=total, unit=unit, desc=desc, file=stream, leave=False) as bar:
            yield bar.update
        return
    log = LogProgress(total, desc, unit, stream, interval)
    try:
        yield log.update
    finally:
        log.close()


class CompileAnnouncer:
    """The CLI's compile reporter (:func:`rapm._cache.set_compile_reporter`): says on
    ``stream`` (default stderr) what numba is about to compile, that it happens once, and
    how long it took. A labelled kernel (the closed loop, a controller step) gets its own
    line, completed when it is done: ``rapm: compiling the closed loop for coordination on
    the rigid plant (bs3) (first run only; cached in DIR) ... compiled in 8.1 s``; the
    unlabelled helpers of a run's setup one line per process. Called only when numba
    really compiles, so a cached run prints nothing."""

    def __init__(self, stream=None):
        self.stream = stream
        self.helpers_said = False

    def _out(self):
        return sys.stderr if self.stream is None else self.stream

    def __call__(self, event: str, what, seconds: float) -> None:
        if event == "start":
            _compiling["active"] += 1
        else:
            _compiling["active"] = max(0, _compiling["active"] - 1)
            _compiling["ended"] = time.monotonic()
        out = self._out()
        if what is None:
            if event == "start" and not self.helpers_said:
                self.helpers_said = True
                print(
                    f"rapm: compiling numeric kernels (first run only; cached in {_cache_root()})"
                    " ...",
                    file=out,
                    flush=True,
                )
            return
        if event == "start":
            print(
                f"rapm: compiling {what} (first run only; cached in {_cache_root()}) ...",
                end="",
                file=out,
                flush=True,
            )
        elif event == "failed":
            print(f" failed after {seconds:.1f} s", file=out, flush=True)
        else:
            print(f" compiled in {seconds:.1f} s", file=out, flush=True)


def _cache_root() -> str:
    return os.environ.get("NUMBA_CACHE_DIR") or cache_dir()
