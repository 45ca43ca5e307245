"""`rapm simulate EXPERIMENT.toml`: the shipped examples run; bad files are refused."""

import json
import tomllib
from pathlib import Path

import pytest

from rapm import load_mechanism
from rapm.cli.main import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
FILES = {
    "fig3.png",
    "fig4.png",
    "fig5.png",
    "fig6.png",
    "results.npz",
    "runs.parquet",
    "metrics.json",
    "metrics.md",
    "MANIFEST.json",
}


#: the experiment files among the examples (the others are mechanism files: [[chain]])
EXPERIMENTS = sorted(
    p.name for p in EXAMPLES.glob("*.toml") if "chain" not in tomllib.loads(p.read_text())
)


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_examples_run_and_write_the_result_set(tmp_path, name):
    assert main(["simulate", str(EXAMPLES / name), "--out", str(tmp_path)]) == 0
    exp = tomllib.loads((EXAMPLES / name).read_text())["experiment"]
    task = load_mechanism(exp.get("mechanism", "shang2009"), task="any").task
    platform = task == "platform"  # a platform adds fig7: phi(t), the angle's error
    assert {p.name for p in tmp_path.iterdir()} == FILES | ({"fig7.png"} if platform else set())
    data = json.loads((tmp_path / "metrics.json").read_text())
    (m,) = data["controllers"].values()
    assert m["stable"] is True
    assert data["experiment"]["seed"] == 0


def _edited(tmp_path, old, new):
    text = (EXAMPLES / "paper_coordination_pinv.toml").read_text()
    assert old in text
    p = tmp_path / "exp.toml"
    p.write_text(text.replace(old, new))
    return p


def test_unreachable_trajectory_names_the_instant_and_chain(tmp_path, capsys):
    p = _edited(tmp_path, "radius = 0.04 ", "radius = 0.3 ")
    assert main(["simulate", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert str(p) in err[0] and "at t = 0.0000 s" in err[0] and "chain 2" in err[0]
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ('kind = "coordination"', 'kind = "coordinaton"', "controller.kind"),
        ("R = 30.0", 'R = "big"', "R"),
        ('map = "pinv"', 'map = "inverse"', "map"),
        ("seed = 0", "seed = -1", "experiment.seed"),
        ("sample_time = 0.002", "sample_time = 0", "experiment.sample_time"),
        ("[trajectory]", "[trajectory]\nwobble = 1", "trajectory.wobble"),
    ],
)
def test_bad_experiment_file_is_one_line_naming_the_field(tmp_path, capsys, old, new, field):
    p = _edited(tmp_path, old, new)
    assert main(["simulate", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rapm simulate: error:")
    assert str(p) in err[0] and field in err[0]


def test_an_unstable_run_exits_1_and_says_so(tmp_path, capsys):
    p = _edited(tmp_path, 'map = "pinv"', 'map = "transpose"')
    # a result folder is replaced whole, so not the folder holding the experiment file
    assert main(["simulate", str(p), "--out", str(tmp_path / "o")]) == 1
    assert "UNSTABLE" in capsys.readouterr().out
    data = json.loads((tmp_path / "o" / "metrics.json").read_text())
    (m,) = data["controllers"].values()
    assert m["stable"] is False and m["failure"].startswith("diverged")
