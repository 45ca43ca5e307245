"""The sample log of a hardware run, written one row per sample and flushed as it goes
(a crash leaves every sample up to the last one).

The columns are those ``rapm identify --log`` reads (``t,qa1..qan,tau1..taun``; ``t``
is the nominal sample instant ``k T_s`` [s], ``qa`` the readings the law used [rad],
``tau`` the torques sent [N m]) followed by timing columns, which identify ignores
(every name starting ``rt_``):

=====================  ========================================================
``rt_k``               sample index
``rt_seq``             robot tick of the reading used
``rt_fresh``           1 if a new reading arrived for this sample, else 0 (reused)
``rt_missed``          1 if the command left later than the miss budget
``rt_wake_us``         wake-up minus deadline [us] (scheduling jitter)
``rt_arrival_us``      reading arrival (receive time stamp) minus deadline [us]
``rt_latency_us``      command sent minus deadline [us]
``rt_robot_latency_us`` command latency the robot measured (tick to arrival) [us]
=====================  ========================================================
"""

from __future__ import annotations

from pathlib import Path

TIMING_COLUMNS = (
    "rt_k",
    "rt_seq",
    "rt_fresh",
    "rt_missed",
    "rt_wake_us",
    "rt_arrival_us",
    "rt_latency_us",
    "rt_robot_latency_us",
)


def log_columns(n: int) -> list[str]:
    return (
        ["t"]
        + [f"qa{i + 1}" for i in range(n)]
        + [f"tau{i + 1}" for i in range(n)]
        + list(TIMING_COLUMNS)
    )


class SampleLog:
    """``SampleLog(path, n)``: a CSV log; ``row(...)`` writes and flushes one sample.

    The file is created by :meth:`start` (the runner calls it once the robot has passed
    the checks before ENABLE, just before enabling), or by the first :meth:`row`: a run
    refused before enabling leaves no log behind. :meth:`discard` removes a log that
    holds no sample (the robot never confirmed ENABLE)."""

    def __init__(self, path, n: int):
        self.path = Path(path)
        self.n = n
        self._fh = None
        self.rows = 0

    def start(self) -> None:
        """Create the file and write the header (once)."""
        if self._fh is not None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "w", buffering=1 << 16)
        self._fh.write(",".join(log_columns(self.n)) + "\n")
        self._fh.flush()

    def discard(self) -> None:
        """Close and remove the file if it holds no sample (nothing happened to log)."""
        if self._fh is not None and self.rows == 0:
            self._fh.close()
            self.path.unlink(missing_ok=True)
            self._fh = None

    def row(self, t, qa, tau, k, seq, fresh, missed, wake_us, arrival_us, latency_us, robot_us):
        if self._fh is None:
            self.start()
        f = self._fh
        vals = [f"{t:.9g}"]
        vals += [f"{float(x):.17g}" for x in qa]
        vals += [f"{float(x):.17g}" for x in tau]
        vals += [str(k), str(seq), "1" if fresh else "0", "1" if missed else "0"]
        vals += [f"{x:.1f}" for x in (wake_us, arrival_us, latency_us, robot_us)]
        f.write(",".join(vals) + "\n")
        f.flush()
        self.rows += 1

    def close(self) -> None:
        if self._fh is not None and not self._fh.closed:
            self._fh.flush()
            self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
