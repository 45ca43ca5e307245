"""Issue #25: every new command refuses bad input cleanly, and every summary tells the truth.

End-to-end through ``rapm.cli.main.main`` with the harness of the bad-input corpus
(tests/test_bad_input_corpus.py): exit status 2, one line ``rapm CMD: error: ...``
naming the field, no traceback, nothing written; the work of every command replaced by a
failure so that a refusal provably comes before it.
"""

from __future__ import annotations

import importlib
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from rapm.cli.main import main
from test_bad_input_corpus import EXAMPLE, _no_work, refused
from test_bad_input_corpus import _lines as _corpus_lines
from test_bad_input_corpus import scratch as _corpus_scratch

ROOT = Path(__file__).resolve().parents[1]


def _lines(err: str) -> list[str]:
    """stderr's lines without the compile notices and the progress log lines."""
    return [ln for ln in _corpus_lines(err) if ln.startswith("rapm ")]


#: The work of the commands issue 25 bounds, where it is defined.
MORE_WORK = [
    ("rapm.studies.tune", "run_tuning"),
    ("rapm.studies.faults", "calibrate"),
    ("rapm.calibration.study", "calibrate_machine"),
    ("rapm.calibration.pipeline", "calibrate_log"),
    ("rapm.plots.animation", "animate"),
]

scratch_base = _corpus_scratch


@pytest.fixture
def scratch(scratch_base, monkeypatch):
    for module, name in MORE_WORK:
        monkeypatch.setattr(importlib.import_module(module), name, _no_work)
    return scratch_base


# ============================================================ bounded work (item 2)
HUGE = "1000000000"

TUNE = ["tune", EXAMPLE, "--params", "R", "--out", "o"]
BOUNDED = [
    ([*TUNE, "--seeds", HUGE], "--trials x --seeds"),
    ([*TUNE, "--trials", HUGE], "--trials x --seeds"),
    ([*TUNE, "--heldout", HUGE], "--trials x --seeds"),
    (["faults", "--seeds", HUGE, "--out", "o"], "--seeds"),
    (["faults", "--seeds", "100000", "--out", "o"], "--seeds"),
    (["calibrate", "--plant", "rigid", "--seeds", HUGE, "--out", "o"], "--seeds"),
    (["calibrate", "--plant", "rigid", "--periods", HUGE, "--out", "o"], "--periods"),
    (
        ["calibrate", "--plant", "rigid", "--close-loop", "--seeds", "100000", "--out", "o"],
        "--seeds",
    ),
]


@pytest.mark.parametrize(
    "argv,field", BOUNDED, ids=[" ".join(map(str, c[0]))[:48] for c in BOUNDED]
)
def test_work_of_every_command_is_bounded(scratch, capsys, argv, field):
    line = refused(capsys, argv, field, scratch)
    assert "estimated" in line and "RAPM_MAX" in line, line


def test_sweep_retries_are_bounded(scratch, capsys):
    refused(capsys, ["sweep", EXAMPLE, "--retries", HUGE, "--out", "o"], "--retries", scratch)
    refused(capsys, ["sweep", EXAMPLE, "--retries", "11", "--out", "o"], "--retries", scratch)


@pytest.fixture(scope="module")
def results_folder(tmp_path_factory):
    """A small result set of `rapm simulate` (0.1 s of the paper's experiment)."""
    d = tmp_path_factory.mktemp("res")
    text = EXAMPLE.read_text().replace("duration = 1.4", "duration = 0.3")
    exp = d / "short.toml"
    exp.write_text(text)
    assert main(["simulate", str(exp), "--out", str(d / "sim")]) == 0
    return d / "sim"


@pytest.fixture
def results(results_folder, scratch):
    """A copy of the result set inside the scratch folder (so `nothing written` covers it)."""
    d = scratch / "in" / "sim"
    shutil.copytree(results_folder, d)
    return d


ANIMATE_WORK = [
    (["--frames", HUGE], "--frames"),
    (["--fps", "1e6"], "--fps"),
    (["--speed", "1e-9"], "--fps / --speed"),
    (["--frames", "100", "--dpi", "1e5"], "--dpi"),
]


@pytest.mark.parametrize("extra,field", ANIMATE_WORK)
def test_animate_frames_are_bounded(scratch, capsys, results, extra, field):
    line = refused(capsys, ["animate", results, *extra, "--out", "a.gif"], field, scratch)
    assert "estimated" in line


@pytest.mark.parametrize(
    "extra,field",
    [(["--fps", "nan"], "--fps"), (["--dpi", "-1"], "--dpi"), (["--frames", "1"], "--frames")],
)
def test_animate_numbers(scratch, capsys, results, extra, field):
    refused(capsys, ["animate", results, *extra, "--out", "a.gif"], field, scratch)


# ================================================ readers and writers of result folders (6)
def _truncate(p: Path) -> None:
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])


def _empty(p: Path) -> None:
    p.write_bytes(b"")


def _garble(p: Path) -> None:
    data = bytearray(p.read_bytes())
    for k in range(100, len(data) - 200, 97):  # members' bytes, not the zip directory
        data[k] ^= 0xFF
    p.write_bytes(bytes(data))


def _unlisted(p: Path) -> None:
    """A damaged file, and the manifest removed: the reader's own check must hold."""
    _truncate(p)
    (p.parent / "MANIFEST.json").unlink()


def _garbled_unlisted(p: Path) -> None:
    _garble(p)
    (p.parent / "MANIFEST.json").unlink()


DAMAGE = {
    "truncated": _truncate,
    "empty": _empty,
    "garbled": _garble,
    "no-manifest": _unlisted,
    "garbled-no-manifest": _garbled_unlisted,
}


@pytest.mark.parametrize("how", sorted(DAMAGE))
@pytest.mark.parametrize("command", ["animate", "plot"])
def test_a_damaged_results_npz_is_refused(scratch, capsys, results, command, how):
    DAMAGE[how](results / "results.npz")
    argv = [command, results, "--out", "a.gif" if command == "animate" else "figs"]
    line = refused(capsys, argv, "results.npz", scratch)
    if "no-manifest" not in how:  # the manifest catches it first
        assert "MANIFEST.json" in line


def test_plot_refuses_a_results_npz_that_no_longer_matches_its_manifest(
    scratch, capsys, results, results_folder
):
    # a valid results.npz of another run, copied over this one: readable, but not this set
    from rapm.results.load import load_runs

    runs, settings = load_runs(results)
    from rapm.results.output import write_npz

    write_npz(results / "results.npz", {"apd": runs[next(iter(runs))]}, settings)
    line = refused(capsys, ["plot", results, "--out", "figs"], "does not match", scratch)
    assert "MANIFEST.json" in line
    refused(capsys, ["animate", results, "--out", "a.gif"], "does not match", scratch)


def test_plot_into_the_folder_itself_twice(results, capsys):
    """Redrawing into DIR changes its figures, not its data: a second plot still reads it."""
    for _ in range(2):
        assert main(["plot", str(results), "--format", "png", "--dpi", "30"]) == 0, (
            capsys.readouterr().err
        )


def _readonly(base: Path) -> Path:
    d = base / "ro"
    d.mkdir()
    d.chmod(0o555)
    return d


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
@pytest.mark.parametrize("command", ["animate", "plot"])
def test_a_read_only_out_is_refused(scratch, capsys, results, command):
    ro = _readonly(scratch / "in")
    target = ro / ("a.gif" if command == "animate" else "figs")
    refused(capsys, [command, results, "--out", target], "not writable", scratch)
    if command == "plot":
        refused(capsys, [command, results, "--out", ro], "not writable", scratch)


@pytest.mark.parametrize(
    "command,out,why",
    [
        ("plot", "file.txt", "is a file"),
        ("plot", "file.txt/figs", "is a file"),
        ("animate", "folder", "is a folder"),
        ("animate", "file.txt/a.gif", "is a file"),
        ("animate", "a.avi", "must end in"),
    ],
)
def test_an_out_that_is_a_file_or_a_folder_is_refused(scratch, capsys, results, command, out, why):
    (scratch / "work" / "file.txt").write_text("x")
    (scratch / "work" / "folder").mkdir()
    refused(capsys, [command, results, "--out", out], why, scratch)


# ============================================================ user laws (item 4)
LAWS = '''
import dataclasses
import numpy as np
from numba import njit
from rapm.control import Law, ObserverParams


class Base:
    name = "base"

    def __init__(self, model, trajectory, sample_time):
        self.n = model.n
        self.sample_time = sample_time

    def reset(self, qa):
        self.q0 = np.array(qa, dtype=float)

    def step(self, k, t, qa):
        return 800.0 * (self.q0 - qa)

    def signals(self):
        return {}


class InitName:
    """No class attribute `name`: it is set in __init__, as ordinary Python does."""

    reset = Base.reset
    step = Base.step
    signals = Base.signals

    def __init__(self, model, trajectory, sample_time):
        self.n = model.n
        self.name = "init_name"


class NoName(Base):
    pass


NoName.name = None


class Name5(Base):
    name = 5


class ResetRaises(Base):
    def reset(self, qa):
        raise RuntimeError("reset broke")


class StepExits(Base):
    def step(self, k, t, qa):
        raise SystemExit(0)


class InitExits(Base):
    def __init__(self, model, trajectory, sample_time):
        raise SystemExit(4)


class Overflow(Base):
    def step(self, k, t, qa):
        return np.full(self.n, 1e300) * 1e300 * (k + 1)


@dataclasses.dataclass(frozen=True, kw_only=True)
class BadParams(ObserverParams):
    Kp: float = 1.0


@njit(cache=False)
def bad_kernel(model, g, state, est, ref, tau, sig):
    tau[:] = est.qe + "x"


class BadKernel(Law):
    name = "bad_kernel"
    Params = BadParams
    signals_spec = ()
    kernel = bad_kernel

    def kernel_params(self):
        return (self.params.Kp,)
'''


@pytest.fixture
def laws(tmp_path, monkeypatch):
    """A module of hostile user laws, importable as ``hostile_laws``; and one that exits
    while it is imported."""
    d = tmp_path / "laws"
    d.mkdir()
    (d / "hostile_laws.py").write_text(LAWS)
    (d / "exits_on_import.py").write_text("raise SystemExit(3)\n")
    monkeypatch.syspath_prepend(str(d))
    yield d
    import sys

    for m in ("hostile_laws", "exits_on_import"):
        sys.modules.pop(m, None)


def _law_experiment(folder: Path, kind: str, duration: float = 0.1) -> Path:
    text = EXAMPLE.read_text().replace("duration = 1.4", f"duration = {duration}")
    head, _, _ = text.partition("[controller]")
    p = folder / f"{kind.replace(':', '_')}.toml"
    p.write_text(head + f'[controller]\nkind = "{kind}"\n')
    return p


def test_a_law_that_sets_its_name_in_init_is_accepted(laws, tmp_path, capsys):
    import rapm
    from rapm.control.registry import make_controller
    from rapm.trajectories import paper_circle

    m = rapm.load_mechanism("shang2009")
    ctl = make_controller("hostile_laws:InitName", m, paper_circle(), 0.002)
    assert ctl.name == "init_name" and not hasattr(type(ctl), "name")
    exp = _law_experiment(tmp_path, "hostile_laws:InitName")
    out = tmp_path / "o"
    rc = main(["simulate", str(exp), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc in (0, 1) and "error" not in err, err  # 1: a P law may diverge; not refused
    assert "init_name" in json.loads((out / "metrics.json").read_text())["controllers"]


@pytest.mark.parametrize(
    "kind,match",
    [
        ("hostile_laws:Name5", "Name5.name = 5: must be a non-empty string"),
        ("hostile_laws:NoName", "has no name"),
        ("hostile_laws:InitExits", "raised SystemExit: 4"),
        ("exits_on_import:X", "importing 'exits_on_import' raised SystemExit: 3"),
    ],
)
def test_bad_laws_are_refused_in_one_line(scratch, capsys, laws, kind, match):
    exp = _law_experiment(scratch / "in", kind)
    refused(capsys, ["simulate", exp, "--out", "o"], match, scratch)


def test_a_law_that_exits_in_step_is_refused_and_writes_nothing(laws, tmp_path, capsys):
    exp = _law_experiment(tmp_path, "hostile_laws:StepExits")
    out = tmp_path / "o"
    assert main(["simulate", str(exp), "--out", str(out)]) == 2
    lines = _lines(capsys.readouterr().err)
    assert len(lines) == 1 and "SystemExit(0)" in lines[0], lines
    assert not out.exists() and not any(p.name.startswith(".o") for p in tmp_path.iterdir())


def test_a_law_whose_reset_raises_is_a_failed_run_not_a_traceback(laws, tmp_path, capsys):
    exp = _law_experiment(tmp_path, "hostile_laws:ResetRaises")
    out = tmp_path / "o"
    assert main(["simulate", str(exp), "--out", str(out)]) == 1  # the run failed: status 1
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err
    doc = json.loads((out / "metrics.json").read_text())
    failure = json.dumps(doc)
    assert "reset() raised RuntimeError: reset broke" in failure


def test_overflow_warnings_are_one_line(laws, tmp_path, capsys):
    exp = _law_experiment(tmp_path, "hostile_laws:Overflow", duration=0.3)
    assert main(["simulate", str(exp), "--out", str(tmp_path / "o")]) == 1
    err = _lines(capsys.readouterr().err)
    assert len(err) == 1 and "overflow encountered" in err[0], err


def test_a_typing_error_in_a_compiled_kernel_is_one_line_and_status_2(laws, tmp_path, capsys):
    exp = _law_experiment(tmp_path, "hostile_laws:BadKernel")
    out = tmp_path / "o"
    assert main(["simulate", str(exp), "--out", str(out)]) == 2
    lines = _lines(capsys.readouterr().err)
    assert len(lines) == 1, lines
    assert "does not compile" in lines[0] and "hostile_laws.py:" in lines[0], lines[0]
    assert "NUMBA_DISABLE_JIT" in lines[0]
    assert not out.exists()


# ============================================================ summaries that tell the truth (3)
def test_a_sweep_whose_every_run_raised_exits_non_zero(tmp_path, monkeypatch, capsys):
    import rapm.experiments.executors as ex

    def all_raise(exps, *a, **k):
        return [ex.error_record(e, i, "RuntimeError: boom") for i, e in enumerate(exps)]

    monkeypatch.setattr(ex, "map_runs", all_raise)
    argv = ["sweep", str(EXAMPLE), "--seeds", "2", "--grid", "R=10,30", "--out"]
    assert main([*argv, str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "every one of the 4 runs raised" in err
    # one run that did not raise: a result, status 0

    def one_ok(exps, *a, **k):
        rows = all_raise(exps)
        rows[0] = {**rows[0], "error": "", "failure": "", "stable": False}
        return rows

    monkeypatch.setattr(ex, "map_runs", one_ok)
    assert main([*argv, str(tmp_path / "o2")]) == 0, capsys.readouterr().err


def test_tune_says_when_the_objective_is_flat():
    from types import SimpleNamespace

    from rapm.cli.cmd_tune import flat_objective

    def cand(v, **p):
        return SimpleNamespace(feasible=True, objective=v, params=p)

    spec = SimpleNamespace(statistic="mean", objective="rms_e_a", params=("Kx",))
    start = cand(0.5, Kx=1.0)
    flat = SimpleNamespace(
        spec=spec, history=[start, cand(0.5, Kx=3.0), cand(0.5, Kx=9.0)], start=start, best=start
    )
    note = flat_objective(flat)
    assert note is not None and "flat" in note and "start point" in note and "3 feasible" in note
    moving = SimpleNamespace(**{**vars(flat), "history": [start, cand(0.4, Kx=3.0)]})
    assert flat_objective(moving) is None


# ============================================================ left from the first round (8)
FAULT = '\n[[fault]]\nkind = "actuator_lost"\n'


@pytest.mark.parametrize(
    "text,field",
    [
        ("", "is empty"),
        ("# only a comment\n\n", "is empty"),
        (None, "fault[0].chain"),  # a fault without its chain: not silently chain 1
        ("chain = 2\nstart = 1.4\n", "fault[0].start"),  # at the run's end: never happens
        ("chain = 2\nstart = 5.0\n", "fault[0].start"),
    ],
)
def test_experiment_files_left_from_the_first_round(scratch, capsys, text, field):
    p = scratch / "in" / "e.toml"
    if text is None:
        p.write_text(EXAMPLE.read_text() + FAULT + "start = 0.5\n")
    elif "chain" in text:
        p.write_text(EXAMPLE.read_text() + FAULT + text)
    else:
        p.write_text(text)
    for command in ("simulate", "sweep"):
        refused(capsys, [command, p, "--out", "o"], field, scratch)


def test_a_fault_inside_the_run_is_accepted(tmp_path):
    from rapm.experiments.run import load_experiment

    p = tmp_path / "e.toml"
    p.write_text(EXAMPLE.read_text() + FAULT + "chain = 2\nstart = 1.3\n")
    exp = load_experiment(p)
    assert exp.scenario.faults[0].chain == 2 and exp.scenario.faults[0].start == 1.3


@pytest.mark.parametrize("bounds", [["R=1:10,R=2:20"], ["R=1:10", "R=2:20"], ["R=1:10, R=1:10"]])
def test_tune_refuses_a_name_bounded_twice(scratch, capsys, bounds):
    argv = ["tune", EXAMPLE, "--params", "R", *[f"--bounds={b}" for b in bounds], "--out", "o"]
    refused(capsys, argv, "twice", scratch)


# ============================================================ clusters (7)
def _server(greeting: bytes | None):
    """A TCP server on a free local port that greets every connection with ``greeting``
    (None: says nothing); returns (port, stop)."""
    import socket
    import threading

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    srv.settimeout(0.2)
    done = threading.Event()

    def serve():
        while not done.is_set():
            try:
                c, _ = srv.accept()
            except OSError:
                continue
            if greeting:
                c.sendall(greeting)
            time.sleep(0.05)
            threading.Timer(5.0, c.close).start()

    import time

    threading.Thread(target=serve, daemon=True).start()

    def stop():
        done.set()
        srv.close()

    return srv.getsockname()[1], stop


def _free_port() -> int:
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nobody listens there now: connections are refused
    return port


@pytest.mark.parametrize(
    "greeting,why",
    [
        (b"SSH-2.0-OpenSSH_9.6\r\n", "is not a Dask scheduler (it greets with 'SSH-2.0-"),
        (b"HTTP/1.1 400 Bad Request\r\n\r\n", "is not a Dask scheduler"),
        (None, "no greeting within"),
    ],
)
def test_an_address_that_answers_tcp_but_is_no_scheduler(scratch, capsys, greeting, why):
    import time

    port, stop = _server(greeting)
    try:
        t0 = time.monotonic()
        argv = ["sweep", EXAMPLE, "--executor", "dask", "--address", f"tcp://127.0.0.1:{port}"]
        refused(capsys, [*argv, "--out", "o"], why, scratch)
        assert time.monotonic() - t0 < 10
    finally:
        stop()


@pytest.mark.parametrize("executor,scheme", [("dask", "tcp://"), ("ray", "ray://"), ("ray", "")])
def test_a_refused_port_answers_at_once(scratch, capsys, executor, scheme):
    import time

    t0 = time.monotonic()
    address = f"{scheme}127.0.0.1:{_free_port()}"
    argv = ["sweep", EXAMPLE, "--executor", executor, "--address", address, "--out", "o"]
    line = refused(capsys, argv, "--address", scratch)
    assert "not a reachable" in line
    assert time.monotonic() - t0 < 5  # was 30 s


def test_a_real_dask_scheduler_passes_the_probe():
    pytest.importorskip("distributed")
    from distributed import LocalCluster

    from rapm.cli._cluster import check_dask_scheduler

    with LocalCluster(n_workers=0, processes=False, protocol="tcp", dashboard_address=":0") as c:
        check_dask_scheduler(c.scheduler_address)


@pytest.mark.parametrize("value", ["shang2009", {"n": 3}, None.__class__])
def test_a_str_where_the_api_wants_a_mechanism(value):
    import rapm
    from rapm.control import make_controller
    from rapm.experiments.run import Experiment, run
    from rapm.trajectories import paper_circle

    with pytest.raises(rapm.ParameterError, match=r"must be a rapm mechanism") as e:
        make_controller("apd", value, paper_circle(), 0.002)
    assert e.value.field == "model"
    with pytest.raises(rapm.ParameterError, match=r"must be a rapm mechanism"):
        run(Experiment(duration=0.01), value)
    if isinstance(value, str):
        assert "load_mechanism('shang2009')" in str(e.value)


# ============================================================ figures (9)
def test_the_animation_frames_every_link(results_folder):
    """Issue 25: the right-hand links were clipped (the limits counted the bases and the
    paths, not the elbows). Every elbow the run reaches lies inside the machine's axes."""
    import matplotlib.pyplot as plt

    import rapm
    from rapm.plots.animation import _figure, _geometry
    from rapm.results.load import load_runs

    runs, _ = load_runs(results_folder)
    mech = rapm.load_mechanism("shang2009")
    fig = _figure(runs, mech, "")[0]  # (figure, update, animated artists)
    try:
        ax = fig.axes[0]
        bases, l1 = _geometry(mech)
        r = next(iter(runs.values()))
        el = bases[None] + l1[None, :, None] * np.stack([np.cos(r.qa), np.sin(r.qa)], -1)
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        assert x0 <= el[..., 0].min() and el[..., 0].max() <= x1
        assert y0 <= el[..., 1].min() and el[..., 1].max() <= y1
    finally:
        plt.close(fig)


def test_colour_scales_state_their_spread():
    from rapm.plots.style import spread_note

    assert spread_note([1.000, 1.001]) == "spread 0.1 % of the mean, max/min 1.001"
    assert spread_note([1.0, 10.0]).startswith("spread 164 %")
    assert spread_note([np.nan, 2.0]) == ""


def test_the_stability_map_says_how_large_its_spread_is(tmp_path):
    import matplotlib

    from rapm.plots.stability import stability_figure
    from rapm.studies.stability import StabilityMap

    R, Ts = [0.0, 10.0], [0.001, 0.002]
    rms = np.array([[2.000e-3, 2.001e-3], [2.0005e-3, 2.0015e-3]])  # a 0.075 % spread
    sm = StabilityMap(
        R,
        Ts,
        ["pinv"],
        {"pinv": np.ones((2, 2), dtype=bool)},
        {"pinv": rms},
        {"pinv": [["", ""], ["", ""]]},
        {},
    )
    with matplotlib.rc_context({"svg.fonttype": "none"}):
        names = stability_figure(sm, tmp_path / "st", "", ("svg",), 50)
    text = (tmp_path / names[0]).read_text()
    assert "spread 0.075 % of the mean" in text, names


def test_the_paper_style_drops_the_title_and_sets_column_width(results, tmp_path, capsys):
    """`--style paper` on a figure command: no title, 3.5 in wide, fonts at most 8 pt."""
    import matplotlib
    from PIL import Image

    out = tmp_path / "paper"
    with matplotlib.rc_context({"svg.fonttype": "none"}):
        argv = ["plot", str(results), "--out", str(out), "--style", "paper", "--format", "svg,png"]
        assert main(argv) == 0, capsys.readouterr().err
        assert (
            main(["plot", str(results), "--out", str(tmp_path / "screen"), "--format", "svg"]) == 0
        )
    paper, screen = (out / "fig4.svg").read_text(), (tmp_path / "screen" / "fig4.svg").read_text()
    title = json.loads((results / "metrics.json").read_text())["experiment"]["title"][:20]
    assert title in screen and title not in paper
    import re

    sizes = [float(v) for v in re.findall(r"font[^;\"]*?([0-9.]+)px", paper)]
    big = [float(v) for v in re.findall(r"font[^;\"]*?([0-9.]+)px", screen)]
    assert sizes and max(sizes) <= 8.0 + 1e-9, sorted(set(sizes))
    assert max(big) > 8.0
    w_in = Image.open(out / "fig4.png").size[0] / 150  # the default dpi, bbox tight
    assert 2.5 < w_in <= 3.8, w_in  # 3.5 in and the tight bounding box
    # and nothing leaks into the next command: the screen figure keeps its title
    assert "font-size" in screen


@pytest.mark.parametrize(
    "argv",
    [
        ["faults", "--seeds", "2"],
        ["calibrate", "--plant", "rigid"],
        ["calibrate", "--log", ROOT / "tests" / "data" / "missing.csv", "--mechanism", "shang2009"],
    ],
    ids=["faults", "calibrate-plant", "calibrate-log"],
)
def test_study_commands_check_their_out_before_the_work(scratch, capsys, argv):
    (scratch / "work" / "file.txt").write_text("x")
    field = "--out"
    if "--log" in argv:  # the log is read first (cheap); here it is missing
        refused(capsys, [*argv, "--out", "file.txt"], "missing.csv", scratch)
        return
    refused(capsys, [*argv, "--out", "file.txt"], field, scratch)
