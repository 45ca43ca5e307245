"""``rapm compare`` on a platform machine (issue 22 item 4): the built-in laws with a
platform kernel run, the others are left out with the reason (or refused in one line
when named), and the report gives the position error [m] and the orientation error
[rad] apart."""

import json
import math
from pathlib import Path

import pytest

from rapm.cli.main import main
from rapm.errors import ParameterError
from rapm.experiments.run import load_experiment
from rapm.studies.compare import (
    PLATFORM_COMPARED,
    CompareSpec,
    _platform_refusal,
    builtin_entries,
)

ROOT = Path(__file__).resolve().parents[1]
EXP = ROOT / "examples" / "4rrr_apd_circle.toml"
PLATFORM_LAWS = [
    "apd",
    "coordination_pinv",
    "coordination_transpose",
    "computed_torque",
    "pd",
    "adaptive",
    "adaptive_no_adaptation",
    "nonlinear_ct_tanh",
    "nonlinear_ct_power",
    "smc_boundary_layer",
    "smc_super_twisting",
]

TINY = """
[experiment]
mechanism = "4rrr"
sample_time = 0.002
scenario = "ideal"
seed = 0
duration = 0.3

[trajectory]
kind = "circle"
center = [0.3, 0.3, 0.0]
radius = 0.03
speed = 0.15
duration = 0.3
ramp = 0.2

[controller]
kind = "apd"
"""


def _tune_takes_platforms() -> bool:
    """Whether ``rapm tune`` accepts a platform machine (issue 22 item 4, tune's part)."""
    from rapm.studies.tuning import TuneSpec

    base = load_experiment(EXP)
    try:
        TuneSpec(base, ("Kp",), ((1e3, 1e5),), seeds=1, heldout=1, trials=1)
    except ParameterError as exc:
        if "platform" in str(exc):
            return False
        raise
    return True


needs_platform_tune = pytest.mark.skipif(
    not _tune_takes_platforms(), reason="tune on a platform machine is not merged yet"
)


def _without_smc_platform_kernel(monkeypatch):
    """Every built-in single-trial law has a platform kernel (issue 28): the refusal is
    exercised on ``smc`` with its registration taken away for the test."""
    from rapm.control.platform_laws import _VARIANTS
    from rapm.control.sliding_mode import sliding_mode_step

    monkeypatch.delitem(_VARIANTS, sliding_mode_step)


def test_laws_without_a_platform_kernel_are_named_with_the_reason(monkeypatch):
    base = load_experiment(EXP)
    why = {e.name: _platform_refusal(base, e) for e in builtin_entries()}
    assert [k for k, v in why.items() if v is None] == PLATFORM_LAWS
    _without_smc_platform_kernel(monkeypatch)
    why = {e.name: _platform_refusal(base, e) for e in builtin_entries()}
    for law in ("smc_boundary_layer", "smc_super_twisting"):
        assert "point machines only" in why[law], law
    assert [k for k, v in why.items() if v is not None] == [
        "smc_boundary_layer",
        "smc_super_twisting",
    ]


@needs_platform_tune
def test_the_default_rows_on_a_platform_are_the_laws_it_can_run():
    spec = CompareSpec(base=load_experiment(EXP), scenarios=("ideal",), seeds=1, heldout=2)
    assert list(spec.laws) == PLATFORM_LAWS
    assert "ilc" in spec.skipped()
    assert spec.compared()[-2:] == PLATFORM_COMPARED


@needs_platform_tune
def test_a_named_law_that_cannot_run_on_a_platform_is_refused_in_one_line(
    tmp_path, capsys, monkeypatch
):
    _without_smc_platform_kernel(monkeypatch)
    out = tmp_path / "c"
    argv = ["compare", "--experiment", str(EXP), "--laws", "apd,smc", "--out", str(out)]
    assert main(argv) == 2
    err = [x for x in capsys.readouterr().err.strip().splitlines() if "compiling" not in x]
    assert len(err) == 1 and err[0].startswith("rapm compare: error: controller = 'smc'"), err
    assert not out.exists()


@needs_platform_tune
def test_compare_on_the_4rrr_reports_position_and_orientation_apart(tmp_path, capsys):
    exp = tmp_path / "tiny.toml"
    exp.write_text(TINY)
    out = tmp_path / "cmp"
    argv = ["compare", "--experiment", str(exp), "--laws", "apd,computed_torque"]
    argv += ["--scenario", "ideal", "--trials", "2", "--seeds", "1", "--heldout", "2"]
    assert main([*argv, "--after", "0.1", "--workers", "1", "--out", str(out)]) == 0
    capsys.readouterr()
    js = json.loads((out / "compare.json").read_text())
    assert js["settings"]["compared"][-2:] == list(PLATFORM_COMPARED)
    held = js["scenarios"]["ideal"]["heldout"]
    assert {"apd tuned", "apd paper", "computed_torque tuned"} <= set(held)
    for row, d in held.items():
        if "infeasible" in d or not d["n_ok"]:
            continue
        pos, ori = d["rms_task_error"]["mean"], d["rms_orientation_error"]["mean"]
        assert math.isfinite(pos) and math.isfinite(ori) and pos >= 0 and ori >= 0, row
        assert d["max_orientation_error"]["mean"] >= ori
    md = (out / "compare.md").read_text()
    assert "rms_task_error (mm)" in md and "rms_orientation_error (10⁻³ rad)" in md
    assert (out / "tuned-ideal-apd.toml").is_file() and (out / "comparison.png").is_file()
