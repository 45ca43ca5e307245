"""What the parsers need at ``rapm --help`` time, with the standard library only.

The subcommand modules import nothing heavy at their top (NumPy, numba, matplotlib,
the kernels load inside each command's function), so ``rapm --help`` and argument
errors stay fast. The few library constants that appear in help texts are copied here;
tests/test_cli_startup.py checks that they equal the library's.
"""

from __future__ import annotations

from importlib import resources

#: rapm.simulation.scenario.PARTS
SCENARIO_PARTS = ("parameters", "friction", "quantization", "delay", "saturation", "calibration")
#: rapm.experiments.stability.DEFAULT_R, DEFAULT_TS [s]
STABILITY_R = (0.0, 1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 50.0)
STABILITY_TS = (0.00025, 0.0005, 0.001, 0.002, 0.004)
#: rapm.experiments.sweep.DEFAULT_AFTER [s]
SWEEP_AFTER = 0.3


def preset_names() -> list[str]:
    """:func:`rapm.model.loading.preset_names` without importing the model package."""
    folder = resources.files("rapm") / "model" / "presets"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))
