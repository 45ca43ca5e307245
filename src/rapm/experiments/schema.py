"""The structure and types of an experiment file, checked before anything is built.

An experiment file has up to three tables, ``[experiment]``, ``[trajectory]`` and
``[controller]``. :func:`read_experiment_file` reads it through
:func:`rapm.files.read_text` (so a binary, non-UTF-8, missing or non-regular file is
refused naming the file), parses the TOML, and checks that each section is a table
and that every ``[experiment]`` key has the right type and a finite value. The
values' ranges are checked by :class:`rapm.experiments.run.Experiment`, the
trajectory's parameters by :mod:`rapm.trajectories`, the controller's options by the
controller factory -- the law's own, and for every law the re-distribution keys
``preload``, ``distribution``, ``torque_limit``, ``flank_margin``, ``flank_signs``
(:data:`rapm.control.distribution.OPTION_KEYS`). Every refusal is a
:class:`rapm.errors.MechanismFileError` whose one-line message names the file and the
field (``experiment.duration = True: ...``).
"""

from __future__ import annotations

import math
import tomllib

from ..errors import MechanismFileError, ParameterError
from ..files import read_text

SECTIONS = ("experiment", "trajectory", "controller")

#: The keys of ``[experiment]`` and the type each must have.
EXPERIMENT_TYPES = {
    "mechanism": "string",
    "model": "string",
    "duration": "number",
    "sample_time": "number",
    "scenario": "string",
    "seed": "integer",
    "plant": "string",
    "substeps": "integer",
    "max_task_error": "number",
    "engine": "string",
    "integrator": "string",
    "fault_tolerance": "string",
    "fault_thresholds": "table",
}


#: The keys ``[experiment]`` may hold (each a field of rapm.experiments.run.Experiment,
#: or ``fault_tolerance``/``fault_thresholds``, which go into its scenario).
EXPERIMENT_KEYS = tuple(EXPERIMENT_TYPES)


def _allowed_keys() -> tuple[str, ...]:
    return EXPERIMENT_KEYS


def _check_type(field: str, value, kind: str) -> None:
    if kind == "string":
        if not isinstance(value, str) or not value.strip():
            raise ParameterError(field, value, "must be a non-empty string")
    elif kind == "integer":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(field, value, "must be an integer")
    elif kind == "table":
        if not isinstance(value, dict):
            raise ParameterError(field, value, "must be a table (key = value pairs)")
    elif kind == "number":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(field, value, "must be a number")
        if not math.isfinite(value):
            raise ParameterError(field, value, "must be a finite number (not nan or inf)")


def check_tables(data: dict) -> tuple[dict, dict | None, dict | None, list]:
    """``(experiment, trajectory, controller, faults)`` tables of a parsed experiment
    document (``None`` for an absent trajectory or controller, ``[]`` without
    ``[[fault]]`` tables), or a :class:`ParameterError`."""
    if not data:  # an empty file is a mistake, not the paper's experiment by default
        raise ParameterError(
            "experiment file",
            "",
            "is empty (no table): give at least [experiment], [trajectory] or [controller] "
            "(see examples/)",
        )
    unknown = sorted(set(data) - {*SECTIONS, "fault"})
    if unknown:
        raise ParameterError(
            unknown[0],
            data[unknown[0]],
            "unknown table; allowed: [experiment], [trajectory], [controller], [[fault]]",
        )
    faults = data.get("fault", [])
    if not isinstance(faults, list) or not all(isinstance(f, dict) for f in faults):
        raise ParameterError("fault", faults, "must be an array of tables [[fault]]")
    for name in SECTIONS:
        if name in data and not isinstance(data[name], dict):
            raise ParameterError(name, data[name], f"must be a table [{name}]")
    e = dict(data.get("experiment", {}))
    allowed = _allowed_keys()
    for key, value in e.items():
        if key not in allowed:
            raise ParameterError(
                f"experiment.{key}", value, f"unknown key; allowed: {', '.join(allowed)}"
            )
        kind = EXPERIMENT_TYPES.get(key)
        if kind is None:  # a key this module does not know yet: no NaN, inf or tables
            if isinstance(value, (dict, list)) or (
                isinstance(value, float) and not math.isfinite(value)
            ):
                raise ParameterError(
                    f"experiment.{key}", value, "must be a finite number or a string"
                )
        else:
            _check_type(f"experiment.{key}", value, kind)
    traj = data.get("trajectory")
    if traj is not None:
        kind = traj.get("kind")
        if not isinstance(kind, str):
            raise ParameterError("trajectory.kind", kind, "must be a string (the kind of path)")
        for key, value in traj.items():
            if isinstance(value, (dict, bool)) or (
                isinstance(value, float) and not math.isfinite(value)
            ):
                raise ParameterError(
                    f"trajectory.{key}", value, "must be a finite number, a point or a string"
                )
    return e, traj, data.get("controller"), faults


def read_experiment_file(path) -> tuple[dict, dict | None, dict | None, list]:
    """Read and structurally check an experiment file (see the module docstring)."""
    text = read_text(path, "experiment")
    where = str(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise MechanismFileError(where, f"not valid TOML: {exc}") from None
    try:
        return check_tables(data)
    except ParameterError as exc:
        raise MechanismFileError(where, str(exc)) from None
