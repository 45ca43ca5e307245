"""The bad-input corpus of issue #14: every class of hostile input, several cases each.

Every CLI case runs ``rapm.cli.main.main`` in-process (fast) in a scratch folder and
asserts: exit status 2, exactly one line on stderr of the form ``rapm CMD: error: ...``
that names the field (or file), no traceback, and nothing written anywhere in the
scratch folder (the tree is compared before and after, hidden files included). The
API cases assert a named :class:`rapm.RapmError` whose one-line message names the
argument. Interrupts and concurrent writers are in tests/test_interrupts.py and
tests/test_result_sets.py.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np
import pytest

import rapm
from rapm.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "paper_coordination_pinv.toml"
PRESET = ROOT / "src" / "rapm" / "model" / "presets" / "shang2009.toml"


# ----------------------------------------------------------------- the harness
def _tree(folder: Path) -> dict:
    out = {}
    for dirpath, dirnames, filenames in os.walk(folder, followlinks=False):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            try:
                st = os.lstat(p)
            except OSError:
                continue
            # a folder's own mtime changes when a lock is taken and released in it
            is_dir = os.path.isdir(p) and not os.path.islink(p)
            out[str(p.relative_to(folder))] = (
                (st.st_mode,) if is_dir else (st.st_mode, st.st_size, st.st_mtime_ns)
            )
    return out


def _lines(err: str) -> list[str]:
    """stderr's lines, without the informational first-run compile notice (printed
    before any command runs while the kernel cache is empty)."""
    return [ln for ln in err.strip().splitlines() if not ln.startswith("rapm: compiling")]


def refused(capsys, argv, field, tmp_path, code=2):
    """Run the CLI; assert the one-line refusal naming ``field`` and that nothing was
    written under ``tmp_path``."""
    before = _tree(tmp_path)
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse's usage errors
        rc = exc.code
    cap = capsys.readouterr()
    lines = _lines(cap.err)
    assert rc == code, (rc, cap.err, cap.out)
    assert len(lines) == 1, cap.err
    assert re.match(r"^rapm [a-z-]+: error: ", lines[0]), lines[0]
    assert "Traceback" not in cap.err
    assert field.lower() in lines[0].lower(), (field, lines[0])
    assert _tree(tmp_path) == before, "something was written"
    return lines[0]


def _no_work(*args, **kwargs):
    raise AssertionError("the computation started before the refusal")


#: The entry points of every command's work: a refusal must come before any of them.
WORK = [  # the work itself, where it is defined (the commands import it when they run)
    ("rapm.studies.reproduce", "reproduce"),
    ("rapm.studies.reproduce", "seed_study"),
    ("rapm.experiments.run", "run"),
    ("rapm.studies.stability", "stability_map"),
    ("rapm.studies.sweep", "run_sweep"),
    ("rapm.experiments.executors", "map_runs"),
    ("rapm.identify.closed_loop", "run_plant_experiment"),
    ("rapm.identify.friction", "estimate"),
    ("rapm.studies.bench", "bench"),
    ("rapm.simulation.loop", "simulate"),
]

#: Modules that bind the work's names at import: imported before the patches, so that no
#: module is first imported (binding a patched name for good) inside a case.
CONSUMERS = (
    "rapm.experiments.run",
    "rapm.experiments.batch",
    "rapm.studies.fair",
    "rapm.studies.reproduce",
    "rapm.studies.stability",
    "rapm.studies.sweep",
    "rapm.experiments.executors",
    "rapm.studies.tuning",
    "rapm.identify.closed_loop",
    "rapm.mujoco.crossval",
)


@pytest.fixture
def scratch(tmp_path, monkeypatch):
    """A scratch folder as the current folder, with the inputs the cases edit; every
    command's work replaced by a failure, so a refusal provably comes first."""
    import importlib

    for module in CONSUMERS:
        importlib.import_module(module)
    for module, name in WORK:
        monkeypatch.setattr(importlib.import_module(module), name, _no_work)
    inputs = tmp_path / "in"
    inputs.mkdir()
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.delenv("RAPM_MAX_SECONDS", raising=False)
    monkeypatch.delenv("RAPM_MAX_MEMORY_GB", raising=False)
    return tmp_path


@pytest.fixture(scope="module")
def log_arrays():
    from rapm.identify import default_excitation, synthetic_log

    m = rapm.load_mechanism("shang2009")
    t, qa, tau, _ = synthetic_log(m, default_excitation(m), duration=6.0, seed=0)
    return t, qa, tau


def _write_csv(path: Path, t, qa, tau, cells=None):
    from rapm.identify.logs import column_names

    names = column_names(qa.shape[1])
    rows = [[f"{v:.17g}" for v in r] for r in np.column_stack([t, qa, tau])]
    if cells:
        cells(names, rows)
    path.write_text("\n".join([",".join(names)] + [",".join(r) for r in rows]) + "\n")
    return path


def _edited(folder: Path, text: str, old: str | None, new: str, name="exp.toml") -> Path:
    if old is None:
        text = new
    else:
        assert old in text, old
        text = text.replace(old, new, 1)
    p = folder / name
    p.write_text(text)
    return p


# ============================================ class 1: encodings and file kinds
def _make_bad_file(folder: Path, kind: str) -> str:
    p = folder / f"bad_{kind}.toml"
    if kind == "binary":
        p.write_bytes(b"\x00\x01\x02PK\x03\x04" * 20)
    elif kind == "latin1":
        p.write_bytes("# caf\u00e9 \u00b5m\n[mechanism]\nname = 'x'\n".encode("latin-1"))
    elif kind == "utf16":
        p.write_bytes("[mechanism]\nname = 'x'\n".encode("utf-16"))
    elif kind == "folder":
        p.mkdir()
    elif kind == "loop":
        os.symlink(folder / "loop_b.toml", folder / "loop_a.toml")
        os.symlink(folder / "loop_a.toml", folder / "loop_b.toml")
        return str(folder / "loop_a.toml")
    elif kind == "broken_link":
        os.symlink(folder / "nowhere.toml", p)
    elif kind == "missing":
        pass
    elif kind == "fifo":
        os.mkfifo(p)
    elif kind == "device":
        return "/dev/zero"
    elif kind == "png":
        p.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)))
    elif kind == "invalid_toml":
        p.write_text("[mechanism\nname = \n")
    return str(p)


FILE_KINDS = [
    ("binary", "binary"),
    ("latin1", "UTF-8"),
    ("utf16", ""),
    ("folder", "folder"),
    ("loop", "loop"),
    ("broken_link", "broken symbolic link"),
    ("missing", "not found"),
    ("fifo", "not a regular file"),
    ("device", "not a regular file"),
    ("png", ""),
    ("invalid_toml", "TOML"),
]


@pytest.mark.parametrize("kind,why", FILE_KINDS)
def test_mechanism_file_kinds(scratch, capsys, kind, why):
    path = _make_bad_file(scratch / "in", kind)
    line = refused(capsys, ["model", path], Path(path).name, scratch)
    assert why.lower() in line.lower()


@pytest.mark.parametrize("kind,why", FILE_KINDS)
def test_experiment_file_kinds(scratch, capsys, kind, why):
    path = _make_bad_file(scratch / "in", kind)
    line = refused(capsys, ["simulate", path, "--out", "o"], Path(path).name, scratch)
    assert why.lower() in line.lower()


@pytest.mark.parametrize("kind,why", FILE_KINDS)
def test_log_file_kinds(scratch, capsys, kind, why):
    path = _make_bad_file(scratch / "in", kind)
    argv = ["identify", "--log", path, "--mechanism", "shang2009", "--out", "o"]
    line = refused(capsys, argv, Path(path).name, scratch)
    assert why.lower() in line.lower()


@pytest.mark.parametrize("kind,why", FILE_KINDS[:8])
def test_mechanism_named_by_an_experiment_file(scratch, capsys, kind, why):
    path = _make_bad_file(scratch / "in", kind)
    exp = _edited(
        scratch / "in", EXAMPLE.read_text(), 'mechanism = "shang2009"', f"mechanism = {path!r}"
    )
    refused(capsys, ["simulate", exp, "--out", "o"], Path(path).name, scratch)


@pytest.mark.parametrize("kind,why", FILE_KINDS[:8])
def test_mechanism_given_to_identify_and_reproduce(scratch, capsys, kind, why):
    path = _make_bad_file(scratch / "in", kind)
    refused(capsys, ["reproduce", "--mechanism", path, "--out", "o"], Path(path).name, scratch)


# ============================================================ class 2: TOML types
EXPERIMENT_CASES = [
    # whole sections of the wrong type
    (None, "experiment = 5\n", "experiment"),
    (None, "trajectory = [1, 2]\n", "trajectory"),
    (None, 'controller = "apd"\n', "controller"),
    (None, "[experiment]\n[weather]\nwind = 3\n", "weather"),
    (None, "experiment = { duration = 1.4 }\ntrajectory = 7\n", "trajectory"),
    # [experiment] keys
    ("duration = 1.4", "duration = true", "experiment.duration"),
    ("duration = 1.4", 'duration = "1.4"', "experiment.duration"),
    ("duration = 1.4", "duration = [1.4]", "experiment.duration"),
    ("duration = 1.4", "duration = nan", "experiment.duration"),
    ("duration = 1.4", "duration = inf", "experiment.duration"),
    ("duration = 1.4", "duration = -inf", "experiment.duration"),
    ("duration = 1.4", "duration = -1.4", "experiment.duration"),
    ("duration = 1.4", "duration = 0", "experiment.duration"),
    ("duration = 1.4", "duration = 0.001", "experiment.sample_time"),
    ("sample_time = 0.002", "sample_time = nan", "experiment.sample_time"),
    ("sample_time = 0.002", "sample_time = inf", "experiment.sample_time"),
    ("sample_time = 0.002", 'sample_time = "2ms"', "experiment.sample_time"),
    ("sample_time = 0.002", "sample_time = true", "experiment.sample_time"),
    ("sample_time = 0.002", "sample_time = 0", "experiment.sample_time"),
    ("sample_time = 0.002", "sample_time = -0.002", "experiment.sample_time"),
    ("sample_time = 0.002", "sample_time = 1.0", "experiment.sample_time"),
    ("seed = 0", "seed = 1.5", "experiment.seed"),
    ("seed = 0", 'seed = "0"', "experiment.seed"),
    ("seed = 0", "seed = true", "experiment.seed"),
    ("seed = 0", "seed = -1", "experiment.seed"),
    ("seed = 0", "seed = nan", "experiment.seed"),
    ("seed = 0", "substeps = 2.5", "experiment.substeps"),
    ("seed = 0", "substeps = true", "experiment.substeps"),
    ("seed = 0", "substeps = 0", "experiment.substeps"),
    ("seed = 0", "substeps = 100000000", "experiment.substeps"),
    ('plant = "rigid"', "plant = 5", "experiment.plant"),
    ('plant = "rigid"', "plant = true", "experiment.plant"),
    ('plant = "rigid"', 'plant = "steel"', "experiment.plant"),
    ('plant = "rigid"', 'plant = ""', "experiment.plant"),
    ('plant = "rigid"', "engine = 1", "experiment.engine"),
    ('plant = "rigid"', 'engine = "warp"', "experiment.engine"),
    ('mechanism = "shang2009"', "mechanism = 5", "experiment.mechanism"),
    ('mechanism = "shang2009"', 'mechanism = ""', "experiment.mechanism"),
    ('mechanism = "shang2009"', "mechanism = [1]", "experiment.mechanism"),
    ('mechanism = "shang2009"', 'mechanism = "nosuch"', "nosuch"),
    ('mechanism = "shang2009"', "model = 5", "experiment.model"),
    ('scenario = "realistic"', "scenario = 5", "experiment.scenario"),
    ('scenario = "realistic"', 'scenario = ["ideal"]', "experiment.scenario"),
    ('scenario = "realistic"', 'scenario = "windy"', "windy"),
    ("seed = 0", "max_task_error = nan", "experiment.max_task_error"),
    ("seed = 0", "max_task_error = inf", "experiment.max_task_error"),
    ("seed = 0", "max_task_error = -1", "experiment.max_task_error"),
    ("seed = 0", "max_task_error = 0", "experiment.max_task_error"),
    ("seed = 0", "max_task_error = true", "experiment.max_task_error"),
    ("seed = 0", 'max_task_error = "big"', "experiment.max_task_error"),
    ("seed = 0", "sed = 0", "experiment.sed"),
    # [trajectory]
    ("center = [0.29, 0.25]", 'center = ["a", "b"]', "center"),
    ("center = [0.29, 0.25]", "center = [0.29]", "center"),
    ("center = [0.29, 0.25]", "center = [0.29, 0.25, 1]", "center"),
    ("center = [0.29, 0.25]", "center = [nan, 0.25]", "center"),
    ("center = [0.29, 0.25]", "center = [0.29, inf]", "center"),
    ("center = [0.29, 0.25]", 'center = "middle"', "center"),
    ("center = [0.29, 0.25]", "center = 0.29", "center"),
    ("center = [0.29, 0.25]", "center = [true, false]", "center"),
    ("center = [0.29, 0.25]", "center = [[0.29], [0.25]]", "center"),
    ("center = [0.29, 0.25]", "center = { x = 0.29, y = 0.25 }", "center"),
    ("start_angle = 1.5707963267948966", 'start_angle = "top"', "start_angle"),
    ("start_angle = 1.5707963267948966", "start_angle = nan", "start_angle"),
    ("start_angle = 1.5707963267948966", "start_angle = inf", "start_angle"),
    ("start_angle = 1.5707963267948966", "start_angle = true", "start_angle"),
    ("start_angle = 1.5707963267948966", "start_angle = [1.57]", "start_angle"),
    ("radius = 0.04", "radius = nan", "radius"),
    ("radius = 0.04", "radius = -0.04", "radius"),
    ("radius = 0.04", "radius = 0", "radius"),
    ("radius = 0.04", 'radius = "4cm"', "radius"),
    ("radius = 0.04", "radius = true", "radius"),
    ("radius = 0.04", "radius = 0.5", "chain"),
    ("speed = 0.2", "speed = nan", "speed"),
    ("speed = 0.2", "speed = inf", "speed"),
    ("speed = 0.2", "speed = 1e6", "speed"),
    ("speed = 0.2", "speed = 11.0", "speed"),
    ("speed = 0.2", "speed = -0.2", "speed"),
    ("speed = 0.2", "speed = 0", "speed"),
    ("speed = 0.2", "speed = true", "speed"),
    ("speed = 0.2", 'speed = "fast"', "speed"),
    ("speed = 0.2", "speed = 8.0", "acceleration"),
    ("direction = 1", "direction = 2", "direction"),
    ("direction = 1", "direction = 0", "direction"),
    ("direction = 1", "direction = true", "direction"),
    ("direction = 1", "direction = 1.5", "direction"),
    ("direction = 1", 'direction = "ccw"', "direction"),
    ("ramp = 0.0", "ramp = -1", "ramp"),
    ("ramp = 0.0", "ramp = nan", "ramp"),
    ("ramp = 0.0", 'ramp = "smooth"', "ramp"),
    ("ramp = 0.0", "ramp = inf", "ramp"),
    ('kind = "circle"', "kind = 5", "trajectory.kind"),
    ('kind = "circle"', 'kind = "spiral"', "trajectory.kind"),
    ('kind = "circle"', 'kind = "line"', "trajectory"),
    ('kind = "circle"', "kind = true", "trajectory.kind"),
    ("radius = 0.04", "radius = 0.04\nwobble = 1", "trajectory.wobble"),
    ("radius = 0.04", "radius = 0.04\nduration = true", "trajectory.duration"),
    ("radius = 0.04", "radius = 0.04\nduration = nan", "trajectory.duration"),
    ("radius = 0.04", "radius = 0.04\nduration = 1e9", "trajectory.duration"),
    ("radius = 0.04", "radius = 0.04\nduration = -2", "trajectory.duration"),
]


@pytest.mark.parametrize(
    "old,new,field", EXPERIMENT_CASES, ids=[c[1][:40] for c in EXPERIMENT_CASES]
)
def test_experiment_file_types(scratch, capsys, old, new, field):
    p = _edited(scratch / "in", EXAMPLE.read_text(), old, new)
    line = refused(capsys, ["simulate", p, "--out", "o"], field, scratch)
    assert str(p) in line


@pytest.mark.parametrize(
    "old,new,field",
    [c for c in EXPERIMENT_CASES if c[0] is None or "experiment." in c[2]][:12],
    ids=lambda v: str(v)[:30],
)
def test_sweep_reads_experiment_files_the_same_way(scratch, capsys, old, new, field):
    p = _edited(scratch / "in", EXAMPLE.read_text(), old, new)
    refused(capsys, ["sweep", p, "--grid", "R=0,30", "--out", "o"], field, scratch)


MECHANISM_CASES = [
    ("base = [-0.1, 0.0]", 'base = ["a", 0.0]', "base"),
    ("base = [-0.1, 0.0]", "base = [nan, 0.0]", "base"),
    ("base = [-0.1, 0.0]", "base = [-0.1]", "base"),
    ("base = [-0.1, 0.0]", 'base = "left"', "base"),
    ("active_length = 0.2", 'active_length = "20cm"', "active_length"),
    ("active_length = 0.2", "active_length = nan", "active_length"),
    ("active_length = 0.2", "active_length = inf", "active_length"),
    ("active_length = 0.2", "active_length = -0.2", "active_length"),
    ("active_length = 0.2", "active_length = true", "active_length"),
    ("active_mass = 0.45", "active_mass = nan", "active_mass"),
    ("active_mass = 0.45", "active_mass = -1", "active_mass"),
    ("active_mass = 0.45", "active_mass = [0.45]", "active_mass"),
    ("coulomb_friction = 0.35", "coulomb_friction = nan", "coulomb_friction"),
    ("coulomb_friction = 0.35", "coulomb_friction = -0.35", "coulomb_friction"),
    ("working_mode = 1", "working_mode = 2", "working_mode"),
    ("working_mode = 1", "working_mode = true", "working_mode"),
    ("working_mode = 1", 'working_mode = "up"', "working_mode"),
    ("home = [0.0, 0.3]", "home = [nan, 0.3]", "home"),
    ("home = [0.0, 0.3]", 'home = ["x", 0.3]', "home"),
    ("home = [0.0, 0.3]", "home = [5.0, 5.0]", "home"),
    ('name = "fivebar"', "name = 5", "name"),
    ("end_effector_mass = 0.2", "end_effector_mass = nan", "end_effector_mass"),
    ("end_effector_mass = 0.2", 'end_effector_mass = "light"', "end_effector_mass"),
    ("[mechanism]", "mechanism = 3\n[other]", "mechanism"),
    ("active_mass = 0.45", "active_mas = 0.45", "active_mas"),
]


@pytest.mark.parametrize("old,new,field", MECHANISM_CASES, ids=[c[1][:30] for c in MECHANISM_CASES])
def test_mechanism_file_types(scratch, capsys, old, new, field):
    src = (ROOT / "src" / "rapm" / "model" / "presets" / "fivebar.toml").read_text()
    p = _edited(scratch / "in", src, old, new, name="mech.toml")
    line = refused(capsys, ["model", p], field, scratch)
    assert str(p) in line


# ==================================================== class 3: output paths early
def _out_case(folder: Path, kind: str) -> str:
    if kind == "file":
        (folder / "taken.txt").write_text("mine")
        return str(folder / "taken.txt")
    if kind == "devnull":
        return "/dev/null"
    if kind == "foreign":
        d = folder / "notes"
        d.mkdir()
        (d / "thesis.tex").write_text("precious")
        return str(d)
    if kind == "hidden":
        d = folder / "repo"
        (d / ".git").mkdir(parents=True)
        (d / "fig3.png").write_bytes(b"an older figure")
        return str(d)
    if kind == "too_long":
        return str(folder / ("r" * 300))
    if kind == "empty":
        return ""
    if kind == "blank":
        return "   "
    if kind == "under_file":
        (folder / "plain").write_text("x")
        return str(folder / "plain" / "sub")
    if kind == "loop":
        os.symlink(folder / "lb", folder / "la")
        os.symlink(folder / "la", folder / "lb")
        return str(folder / "la")
    if kind == "cwd":
        return "."
    if kind == "parent":
        return ".."
    if kind == "root":
        return "/"
    if kind == "proc":
        return "/proc/self/rapm-out"
    raise AssertionError(kind)


OUT_KINDS = [
    ("file", "is a file"),
    ("devnull", "device"),
    ("foreign", "other files"),
    ("hidden", "other files"),
    ("too_long", "too long"),
    ("empty", "empty"),
    ("blank", "empty"),
    ("under_file", "not a folder"),
    ("loop", "loop"),
    ("cwd", "current folder"),
    ("parent", "current folder"),
    ("root", "root"),
]


def _writers(exp: Path, log: Path) -> dict:
    return {
        "reproduce": ["reproduce", "--no-ablation"],
        "simulate": ["simulate", exp],
        "stability": ["stability", "--R", "30", "--Ts", "2"],
        "sweep": ["sweep", exp, "--grid", "R=0,30"],
        "identify": ["identify", "--log", log, "--mechanism", "shang2009"],
        "identify-plant": ["identify", "--plant", "rigid"],
    }


@pytest.mark.parametrize("command", list(_writers(Path(), Path())))
@pytest.mark.parametrize("kind,why", OUT_KINDS)
def test_output_folder_checked_before_any_work(scratch, capsys, command, kind, why):
    exp = _edited(scratch / "in", EXAMPLE.read_text(), None, EXAMPLE.read_text())
    log = scratch / "in" / "log.csv"
    log.write_text("t,qa1\n")  # never read: the output is checked first
    out = _out_case(scratch / "in", kind)
    argv = [*_writers(exp, log)[command], "--out", out]
    line = refused(capsys, argv, "--out", scratch)
    assert why in line


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
@pytest.mark.parametrize("command", ["reproduce", "stability", "identify-plant"])
def test_read_only_output_folder(scratch, capsys, command):
    ro = scratch / "in" / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        argv = [*_writers(Path(), Path())[command], "--out", ro / "res"]
        refused(capsys, argv, "not writable", scratch)
    finally:
        ro.chmod(0o755)


FILE_OUT_KINDS = [
    ("folder", "folder"),
    ("devnull", "device"),
    ("too_long", "too long"),
    ("empty", "empty"),
    ("under_file", "not a folder"),
    ("trailing_slash", "ends with '/'"),
    ("loop", "loop"),
]


def _under_file(folder: Path) -> str:
    (folder / "f").write_text("x")
    return str(folder / "f" / "b.json")


def _file_out(folder: Path, kind: str) -> str:
    return {
        "folder": lambda: str(folder),
        "devnull": lambda: "/dev/null",
        "too_long": lambda: str(folder / ("b" * 300 + ".json")),
        "empty": lambda: "",
        "under_file": lambda: _under_file(folder),
        "trailing_slash": lambda: str(folder / "newdir") + "/",
        "loop": lambda: _out_case(folder, "loop"),
    }[kind]()


@pytest.mark.parametrize("kind,why", FILE_OUT_KINDS)
def test_bench_json_path_checked_before_benchmarking(scratch, capsys, kind, why):
    line = refused(
        capsys, ["bench", "--quick", "--json", _file_out(scratch / "in", kind)], "--json", scratch
    )
    assert why in line


@pytest.mark.parametrize("kind,why", FILE_OUT_KINDS)
def test_export_mjcf_output_checked_first(scratch, capsys, kind, why):
    line = refused(
        capsys,
        ["export-mjcf", "shang2009", "-o", _file_out(scratch / "in", kind)],
        "--output",
        scratch,
    )
    assert why in line


# ============================================================ class 4: bounded work
WORK_CASES = [
    (["reproduce", "--seeds", "1000000000", "--no-ablation"], "--seeds", "memory"),
    (["reproduce", "--seeds", "3000000", "--no-ablation"], "--seeds", ""),
    (["reproduce", "--sample-time", "1e-7", "--no-ablation"], "--sample-time", "memory"),
    (["reproduce", "--sample-time", "1e-6"], "--sample-time", ""),
    (["stability", "--R", ",".join(str(i) for i in range(300)), "--Ts", "0.001"], "--R", "time"),
    (["stability", "--R", "30", "--Ts", "0.00001"], "--R", "memory"),
    (["model", "--points", "1000000000"], "--points", "time"),
    (["model", "--points", "100000000"], "--points", "time"),
]


@pytest.mark.parametrize(
    "argv,field,what", WORK_CASES, ids=[" ".join(c[0])[:40] for c in WORK_CASES]
)
def test_absurd_work_is_refused_with_the_estimate(scratch, capsys, argv, field, what):
    line = refused(capsys, [*argv, *(["--out", "o"] if argv[0] != "model" else [])], field, scratch)
    assert "estimated" in line and what in line and "RAPM_MAX" in line


EXP_WORK = [
    ("duration = 1.4", "duration = 1e5", "experiment.duration"),
    ("sample_time = 0.002", "sample_time = 1e-7", "experiment.duration"),
    ("duration = 1.4", "# the trajectory lasts 9e5 s", "experiment.duration"),
]


@pytest.mark.parametrize("old,new,field", EXP_WORK)
def test_absurd_experiment_work_is_refused(scratch, capsys, old, new, field):
    text = EXAMPLE.read_text().replace("radius = 0.04", "radius = 0.04\nduration = 9e5")
    p = _edited(scratch / "in", text, old, new)
    line = refused(capsys, ["simulate", p, "--out", "o"], field, scratch)
    assert "estimated" in line


@pytest.mark.parametrize("seeds", ["1000000000", "3000000"])
def test_sweep_seed_count_is_bounded(scratch, capsys, seeds):
    refused(capsys, ["sweep", EXAMPLE, "--seeds", seeds, "--out", "o"], "--seeds", scratch)


@pytest.mark.parametrize(
    "env,value",
    [("RAPM_MAX_SECONDS", "0.001"), ("RAPM_MAX_MEMORY_GB", "1e-6")],
)
def test_limits_can_be_lowered_and_are_named(scratch, capsys, monkeypatch, env, value):
    monkeypatch.setenv(env, value)
    line = refused(capsys, ["reproduce", "--no-ablation", "--out", "o"], "estimated", scratch)
    assert env in line


@pytest.mark.parametrize(
    "flags",
    [["--max-seconds", "0.001"], ["--max-memory", "1e-9"]],
)
def test_limit_flags(scratch, capsys, flags):
    refused(capsys, [*flags, "reproduce", "--no-ablation", "--out", "o"], "estimated", scratch)


def test_raising_the_limit_lets_the_estimate_through(monkeypatch):
    from rapm.experiments.budget import check, runs_estimate, samples

    est = runs_estimate(1, samples(1.4, 1e-7))
    with pytest.raises(rapm.RapmError, match="memory"):
        check("--sample-time", 1e-7, est)
    monkeypatch.setenv("RAPM_MAX_MEMORY_GB", "100")
    monkeypatch.setenv("RAPM_MAX_SECONDS", "1e6")
    assert check("--sample-time", 1e-7, est) is est
    # the paper's experiment and `make run` are far inside the default limits
    monkeypatch.delenv("RAPM_MAX_MEMORY_GB")
    monkeypatch.delenv("RAPM_MAX_SECONDS")
    check("--seeds", 20, runs_estimate(20 * 3 + 24, samples(1.4, 0.002), kept=24))


@pytest.mark.parametrize("value", ["nan", "-1", "0", "inf", "x"])
def test_bad_limit_values(scratch, capsys, monkeypatch, value):
    monkeypatch.setenv("RAPM_MAX_SECONDS", value)
    refused(capsys, ["reproduce", "--no-ablation", "--out", "o"], "RAPM_MAX_SECONDS", scratch)


@pytest.mark.parametrize("value", ["nan", "-1", "0", "inf"])
def test_bad_limit_flag_values(scratch, capsys, value):
    refused(capsys, ["--max-seconds", value, "model"], "--max-seconds", scratch)


# ================================================ class 5: numbers that switch off
NUMBER_CASES = [
    (["identify", "--plant", "rigid", "--dt-tolerance", "nan"], "--dt-tolerance"),
    (["identify", "--plant", "rigid", "--dt-tolerance", "-1"], "--dt-tolerance"),
    (["identify", "--plant", "rigid", "--dt-tolerance", "0"], "--dt-tolerance"),
    (["identify", "--plant", "rigid", "--dt-tolerance", "inf"], "--dt-tolerance"),
    (["identify", "--plant", "rigid", "--dt-tolerance", "5"], "--dt-tolerance"),
    (["identify", "--plant", "rigid", "--torque-noise", "nan"], "--torque-noise"),
    (["identify", "--plant", "rigid", "--torque-noise", "-1"], "--torque-noise"),
    (["identify", "--plant", "rigid", "--torque-noise", "inf"], "--torque-noise"),
    (["identify", "--plant", "rigid", "--deadband", "nan"], "--deadband"),
    (["identify", "--plant", "rigid", "--deadband", "-1"], "--deadband"),
    (["identify", "--plant", "rigid", "--deadband", "inf"], "--deadband"),
    (["identify", "--plant", "rigid", "--cutoff", "nan"], "--cutoff"),
    (["identify", "--plant", "rigid", "--cutoff", "0"], "--cutoff"),
    (["identify", "--plant", "rigid", "--cutoff", "-10"], "--cutoff"),
    (["identify", "--plant", "rigid", "--cutoff", "inf"], "--cutoff"),
    (["identify", "--plant", "rigid", "--filter", "savgol", "--window", "nan"], "--window"),
    (["identify", "--plant", "rigid", "--window", "0"], "--window"),
    (["identify", "--plant", "rigid", "--seed", "-1"], "--seed"),
    (["identify", "--plant", "rigid", "--seed", "x"], "--seed"),
    (["identify", "--plant", "steel"], "--plant"),
    (["identify", "--plant", "rigid", "--scenario", "windy"], "windy"),
    (["reproduce", "--sample-time", "nan"], "--sample-time"),
    (["reproduce", "--sample-time", "0"], "--sample-time"),
    (["reproduce", "--sample-time", "-0.002"], "--sample-time"),
    (["reproduce", "--sample-time", "inf"], "--sample-time"),
    (["reproduce", "--sample-time", "1"], "--sample-time"),
    (["reproduce", "--ramp", "nan"], "--ramp"),
    (["reproduce", "--ramp", "-1"], "--ramp"),
    (["reproduce", "--ramp", "inf"], "--ramp"),
    (["reproduce", "--seed", "-1"], "--seed"),
    (["reproduce", "--seeds", "-1"], "--seeds"),
    (["reproduce", "--seeds", "1.5"], "--seeds"),
    (["reproduce", "--scenario", "realistic-weather"], "scenario"),
    (["stability", "--R", "nan"], "--R"),
    (["stability", "--R", "-1"], "--R"),
    (["stability", "--R", "inf"], "--R"),
    (["stability", "--R", ""], "--R"),
    (["stability", "--R", "a,b"], "--R"),
    (["stability", "--Ts", "nan"], "--Ts"),
    (["stability", "--Ts", "0"], "--Ts"),
    (["stability", "--Ts", "-2"], "--Ts"),
    (["stability", "--Ts", "inf"], "--Ts"),
    (["stability", "--Ts", "200"], "--Ts"),
    (["stability", "--seed", "-3"], "--seed"),
    (["sweep", EXAMPLE, "--seeds", "0"], "--seeds"),
    (["sweep", EXAMPLE, "--seeds", "-1"], "--seeds"),
    (["sweep", EXAMPLE, "--seeds", "x"], "--seeds"),
    (["sweep", EXAMPLE, "--after", "nan"], "--after"),
    (["sweep", EXAMPLE, "--after", "-1"], "--after"),
    (["sweep", EXAMPLE, "--after", "inf"], "--after"),
    (["sweep", EXAMPLE, "--workers", "0"], "--workers"),
    (["sweep", EXAMPLE, "--workers", "100000"], "--workers"),
    (["sweep", EXAMPLE, "--workers", "two"], "--workers"),
    (["sweep", EXAMPLE, "--grid", "R=nan"], "--grid"),
    (["sweep", EXAMPLE, "--grid", "R=inf,1"], "--grid"),
    (["sweep", EXAMPLE, "--grid", "R="], "--grid"),
    (["sweep", EXAMPLE, "--grid", "=1,2"], "--grid"),
    (["sweep", EXAMPLE, "--grid", "R"], "--grid"),
    (["sweep", EXAMPLE, "--grid", "R=1", "--grid", "R=2"], "--grid"),
    (["sweep", EXAMPLE, "--scenario", "windy"], "windy"),
]


@pytest.mark.parametrize(
    "argv,field", NUMBER_CASES, ids=[" ".join(map(str, c[0][-2:])) for c in NUMBER_CASES]
)
def test_numbers_that_would_switch_checks_off(scratch, capsys, argv, field):
    refused(capsys, [*argv, "--out", "o"], field, scratch)


MODEL_CASES = [
    (["--points", "-5"], "--points"),
    (["--points", "0"], "--points"),
    (["--points", "2.5"], "--points"),
    (["--radius", "nan"], "--radius"),
    (["--radius", "0"], "--radius"),
    (["--radius", "-0.04"], "--radius"),
    (["--radius", "inf"], "--radius"),
    (["--center", "nan", "0.25"], "--center"),
    (["--center", "0.29", "inf"], "--center"),
    (["--center", "0.29"], "--center"),
    (["--radius", "1.0"], "chain"),
]


@pytest.mark.parametrize("args,field", MODEL_CASES, ids=[" ".join(c[0]) for c in MODEL_CASES])
def test_model_arguments(scratch, capsys, args, field):
    refused(capsys, ["model", *args], field, scratch)


# =============================================== class 6: logs wrong but parsable
def _log_case(folder: Path, arrays, kind: str) -> Path:
    from rapm.identify.logs import write_log

    t, qa, tau = (a.copy() for a in arrays)
    n = qa.shape[1]
    if kind == "milli":
        tau = tau * 1e3  # logged in mN m
    elif kind == "centi":
        tau = tau * 100  # N cm
    elif kind == "kilo":
        tau = tau * 1e-3  # kN m
    elif kind == "huge":
        tau = tau * 1e300
    elif kind == "zero_tau":
        tau = tau * 0.0
    elif kind == "shift":
        k = round(0.1 / (t[1] - t[0]))  # torques 100 ms late
        tau = np.concatenate([np.repeat(tau[:1], k, axis=0), tau[:-k]])
    elif kind == "shift_10ms":
        k = round(0.01 / (t[1] - t[0]))
        tau = np.concatenate([np.repeat(tau[:1], k, axis=0), tau[:-k]])
    elif kind == "shift_early":
        k = round(0.05 / (t[1] - t[0]))
        tau = np.concatenate([tau[k:], np.repeat(tau[-1:], k, axis=0)])
    elif kind == "degrees":
        qa = np.degrees(qa)
    elif kind == "npz_complex":
        p = folder / "log.npz"
        cols = {"t": t, **{f"qa{i + 1}": qa[:, i] for i in range(n)}}
        cols |= {f"tau{i + 1}": tau[:, i] + 1j for i in range(n)}
        np.savez(p, **cols)
        return p
    elif kind == "npz_strings":
        p = folder / "log.npz"
        cols = {"t": t.astype(str), **{f"qa{i + 1}": qa[:, i] for i in range(n)}}
        cols |= {f"tau{i + 1}": tau[:, i] for i in range(n)}
        np.savez(p, **cols)
        return p
    elif kind == "npz_not_zip":
        p = folder / "log.npz"
        p.write_bytes(b"PK\x03\x04garbage" * 10)
        return p
    if kind.startswith("csv_"):

        def edit(names, rows):
            if kind == "csv_complex":
                rows[10][4] = "0.5+0.1j"
            elif kind == "csv_nan":
                rows[20][5] = "nan"
            elif kind == "csv_inf":
                rows[20][1] = "inf"
            elif kind == "csv_text":
                rows[3][2] = "fast"
            elif kind == "csv_ragged":
                rows[7] = rows[7][:-1]
            elif kind == "csv_dup":
                names[6] = "tau1"
            elif kind == "csv_missing":
                names[6] = "torque3"
            elif kind == "csv_backwards":
                rows[50][0] = rows[48][0]
            elif kind == "csv_irregular":
                rows[60][0] = repr(float(rows[60][0]) + 0.0007)
            elif kind == "csv_short":
                del rows[30:]

        return _write_csv(folder / "log.csv", t, qa, tau, edit)
    return write_log(folder / "log.csv", t, qa, tau)


LOG_CASES = [
    ("milli", "tau"),
    ("centi", "tau"),
    ("kilo", "tau"),
    ("huge", "tau"),
    ("zero_tau", "tau"),
    ("shift", "'t'"),
    ("shift_early", "'t'"),
    ("shift_10ms", "10 ms"),
    ("degrees", "row"),
    ("npz_complex", "complex"),
    ("npz_strings", "'t'"),
    ("npz_not_zip", "NPZ"),
    ("csv_complex", "complex"),
    ("csv_nan", "nan"),
    ("csv_inf", "inf"),
    ("csv_text", "'fast'"),
    ("csv_ragged", "fields"),
    ("csv_dup", "twice"),
    ("csv_missing", "torque3"),
    ("csv_backwards", "does not increase"),
    ("csv_irregular", "irregular"),
    ("csv_short", "too few"),
]


@pytest.mark.parametrize("kind,field", LOG_CASES, ids=[c[0] for c in LOG_CASES])
def test_logs_that_parse_but_are_wrong(scratch, capsys, log_arrays, kind, field):
    log = _log_case(scratch / "in", log_arrays, kind)
    argv = ["identify", "--log", log, "--mechanism", "shang2009", "--out", "o"]
    line = refused(capsys, argv, field, scratch)
    assert str(log) in line


def test_a_clean_log_passes_the_plausibility_check(tmp_path, capsys, log_arrays):
    import json

    scratch = tmp_path
    (scratch / "in").mkdir()
    log = _log_case(scratch / "in", log_arrays, "clean")
    argv = ["identify", "--log", log, "--mechanism", "shang2009", "--out", scratch / "o"]
    assert main([str(a) for a in argv]) == 0
    doc = json.loads((scratch / "o" / "identified.json").read_text())
    assert doc["plausibility"]["lag_samples"] == 0
    assert doc["plausibility"]["ratio"] == pytest.approx(1.0, rel=1e-2)  # exact model
    rapm.results.output.verify_result_set(scratch / "o")


# ===================================================== class 7: API misuse
BAD_POINTS = [
    ("string", "0.29,0.29"),
    ("dict", {"x": 0.29, "y": 0.29}),
    ("ragged", [[0.29], [0.29, 0.1]]),
    ("complex", [0.29 + 1e-3j, 0.29]),
    ("none", None),
    ("bool", [True, False]),
    ("shape3", [0.29, 0.29, 0.0]),
    ("nested", [[0.29, 0.29]]),
    ("nan", [math.nan, 0.29]),
    ("inf", [0.29, math.inf]),
    ("set", {0.29, 0.3}),
    ("object", [object(), 0.29]),
]

QE_METHODS = [
    "inverse_kinematics",
    "passive_angles",
    "jacobian",
    "transmission",
    "reach_margin",
    "condition_number",
    "in_workspace",
]


@pytest.fixture(scope="module")
def mech():
    return rapm.load_mechanism("shang2009")


def _api_refused(fn, field):
    with pytest.raises(rapm.RapmError) as info:
        fn()
    msg = str(info.value)
    assert "\n" not in msg and field in msg, msg
    return msg


@pytest.mark.parametrize("method", QE_METHODS)
@pytest.mark.parametrize("label,value", BAD_POINTS, ids=[b[0] for b in BAD_POINTS])
def test_task_point_misuse(mech, method, label, value):
    _api_refused(lambda: getattr(mech, method)(value), "qe")


GOOD_QE = [0.29, 0.29]
TWO_ARG = [
    ("task_dynamics", lambda m, v: m.task_dynamics(GOOD_QE, v), "dqe"),
    ("jacobian_rate", lambda m, v: m.jacobian_rate(GOOD_QE, v), "dqe"),
    ("active_velocity", lambda m, v: m.active_velocity(GOOD_QE, v), "dqe"),
    ("inverse_dynamics", lambda m, v: m.inverse_dynamics(GOOD_QE, [0, 0], v), "ddqe"),
    ("forward_dynamics", lambda m, v: m.forward_dynamics(GOOD_QE, [0, 0], v), "tau"),
    ("forward_kinematics", lambda m, v: m.forward_kinematics(v), "qa"),
    ("friction", lambda m, v: m.friction(v), "dqa"),
]


@pytest.mark.parametrize("name,call,field", TWO_ARG, ids=[t[0] for t in TWO_ARG])
@pytest.mark.parametrize("label,value", BAD_POINTS[:6], ids=[b[0] for b in BAD_POINTS[:6]])
def test_rate_and_torque_misuse(mech, name, call, field, label, value):
    _api_refused(lambda: call(mech, value), field)


@pytest.mark.parametrize(
    "value", [None, 5, "", True, b"shang2009", ["shang2009"], "nosuch", "/nonexistent/x.toml"]
)
def test_load_mechanism_misuse(value):
    with pytest.raises(rapm.RapmError) as info:
        rapm.load_mechanism(value)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "S,field",
    [
        ("nan", "S"),
        ("zero", "S"),
        ("rank1", "S"),
        ("string", "S"),
        ("ragged", "S"),
        ("shape", "S"),
        ("complex", "S"),
    ],
)
def test_distribute_misuse(mech, S, field):
    good = mech.jacobian(GOOD_QE)
    value = {
        "nan": good * np.nan,
        "zero": np.zeros_like(good),
        "rank1": np.outer(good[:, 0], [1.0, 2.0]),
        "string": "S",
        "ragged": [[1, 2], [3], [4, 5]],
        "shape": good.T,
        "complex": good + 1j,
    }[S]
    _api_refused(lambda: mech.distribute(value, [1.0, 0.0]), field)


@pytest.mark.parametrize("value", [-1, 2, math.nan, "x", None, True])
def test_jacobian_min_transmission_misuse(mech, value):
    _api_refused(lambda: mech.jacobian(GOOD_QE, min_transmission=value), "min_transmission")


@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"max_task_error": math.nan}, "max_task_error"),
        ({"max_task_error": math.inf}, "max_task_error"),
        ({"max_task_error": -1.0}, "max_task_error"),
        ({"duration": True}, "duration"),
        ({"duration": math.nan}, "duration"),
        ({"sample_time": 0.05, "duration": 0.01}, "sample_time"),
        ({"mechanism": None}, "mechanism"),
        ({"model": 5}, "model"),
        ({"seed": 1.5}, "seed"),
    ],
)
def test_experiment_record_misuse(kwargs, field):
    from rapm.experiments.run import Experiment

    _api_refused(lambda: Experiment(**kwargs), field)


@pytest.mark.parametrize(
    "value,field",
    [
        ({"a": 1 + 2j}, "$.a"),
        ({"a": [1, np.complex128(1j)]}, "$.a[1]"),
        ({"a": object()}, "$.a"),
        ({"a": {1, 2}}, "$.a"),
    ],
)
def test_write_json_refuses_what_json_cannot_hold(tmp_path, value, field):
    from rapm.results.output import write_json

    _api_refused(lambda: write_json(tmp_path / "x.json", value), field)
    assert not list(tmp_path.iterdir())


def test_write_json_never_writes_nan_or_infinity(tmp_path):
    import json

    from rapm.results.output import write_json

    write_json(tmp_path / "x.json", {"a": math.nan, "b": [np.inf, -np.inf], "c": np.float32(2)})
    text = (tmp_path / "x.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"a": None, "b": [None, None], "c": 2.0}


@pytest.mark.parametrize(
    "kind",
    ["complex_t", "string_qa", "ragged_tau", "nan_tau"],
)
def test_validate_log_misuse(log_arrays, kind):
    from rapm.identify.logs import LogError, validate_log

    t, qa, tau = log_arrays
    args = {
        "complex_t": (t + 0j, qa, tau),
        "string_qa": (t, qa.astype(str), tau),
        "ragged_tau": (t, qa, [[1.0, 2.0], [3.0]]),
        "nan_tau": (t, qa, np.where(np.arange(len(t))[:, None] == 5, np.nan, tau)),
    }[kind]
    with pytest.raises(LogError) as info:
        validate_log(*args)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "d,field",
    [
        ({"kind": "circle", "center": ["a", "b"]}, "trajectory.center"),
        ({"kind": "circle", "start_angle": "top"}, "trajectory.start_angle"),
        ({"kind": "circle", "duration": True}, "trajectory.duration"),
        ({"kind": "circle", "speed": 1e6}, "trajectory.speed"),
        ({"kind": "line", "start": [0, 0], "end": [0, 0]}, "trajectory.end"),
        ({"kind": 5}, "trajectory.kind"),
        ([1, 2], "trajectory"),
    ],
)
def test_trajectory_from_dict_misuse(d, field):
    from rapm.trajectories import from_dict

    _api_refused(lambda: from_dict(d), field)
