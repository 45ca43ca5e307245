"""Bad platform (and point) mechanism files: each refused by ``rapm model`` in one line
``rapm model: error: ...`` naming the field, exit status 2, no traceback."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from rapm.cli.main import main
from rapm.model.loading import preset_path

POINT = preset_path("shang2009").read_text()
RRR4 = preset_path("4rrr").read_text()
PRR3 = preset_path("3prr").read_text()


def _refused(capsys, tmp_path: Path, text: str, *fields: str, command=("model",), extra=()):
    path = tmp_path / "machine.toml"
    path.write_text(text)
    rc = main([*command, str(path), *extra])
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("rapm: compiling")]
    assert rc == 2, err
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert re.match(rf"^rapm {command[0]}: error: ", lines[0]), lines[0]
    for f in fields:
        assert f.lower() in lines[0].lower(), (f, lines[0])
    return lines[0]


def _first_chain(text: str, old: str, new: str) -> str:
    """``text`` with ``old`` replaced by ``new`` in the first ``[[chain]]`` only."""
    head, sep, rest = text.partition("[[chain]]")
    chain, sep2, tail = rest.partition("[[chain]]")
    assert old in chain
    return head + sep + chain.replace(old, new, 1) + sep2 + tail


# ----------------------------------------------------------- the two classes' keys
def test_platform_table_on_a_point_machine(capsys, tmp_path):
    _refused(
        capsys, tmp_path, POINT + "\n[platform]\nmass = 1.0\ninertia = 0.01\n", "platform", "task"
    )


def test_attachment_on_a_point_machine_chain(capsys, tmp_path):
    text = _first_chain(POINT, "working_mode", "attachment = [0.0, 0.0]\nworking_mode")
    _refused(capsys, tmp_path, text, "attachment", "task")


def test_gravity_on_a_point_machine(capsys, tmp_path):
    text = POINT.replace("[mechanism]\n", "[mechanism]\ngravity = [0.0, -9.81]\n", 1)
    _refused(capsys, tmp_path, text, "gravity", "task")


def test_point_keys_on_a_platform(capsys, tmp_path):
    text = RRR4.replace("[mechanism]\n", "[mechanism]\nend_effector_mass = 0.2\n", 1)
    _refused(capsys, tmp_path, text, "end_effector_mass", "[platform].mass")


def test_unknown_task(capsys, tmp_path):
    _refused(capsys, tmp_path, RRR4.replace('task = "platform"', 'task = "spatial"'), "task")


def test_missing_platform_table(capsys, tmp_path):
    text = re.sub(r"\[platform\]\n(?:[^\[\n].*\n)*", "", RRR4)
    _refused(capsys, tmp_path, text, "[platform]")


# ----------------------------------------------------------- chains
def test_missing_attachment(capsys, tmp_path):
    text = _first_chain(RRR4, "attachment = [-0.05, -0.05]\n", "")
    _refused(capsys, tmp_path, text, "chain 1", "attachment")


def test_coincident_attachments_make_phi_uncontrollable(capsys, tmp_path):
    text = re.sub(r"attachment = \[[^\]]*\]", "attachment = [0.01, 0.02]", RRR4)
    _refused(capsys, tmp_path, text, "attachment", "phi")


def test_unknown_chain_kind(capsys, tmp_path):
    _refused(capsys, tmp_path, _first_chain(RRR4, 'kind = "RRR"', 'kind = "RRP"'), "kind", "RPR")


def test_a_key_of_another_kind(capsys, tmp_path):
    text = _first_chain(RRR4, "working_mode", "stroke = [0.1, 0.2]\nworking_mode")
    _refused(capsys, tmp_path, text, "chain 1", "stroke")


def test_stroke_the_wrong_way_round(capsys, tmp_path):
    text = _first_chain(PRR3, "stroke = [0.05, 0.45]", "stroke = [0.45, 0.05]")
    _refused(capsys, tmp_path, text, "chain 1", "stroke")


def test_negative_platform_mass(capsys, tmp_path):
    _refused(capsys, tmp_path, RRR4.replace("mass = 0.6 ", "mass = -0.6 ", 1), "[platform]", "mass")


# ----------------------------------------------------------- home
def test_home_out_of_reach(capsys, tmp_path):
    text = RRR4.replace("home = [0.3, 0.3, 0.0]", "home = [1.5, 0.3, 0.0]")
    _refused(capsys, tmp_path, text, "home", "chain")


def test_home_puts_a_slider_beyond_its_stroke(capsys, tmp_path):
    text = _first_chain(PRR3, "stroke = [0.05, 0.45]", "stroke = [0.05, 0.2]")
    _refused(capsys, tmp_path, text, "home", "stroke")


def test_home_must_be_a_pose(capsys, tmp_path):
    text = RRR4.replace("home = [0.3, 0.3, 0.0]", "home = [0.3, 0.3]")
    _refused(capsys, tmp_path, text, "home", "phi")


def test_center_of_a_platform_circle(capsys, tmp_path):
    path = tmp_path / "m.toml"
    path.write_text(RRR4)
    rc = main(["model", str(path), "--center", "0.3", "0.3", "0.0", "1.0"])
    err = capsys.readouterr().err
    assert rc == 2 and "--center" in err and "Traceback" not in err


# ----------------------------------------------------------- rapm model on a platform
@pytest.mark.parametrize("name", ["4rrr", "3prr"])
def test_model_command_checks_and_tabulates_a_platform(capsys, name):
    rc = main(["model", name, "--points", "3", "--center", "0.3", "0.3", "0.1"])
    out = capsys.readouterr().out
    assert rc == 0
    assert f"check_mechanism({name})" in out and "energy_conservation" in out
    assert "phi = 0.1 rad" in out and "cond_L(S)" in out
    rows = [ln for ln in out.splitlines() if ln.strip().startswith(("0 ", "120 ", "240 "))]
    assert len(rows) == 3
    assert all(" 0.1000 " in r for r in rows)  # constant phi along the circle
