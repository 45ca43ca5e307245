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
        "sweep: 5/10 runs (50 %), 0.909 run/s, elapsed 0:06, ETA 0:06",
        "sweep: 10/10 runs (100 %), 1.82 run/s, elapsed 0:06, ETA 0:00",
    ]


def test_a_terminal_gets_a_bar():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    buf = Tty()
    with _progress.progress(3, "x", "run", stream=buf) as update:
        update(3)
    text = buf.getvalue()
    assert "0/3 [" in text and "\r" in text and "runs (" not in text  # tqdm, not log lines
