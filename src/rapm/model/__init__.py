"""Mechanism description: parameter records, their array layout, and mechanism files."""

from .loading import dumps, load_parameters, parameters_from_dict, preset_names, preset_path
from .parameters import ChainParameters, MechanismParameters

__all__ = [
    "ChainParameters",
    "MechanismParameters",
    "dumps",
    "load_parameters",
    "parameters_from_dict",
    "preset_names",
    "preset_path",
]
