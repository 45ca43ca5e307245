"""Sweeps: the grid's product, aggregates equal to the batch's runs, determinism, the
stability verdict per cell, and the ``rapm sweep`` command."""

import csv
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from rapm.cli.main import main
from rapm.errors import ParameterError
from rapm.experiments.batch import run_batch, seeded
from rapm.experiments.run import load_experiment
from rapm.simulation.scenario import REALISTIC, from_spec
from rapm.studies.sweep import RUN_METRICS, STATS, Sweep, aggregate, run_sweep

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "paper_coordination_pinv.toml"


@pytest.fixture(scope="module")
def base():
    return load_experiment(EXAMPLE)


def _same(a, b):
    """Equal, NaN == NaN."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def test_cartesian_product_and_cell_count(base):
    # two random scenarios (a deterministic one runs once per cell: tests/test_gaps.py)
    sw = Sweep(base, {"R": [0, 10, 30], "Kd": [105, 210]}, ("friction", "realistic"), seeds=2)
    combos = sw.combinations()
    assert len(combos) == 6 and len(sw.cells()) == 12 and sw.n_runs == 24
    assert combos[0] == {"R": 0, "Kd": 105} and combos[1] == {"R": 0, "Kd": 210}
    assert {(c["R"], c["Kd"]) for c in combos} == {(r, k) for r in (0, 10, 30) for k in (105, 210)}
    runs = sw.experiments()
    assert [c for c, _ in runs] == [i // 2 for i in range(24)]
    # options override the file's, keep the rest; every cell shares the seeds
    opts, sc = sw.cells()[5]
    e = runs[10][1]
    assert e.controller_options == {**base.controller_options, **opts}
    assert e.controller_options["map"] == "pinv" and e.scenario == sc
    assert [e.seed for _, e in runs[:2]] == [e.seed for _, e in runs[-2:]] == sw.seed_values
    assert sw.seed_values == [x.seed for x in seeded(base, 2, 0)]
    # no grid: one combination, the file's options; no scenario: the file's
    one = Sweep(base, {}, seeds=1)
    assert one.combinations() == [{}] and [s.name for s in one.scenarios] == [base.scenario.name]


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"grid": {"Foo": [1.0]}}, "controller.Foo"),
        ({"grid": {"map": ["sideways"]}}, "map"),
        ({"grid": {"R": []}}, "grid.R"),
        ({"grid": {"R": [1.0, 1.0]}}, "grid.R"),
        ({"grid": {"R": [float("nan")]}}, "grid.R"),
        ({"scenarios": ("windy",)}, "scenario"),
        ({"seeds": 0}, "seeds"),
        ({"after": 5.0}, "after"),
    ],
)
def test_bad_sweeps_are_refused(base, kwargs, field):
    with pytest.raises(ParameterError) as exc:
        Sweep(base, **kwargs)
    assert field in str(exc.value)


def test_aggregates_equal_a_direct_computation(base):
    sw = Sweep(base, {"R": [0.0, 30.0]}, ("realistic",), seeds=3, root_seed=7, after=0.3)
    res = run_sweep(sw, workers=2, keep_runs=True)
    assert len(res.cells) == 2 and len(res.runs) == 6
    for cell in res.cells:
        exps = seeded(
            replace(
                base,
                scenario=REALISTIC,
                controller_options={**base.controller_options, "R": cell["R"]},
            ),
            3,
            root_seed=7,
        )
        rows = run_batch(exps, workers=1, after=0.3)
        ok = [m for m in rows if m["stable"]]
        assert cell["n_runs"] == 3 and cell["stable_fraction"] == len(ok) / 3
        direct = {
            "mean_rms_tracking_error_rad": [np.mean(m["rms_tracking_error_rad"]) for m in ok],
            "mean_rms_coordination_error_rad": [
                np.mean(m["rms_coordination_error_rad"]) for m in ok
            ],
            "rms_task_error_m": [m["rms_task_error_m"] for m in ok],
            "max_task_error_m": [m["max_task_error_m"] for m in ok],
            "max_peak_torque_Nm": [max(m["peak_torque_Nm"]) for m in ok],
            "control_energy": [m["control_energy"] for m in ok],
            "rms_internal_torque_Nm": [m["rms_internal_torque_Nm"] for m in ok],
        }
        assert set(direct) == set(RUN_METRICS)
        for name, v in direct.items():
            v = np.asarray(v)
            assert cell[f"{name}_mean"] == pytest.approx(v.mean(), rel=1e-12)
            assert cell[f"{name}_std"] == pytest.approx(v.std(ddof=1), rel=1e-12)
            assert cell[f"{name}_min"] == v.min() and cell[f"{name}_max"] == v.max()
    # the rows kept per run are the cells' members
    assert [r["cell"] for r in res.runs] == [0, 0, 0, 1, 1, 1]
    assert [r["seed"] for r in res.runs[:3]] == sw.seed_values
    # aggregate() of rows computed elsewhere (a cluster) gives the same cells
    rows = run_batch([e for _, e in sw.experiments()], workers=1, after=0.3)
    again = aggregate(sw, rows).cells
    assert all(
        _same(a[k], b[k]) for a, b in zip(again, res.cells, strict=True) for k in res.columns
    )


def test_same_seed_same_sweep(base):
    make = lambda: Sweep(base, {"R": [10.0]}, ("realistic",), seeds=2, root_seed=3)  # noqa: E731
    a, b = run_sweep(make(), workers=2), run_sweep(make(), workers=1)
    assert a.columns == b.columns
    assert all(_same(x[k], y[k]) for x, y in zip(a.cells, b.cells, strict=True) for k in a.columns)
    c = run_sweep(Sweep(base, {"R": [10.0]}, ("realistic",), seeds=2, root_seed=4), workers=2)
    assert c.cells[0]["rms_task_error_m_mean"] != a.cells[0]["rms_task_error_m_mean"]


def test_a_diverging_cell_has_stable_fraction_below_one(base):
    # eq. 8 as printed (eps_e = S^T eps_a) with strong coupling at T_s = 2 ms is the
    # paper's sampled-data instability; S^+ and no coupling are stable
    assert base.sample_time == 0.002
    sw = Sweep(base, {"map": ["transpose", "pinv"], "R": [0.0, 30.0]}, ("ideal",), seeds=2)
    cells = {(c["map"], c["R"]): c for c in run_sweep(sw, workers=2).cells}
    bad = cells[("transpose", 30.0)]
    assert bad["stable_fraction"] < 1
    assert "diverged" in bad["first_failure"]
    if bad["n_stable"] == 0:
        assert all(math.isnan(bad[f"{m}_{s}"]) for m in RUN_METRICS for s in STATS)
    for key in (("transpose", 0.0), ("pinv", 0.0), ("pinv", 30.0)):
        assert cells[key]["stable_fraction"] == 1 and cells[key]["first_failure"] == ""


def test_cli_writes_the_files(tmp_path, capsys):
    out = tmp_path / "sw"
    argv = ["sweep", str(EXAMPLE), "--grid", "R=0,30", "--grid", "map=transpose,pinv"]
    argv += ["--scenario", "ideal", "--scenario", "friction,delay", "--seeds", "2"]
    rc = main([*argv, "--runs", "--workers", "2", "--out", str(out)])
    assert rc == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "MANIFEST.json",
        "runs.csv",
        "runs.parquet",
        "sweep.csv",
        "sweep.json",
        "sweep.md",
        "sweep_distributions.png",
        "sweep_heatmap.png",
    ]
    assert not list(out.rglob("*partial*"))
    printed = capsys.readouterr().out
    md = (out / "sweep.md").read_text()
    assert md.strip() in printed
    with open(out / "sweep.csv") as fh:
        cells = list(csv.DictReader(fh))
    assert len(cells) == 8 and {"R", "map", "scenario", "stable_fraction"} <= set(cells[0])
    assert {c["scenario"] for c in cells} == {"ideal", "friction,delay"}
    with open(out / "runs.csv") as fh:
        # ideal is deterministic: one run per cell (4), friction,delay: 2 per cell (8)
        assert len(list(csv.DictReader(fh))) == 12
    d = json.loads((out / "sweep.json").read_text())
    s = d["settings"]
    assert s["grid"] == {"R": [0.0, 30.0], "map": ["transpose", "pinv"]}
    assert s["seeds"] == 2 and len(s["seed_values"]) == 2 and s["after_s"] == 0.3
    assert s["base_experiment"]["controller_options"]["Kd"] == 210.0
    assert s["scenarios"][1] == from_spec("friction,delay").settings()
    assert "rapm_version" in d["provenance"] and len(d["cells"]) == 8
    tr = [c for c in d["cells"] if c["map"] == "transpose" and c["R"] == 30.0]
    assert all(c["stable_fraction"] < 1 for c in tr)


@pytest.mark.parametrize(
    "args",
    [
        ["--grid", "R"],
        ["--grid", "=1,2"],
        ["--grid", "R="],
        ["--grid", "R=1,,2"],
        ["--grid", "R=1", "--grid", "R=2"],
        ["--grid", "Foo=1,2"],
        ["--grid", "map=sideways"],
        ["--scenario", "windy"],
        ["--seeds", "0"],
        ["--seeds", "two"],
        ["--after", "9"],
        ["--workers", "0"],
    ],
)
def test_bad_cli_input_exits_2_with_one_line(tmp_path, capsys, args):
    out = tmp_path / "sw"
    assert main(["sweep", str(EXAMPLE), "--seeds", "1", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rapm sweep: error:")
    assert not out.exists() or not list(out.iterdir())
