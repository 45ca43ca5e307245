"""Mechanism files: bad input is refused with a message that names the file, the chain
and the field (through the API and through the CLI, one line, no traceback); valid
files round-trip through ``dumps``."""

import tomllib

import numpy as np
import pytest

import rapm
from rapm.cli.main import main
from rapm.model.loading import dumps, parameters_from_dict

SHANG = rapm.preset_path("shang2009").read_text()


def _edit_chain(text, chain, old, new):
    """Replace ``old`` by ``new`` inside the ``chain``-th (1-based) [[chain]] table only."""
    parts = text.split("[[chain]]")
    assert old in parts[chain], (old, chain)
    parts[chain] = parts[chain].replace(old, new, 1)
    return "[[chain]]".join(parts)


def _drop_line(text, chain, key):
    parts = text.split("[[chain]]")
    lines = parts[chain].splitlines(keepends=True)
    kept = [ln for ln in lines if not ln.lstrip().startswith(f"{key} =")]
    assert len(kept) == len(lines) - 1
    parts[chain] = "".join(kept)
    return "[[chain]]".join(parts)


def _only_first_chain(text):
    parts = text.split("[[chain]]")
    return parts[0] + "[[chain]]" + parts[1]


# (id, edited text, words the message must contain)
BAD = [
    ("missing-key", _drop_line(SHANG, 2, "active_mass"), ["chain 2", "missing", "active_mass"]),
    (
        "negative-mass",
        _edit_chain(SHANG, 2, "passive_mass = 0.30", "passive_mass = -0.30"),
        ["chain 2", "passive_mass", "> 0"],
    ),
    (
        "nan",
        _edit_chain(SHANG, 3, "active_inertia = 2.2e-3", "active_inertia = nan"),
        ["chain 3", "active_inertia", "finite"],
    ),
    (
        "inf",
        _edit_chain(SHANG, 2, "rotor_inertia = 0.03", "rotor_inertia = inf"),
        ["chain 2", "rotor_inertia", "finite"],
    ),
    (
        "minus-inf-length",
        _edit_chain(SHANG, 1, "active_length = 0.244", "active_length = -inf"),
        ["chain 1", "active_length", "finite"],
    ),
    (
        "com-outside-link",
        _edit_chain(SHANG, 2, "active_com = 0.10", "active_com = 0.30"),
        ["chain 2", "active_com", "0.244"],
    ),
    (
        "negative-com",
        _edit_chain(SHANG, 3, "passive_com = 0.122", "passive_com = -0.01"),
        ["chain 3", "passive_com", "link"],
    ),
    (
        "base-3-coordinates",
        _edit_chain(SHANG, 2, "base = [0.433, 0.0]", "base = [0.433, 0.0, 0.0]"),
        ["chain 2", "base", "2 coordinates"],
    ),
    ("one-chain", _only_first_chain(SHANG), ["1 [[chain]]", "n >= 2"]),
    (
        "coincident-bases",
        _edit_chain(SHANG, 3, "base = [0.433, 0.5]", "base = [0.433, 0.0]"),
        ["chain 3", "base", "coincides", "chain 2"],
    ),
    (
        "working-mode-2",
        _edit_chain(SHANG, 2, "working_mode = 1", "working_mode = 2"),
        ["chain 2", "working_mode", "+1 or -1"],
    ),
    (
        "working-mode-float",  # a float that equals 1 is still not the integer mode
        _edit_chain(SHANG, 2, "working_mode = 1", "working_mode = 1.0"),
        ["chain 2", "working_mode", "integer +1 or -1"],
    ),
    (
        "working-mode-bool",
        _edit_chain(SHANG, 1, "working_mode = 1 ", "working_mode = true "),
        ["chain 1", "working_mode"],
    ),
    (
        "unknown-key",
        _edit_chain(SHANG, 2, "active_mass = 0.45", "active_mass = 0.45\nactive_mas = 0.45"),
        ["chain 2", "unknown", "active_mas'"],
    ),
    (
        "renamed-key",
        _edit_chain(SHANG, 2, "viscous_friction =", "viscous_frictoin ="),
        ["chain 2", "viscous_friction"],
    ),
    (
        "wrong-type",
        _edit_chain(SHANG, 2, "active_mass = 0.45", 'active_mass = "heavy"'),
        ["chain 2", "active_mass", "number"],
    ),
    (
        "invalid-toml",
        _edit_chain(SHANG, 2, "active_mass = 0.45", "active_mass = = 0.45"),
        ["not valid TOML", "line"],
    ),
    (
        "home-unreachable",
        SHANG.replace("home = [0.29, 0.25]", "home = [0.9, 0.25]"),
        ["home", "chain 1", "cannot reach"],
    ),
    (
        "mechanism-missing-name",
        SHANG.replace('name = "shang2009"', ""),
        ["[mechanism]", "name"],
    ),
    (
        "negative-end-effector-mass",
        SHANG.replace("end_effector_mass = 0.2", "end_effector_mass = -0.2"),
        ["[mechanism]", "end_effector_mass"],
    ),
]


@pytest.fixture(params=BAD, ids=[b[0] for b in BAD])
def bad_file(request, tmp_path):
    name, text, words = request.param
    path = tmp_path / f"bad-{name}.toml"
    path.write_text(text)
    return path, words


def test_the_unedited_copy_loads(tmp_path):
    path = tmp_path / "good.toml"
    path.write_text(SHANG)
    assert rapm.load_mechanism(path).params == rapm.load_mechanism("shang2009").params


def test_bad_file_is_refused_with_a_useful_message(bad_file):
    path, words = bad_file
    with pytest.raises(rapm.MechanismFileError) as info:
        rapm.load_mechanism(path)
    msg = str(info.value)
    assert info.value.path == str(path)
    assert str(path) in msg
    for w in words:
        assert w in msg, (w, msg)
    assert "\n" not in msg


def test_bad_file_through_the_cli(bad_file, capsys):
    path, words = bad_file
    assert main(["model", str(path)]) == 2
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("rapm model: error:")
    assert str(path) in lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert "Traceback" not in err
    assert out == ""


def test_missing_file_through_the_cli(tmp_path, capsys):
    path = tmp_path / "nothere.toml"
    assert main(["model", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rapm model: error:") and "file not found" in err
    assert len(err.splitlines()) == 1


def test_unknown_preset_lists_the_presets():
    with pytest.raises(rapm.MechanismFileError) as info:
        rapm.load_mechanism("nonexistent")
    msg = str(info.value)
    assert "nonexistent" in msg
    names = rapm.preset_names()
    assert len(names) >= 3
    for name in names:
        assert name in msg


@pytest.mark.parametrize("name", rapm.preset_names())
def test_dump_load_roundtrip(name, tmp_path):
    p = rapm.load_mechanism(name).params
    text = dumps(p, header="written by the test\nsecond line")
    assert text.startswith("# written by the test\n# second line\n")
    back = parameters_from_dict(tomllib.loads(text))
    assert back == p
    np.testing.assert_array_equal(back.packed, p.packed)
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    m = rapm.load_mechanism(path)
    assert m.params == p
    assert dumps(m.params) == dumps(p)


def test_dump_roundtrip_keeps_stribeck_and_odd_floats():
    p = rapm.load_mechanism("shang2009").params
    chains = list(p.chains)
    chains[1] = chains[1].replace(
        static_friction=0.5, stribeck_velocity=0.013, active_mass=0.1 + 0.2
    )
    p2 = p.replace(chains=tuple(chains), description='quote " and backslash \\', home=(0.3, 0.26))
    back = parameters_from_dict(tomllib.loads(dumps(p2)))
    assert back == p2
    assert back.chains[1].static_friction == 0.5
    assert back.chains[1].active_mass == 0.1 + 0.2  # exact float, not rounded
    assert back != p


def test_cli_dump_roundtrips(tmp_path, capsys):
    assert main(["model", "shang2009", "--dump"]) == 0
    text = capsys.readouterr().out
    path = tmp_path / "dumped.toml"
    path.write_text(text)
    assert rapm.load_mechanism(path).params == rapm.load_mechanism("shang2009").params
