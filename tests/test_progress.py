"""Progress: log lines (done/total, rate, ETA) when stderr is not a terminal, and the
one-time compilation notice when the kernel cache is cold."""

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


def test_compile_notice_only_on_a_cold_cache(monkeypatch, tmp_path):
    import rapm._jit as jit

    if not jit.JIT_ENABLED:  # the interpreted reference run compiles nothing
        assert _progress.kernels_cached()
        return
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    buf = io.StringIO()
    assert _progress.compile_notice(buf)
    assert "compiling numeric kernels (first run only" in buf.getvalue()
    (tmp_path / "simulation_x").mkdir()
    (tmp_path / "simulation_x" / "loop.closed_loop__0123456789abcdef-82.py311.nbi").write_bytes(b"")
    assert not _progress.compile_notice(io.StringIO())
