"""Faults and redundancy: the fault registry (:mod:`.kinds`: every kind's side, effect,
check and random stream) and the fault records (:mod:`.records`), residual-based
detection (:mod:`.detect`) and a law-agnostic fault-tolerant controller wrapper
(:mod:`.tolerant`). The plant and sensor kinds' effects are plant wrappers in
:mod:`rapm.simulation.plant_faults`. See docs/faults.md."""

from .detect import Thresholds
from .kinds import KINDS, FaultKind
from .records import FAULT_KINDS, Fault, fault_from_dict
from .tolerant import MODES, FaultTolerant, SafeStop, find_tolerant

__all__ = [
    "FAULT_KINDS",
    "KINDS",
    "MODES",
    "Fault",
    "FaultKind",
    "FaultTolerant",
    "SafeStop",
    "Thresholds",
    "fault_from_dict",
    "find_tolerant",
]
