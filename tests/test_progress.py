"""Progress: log lines (done/total, rate, ETA) when stderr is not a terminal (the compile
announcement: tests/test_compile_notice.py)."""

import io

from rapm.cli import _progress


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_log_lines_every_interval_and_at_the_end(monkeypatch):
    clock = Clock()
    monkeypatch.setattr(_progress.time, "monotonic", clock)
    # a compilation an earlier test made (at the real clock's time) does not count here
    monkeypatch.setitem(_progress._compiling, "ended", 1e9)
    buf = io.StringIO()
    with _progress.progress(10, "sweep", "run", stream=buf, interval=5.0) as update:
        for _ in range(4):
            clock.t += 1.0
            update(1)  # 4 s: no line yet
        clock.t += 1.5
        update(1)  # 5.5 s: a line
        for _ in range(5):
            update(1)
    lines = buf.getvalue().splitlines()
    assert lines == [
        "sweep: 5/10 runs (50 %), 0.909 run/s, elapsed 6 s, ETA 6 s",
        "sweep: 10/10 runs (100 %), 1.82 run/s, elapsed 6 s, ETA 0 s",
    ]


def test_durations_never_read_as_a_time_of_day():
    assert _progress._duration(6.2) == "6 s"
    assert _progress._duration(20 * 60 + 41) == "20 min 41 s"
    assert _progress._duration(13 * 3600 + 53 * 60 + 6) == "13 h 53 min"
    assert _progress._duration(float("inf")) == "?"


def test_the_rate_and_eta_leave_out_a_compilation(monkeypatch):
    """Issue 25: the first item of a cold run includes numba compiling for tens of
    seconds; an ETA from that rate read "ETA 20:41" for a 10 s job."""
    clock = Clock()
    monkeypatch.setattr(_progress.time, "monotonic", clock)
    monkeypatch.setitem(_progress._compiling, "active", 0)
    monkeypatch.setitem(_progress._compiling, "ended", -float("inf"))
    announce = _progress.CompileAnnouncer(stream=io.StringIO())
    log = _progress.LogProgress(101, "simulate", "sample", io.StringIO(), interval=1e9)
    announce("start", "the closed loop", 0.0)
    clock.t += 30.0  # compiling
    assert log.line().endswith("ETA ? (compiling)")
    announce("end", "the closed loop", 30.0)
    log.update(1)  # the first sample, done once compiled
    assert log.line().endswith("ETA ?")
    for _ in range(10):
        clock.t += 0.1
        log.update(1)
    # 11 samples in the 1 s since compiling ended: 90 left at 11/s (the 30 s left out:
    # from the start it would read 11 samples in 31 s, ETA 4 min 14 s)
    assert log.line().endswith("11 sample/s, elapsed 31 s, ETA 8 s"), log.line()


def test_a_terminal_gets_a_bar():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    buf = Tty()
    with _progress.progress(3, "x", "run", stream=buf) as update:
        update(3)
    text = buf.getvalue()
    assert "0/3 [" in text and "\r" in text and "runs (" not in text  # tqdm, not log lines
