"""`rapm simulate` on a platform machine (issue 22.3, start): the shipped 4-RRR examples
write the result set with the position and orientation errors apart; what a platform
cannot run yet is refused in one line naming the field, nothing written."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rapm.cli.main import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _short(tmp_path, name, *edits):
    text = (EXAMPLES / name).read_text().replace("duration = 1.4", "duration = 0.4")
    for old, new in edits:
        assert old in text
        text = text.replace(old, new)
    p = tmp_path / "exp.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("name", ["4rrr_apd_circle.toml", "4rrr_coordination_phi_swing.toml"])
def test_platform_examples_write_position_and_orientation_errors(tmp_path, name):
    out = tmp_path / "o"
    assert main(["simulate", str(_short(tmp_path, name)), "--out", str(out)]) == 0
    data = json.loads((out / "metrics.json").read_text())
    (m,) = data["controllers"].values()
    assert m["stable"] is True and m["ok"] is True
    assert 0 < m["max_task_error_m"] < 1e-3  # the position's, in metres
    assert 0 < m["max_orientation_error_rad"] < 1e-2
    with np.load(out / "results.npz") as z:
        qe = next(z[k] for k in z.files if k.endswith("qe"))
        qe_d = next(z[k] for k in z.files if k.endswith("qe_d"))
    assert qe.shape[1] == 3
    e = qe_d - qe
    # the recorded metrics are those of the recorded series (position apart from phi)
    np.testing.assert_allclose(m["max_task_error_m"], np.max(np.hypot(e[:, 0], e[:, 1])))
    np.testing.assert_allclose(m["max_orientation_error_rad"], np.max(np.abs(e[:, 2])))
    assert "Orientation error" in (out / "metrics.md").read_text()


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (("center = [0.3, 0.3, 0.0]", "center = [0.3, 0.3]"), "trajectory"),
        (("radius = 0.03", "radius = 0.3"), "at t = "),
        (('kind = "apd"', 'kind = "apd"\nKp = [1.0, 2.0]'), "Kp"),
    ],
)
def test_what_a_platform_cannot_run_is_refused_in_one_line(tmp_path, capsys, edit, field):
    p = _short(tmp_path, "4rrr_apd_circle.toml", edit)
    if edit[1].startswith('kind = "apd"\nKp'):
        p.write_text(p.read_text().replace("Kp = 35000.0", "").replace("Kv = 300.0", ""))
    out = tmp_path / "o"
    assert main(["simulate", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rapm simulate: error:"), err
    assert field in err[0]
    assert not out.exists()
