"""A compliant run records the plant it ran (issue 23 follow-up): ``plant``,
``integrator`` and ``substeps`` in every written result are those of the plant object
:func:`rapm.experiments.run.build` makes, read back from what simulate and sweep write."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rapm.errors import ParameterError
from rapm.experiments.run import Experiment, build, load_experiment
from rapm.simulation.compliant import CompliantPlant
from rapm.simulation.rigid import RigidPlant

ROOT = Path(__file__).resolve().parents[1]
HARMONIC = str(ROOT / "examples" / "shang2009_harmonic.toml")


def _innermost(plant):
    while hasattr(plant, "plant"):  # a scenario's wrappers
        plant = plant.plant
    return plant


@pytest.mark.parametrize(
    "mechanism,integrator,substeps,kind",
    [
        (HARMONIC, "rk4", None, CompliantPlant),
        (HARMONIC, "bs3", None, CompliantPlant),
        (HARMONIC, "rk4", 40, CompliantPlant),
        ("shang2009", "rk4", None, RigidPlant),
        ("shang2009", "bs3", None, RigidPlant),
    ],
)
def test_settings_name_the_plant_that_is_built(mechanism, integrator, substeps, kind):
    e = Experiment(mechanism=mechanism, integrator=integrator, substeps=substeps, duration=0.1)
    plant = _innermost(build(e)[1])
    assert type(plant) is kind
    s = e.settings()
    assert s["plant"] == ("compliant" if kind is CompliantPlant else "rigid")
    assert s["integrator"] == plant.integrator
    assert s["substeps"] == plant.substeps == e.steps_per_sample


def test_plant_compliant_reads_back_and_demands_a_transmission(tmp_path):
    """What a compliant run records is an experiment file that loads and builds the same
    plant; ``plant = "compliant"`` on a rigid machine is refused naming the field."""
    from rapm.studies.tune import experiment_toml

    e = Experiment(mechanism=HARMONIC, integrator="rk4", duration=0.1)
    path = tmp_path / "e.toml"
    path.write_text(experiment_toml(e))
    back = load_experiment(path)
    assert back.plant == "compliant"
    plant = _innermost(build(back)[1])
    assert isinstance(plant, CompliantPlant) and plant.substeps == e.settings()["substeps"]
    with pytest.raises(ParameterError, match=r"experiment\.plant = 'compliant'.*no compliant"):
        build(Experiment(plant="compliant", duration=0.1))


def _experiment_file(tmp_path, integrator):
    path = tmp_path / f"exp_{integrator}.toml"
    path.write_text(
        f'[experiment]\nmechanism = "{HARMONIC}"\nduration = 0.05\nintegrator = "{integrator}"\n'
        '\n[controller]\nkind = "apd"\n'
    )
    return path


def test_simulate_writes_the_compliant_plant_and_its_steps(tmp_path):
    from rapm.cli.main import main
    from rapm.results.load import load_runs

    exp = _experiment_file(tmp_path, "rk4")
    out = tmp_path / "sim"
    assert main(["simulate", str(exp), "--out", str(out)]) == 0
    built = _innermost(build(load_experiment(exp))[1])
    _, settings = load_runs(out)
    assert settings["plant"] == "compliant" and settings["integrator"] == "rk4"
    assert settings["substeps"] == built.substeps == 80


def test_sweep_table_records_the_compliant_plant(tmp_path):
    from rapm.cli.main import main
    from rapm.results.tables import load_results

    exp = _experiment_file(tmp_path, "rk4")
    out = tmp_path / "sw"
    argv = [
        "sweep",
        str(exp),
        "--grid",
        "Kp=30000,35000",
        "--scenario",
        "ideal",
        "--seeds",
        "1",
        "--after",
        "0",
    ]
    assert main([*argv, "--workers", "1", "--out", str(out)]) == 0
    df = load_results(out / "runs.parquet")
    assert set(df["plant"]) == {"compliant"} and set(df["substeps"]) == {80}
    s = json.loads((out / "sweep.json").read_text())["settings"]["base_experiment"]
    assert s["plant"] == "compliant" and s["substeps"] == 80
