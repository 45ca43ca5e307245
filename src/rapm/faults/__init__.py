"""Faults and redundancy: fault records and plant wrappers (:mod:`.records`,
:mod:`.plant`), residual-based detection (:mod:`.detect`) and a law-agnostic
fault-tolerant controller wrapper (:mod:`.tolerant`). See docs/faults.md."""

from .detect import Thresholds
from .plant import apply_faults
from .records import FAULT_KINDS, Fault, fault_from_dict
from .tolerant import MODES, FaultTolerant, SafeStop, find_tolerant

__all__ = [
    "FAULT_KINDS",
    "MODES",
    "Fault",
    "FaultTolerant",
    "SafeStop",
    "Thresholds",
    "apply_faults",
    "fault_from_dict",
    "find_tolerant",
]
