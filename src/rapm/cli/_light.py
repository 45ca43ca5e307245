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
#: rapm.studies.stability.DEFAULT_R, DEFAULT_TS [s]
STABILITY_R = (0.0, 1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 50.0)
STABILITY_TS = (0.00025, 0.0005, 0.001, 0.002, 0.004)
#: rapm.studies.sweep.DEFAULT_AFTER [s]
SWEEP_AFTER = 0.3

#: The subcommands, in the order ``rapm --help`` lists them: module
#: (``cli/cmd_<module>.py``) -> (command, one-line help). Each module's parser takes both
#: from here (:func:`command_parser`), so that ``rapm --help`` lists every command
#: without importing any (``rapm.cli.main.build_parser``).
COMMAND_HELP = {
    "model": (
        "model",
        "summarise a mechanism (kinematics and dynamics along a circle), check it",
    ),
    "reproduce": (
        "reproduce",
        "run APD and the coordination controller on the paper's experiment",
    ),
    "simulate": (
        "simulate",
        "run one experiment described in a TOML file",
    ),
    "stability": (
        "stability",
        "map the coordination controller's closed-loop stability over R and T_s",
    ),
    "sweep": (
        "sweep",
        "sweep controller options x scenarios x seeds and aggregate per cell",
    ),
    "tune": (
        "tune",
        "tune a law's options on plant draws, under a budget (resumable)",
    ),
    "compare": (
        "compare",
        "tune APD, coordination (both maps) and computed torque under one budget; "
        "compare them on held-out draws",
    ),
    "learn": (
        "learn",
        "iterative learning: repeat one experiment N trials, learning a feed-forward",
    ),
    "faults": (
        "faults",
        "fault study: thresholds, detection delays, reconfiguration, controllability map",
    ),
    "export_mjcf": (
        "export-mjcf",
        "write a mechanism as a MuJoCo model (MJCF XML)",
    ),
    "identify": (
        "identify",
        "identify joint friction (optionally inertia) from a log or a simulated plant",
    ),
    "calibrate": (
        "calibrate",
        "kinematic calibration (bases, link lengths, encoder offsets) from encoder logs",
    ),
    "bench": (
        "bench",
        "measure the speed of the model, the controller, the closed loop and a batch",
    ),
    "plot": (
        "plot",
        "re-draw the figures of a results folder (no rerun)",
    ),
    "animate": (
        "animate",
        "animate a results folder: the machine moving beside its live errors",
    ),
    "run": (
        "run",
        "run an experiment on a robot (or `rapm virtual-robot`) in real time",
    ),
    "virtual_robot": (
        "virtual-robot",
        "serve a simulated robot over UDP in real time (for `rapm run`)",
    ),
}


def command_parser(sub, module: str, **kwargs):
    """The subparser of ``cli/cmd_<module>.py`` (or its light stand-in): the command's
    name and one-line help from :data:`COMMAND_HELP`, ``kwargs`` to ``add_parser``."""
    name, help_ = COMMAND_HELP[module]
    return sub.add_parser(name, help=help_, **kwargs)


def preset_names() -> list[str]:
    """:func:`rapm.model.loading.preset_names` without importing the model package."""
    folder = resources.files("rapm") / "model" / "presets"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))
