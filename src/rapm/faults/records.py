"""Fault records: what fails, which chain, from when (frozen, self-validating).

A :class:`Fault` is a plain record of a kind of the registry (:mod:`.kinds`: side,
effect, magnitude check, random stream); :func:`rapm.simulation.plant_faults.apply_faults`
turns a tuple of them into plant wrappers, so a scenario, an experiment file, a sweep,
the batch API or a virtual robot can all carry the same records.

==================  ===================================================  ====================
kind                effect from ``start`` [s] on chain ``chain``         ``magnitude``
==================  ===================================================  ====================
``actuator_lost``   the actuator's torque is 0: the joint free-wheels     (unused)
                    with its friction
``actuator_seized`` the joint locks (a stiff, damped spring holds it at   stiffness [N m/rad]
                    its angle at ``start``: a seized harmonic drive)      (0: 1e4, estimate)
``derating``        the actuator delivers at most ``magnitude`` [N m]     limit [N m] (> 0)
``encoder_frozen``  the encoder keeps its reading at ``start``            (unused)
``encoder_bias``    the encoder reads ``magnitude`` [rad] too much        bias [rad]
``encoder_noise``   a burst of Gaussian noise, std ``magnitude`` [rad],   std [rad] (> 0)
                    plus, with probability ``spike_rate`` per sample, a
                    spike of 20 std (seeded by ``seed``)
``dropped_samples`` the encoder repeats its previous reading with         drop probability
                    probability ``magnitude`` per sample (seeded)         in (0, 1]
``robot_dies``      (a robot's, not a simulation's) the robot process     (unused)
                    exits ``start`` [s] after enabling
==================  ===================================================  ====================

``duration`` [s] (``inf``: to the end of the run) ends a transient fault. Chains are
numbered from 1 as in the paper.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from ..errors import ParameterError
from .kinds import KINDS, SEIZED_STIFFNESS, kind, kinds

#: The kinds a simulation applies (the plant's and the sensors'), and by side.
FAULT_KINDS = kinds("plant", "sensor")
ACTUATOR_KINDS = kinds("plant")
ENCODER_KINDS = kinds("sensor")
#: Kinds that act on a robot process (the virtual robot), not in a simulation.
ROBOT_KINDS = kinds("robot")

__all__ = [
    "ACTUATOR_KINDS",
    "ENCODER_KINDS",
    "FAULT_KINDS",
    "KINDS",
    "ROBOT_KINDS",
    "SEIZED_STIFFNESS",
    "Fault",
    "check_chains",
    "fault_from_dict",
]


@dataclass(frozen=True)
class Fault:
    """One fault: ``kind`` on chain ``chain`` (1-based) from ``start`` [s] for
    ``duration`` [s]."""

    kind: str
    chain: int = 1
    start: float = 0.5
    magnitude: float = 0.0
    duration: float = math.inf
    seed: int = 0
    spike_rate: float = 0.0

    def __post_init__(self):
        spec = kind(self.kind)
        if isinstance(self.chain, bool) or not isinstance(self.chain, int) or self.chain < 1:
            raise ParameterError("fault.chain", self.chain, "must be an integer >= 1 (1-based)")
        for f in ("start", "magnitude", "duration", "spike_rate"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v):
                raise ParameterError(f"fault.{f}", v, "must be a number")
        if not (math.isfinite(self.start) and self.start >= 0):
            raise ParameterError("fault.start", self.start, "must be a finite number >= 0 [s]")
        if not self.duration > 0:
            raise ParameterError("fault.duration", self.duration, "must be > 0 [s] (inf: forever)")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError("fault.seed", self.seed, "must be an integer >= 0")
        spec.validate(self.magnitude)
        if not 0 <= self.spike_rate <= 1:
            raise ParameterError("fault.spike_rate", self.spike_rate, "must be in [0, 1]")

    @property
    def index(self) -> int:
        """The chain's 0-based index."""
        return self.chain - 1

    def active(self, t: float) -> bool:
        """Whether the fault acts at time ``t`` [s]."""
        return self.start - 1e-12 <= t < self.start + self.duration - 1e-12

    def settings(self) -> dict:
        d = asdict(self)
        d["duration"] = None if math.isinf(self.duration) else self.duration
        return d


FAULT_KEYS = ("kind", "chain", "start", "magnitude", "duration", "seed", "spike_rate")


def fault_from_dict(d: dict, where: str = "fault") -> Fault:
    """A :class:`Fault` from a TOML table (``[[fault]]``); unknown keys are refused."""
    if not isinstance(d, dict):
        raise ParameterError(where, d, "must be a table of kind, chain, start, magnitude...")
    bad = sorted(set(d) - set(FAULT_KEYS))
    if bad:
        raise ParameterError(f"{where}.{bad[0]}", d[bad[0]], f"unknown key; allowed: {FAULT_KEYS}")
    if "kind" not in d:
        raise ParameterError(f"{where}.kind", None, f"is required, one of {FAULT_KINDS}")
    if d["kind"] in ROBOT_KINDS:
        raise ParameterError(
            f"{where}.kind",
            d["kind"],
            f"acts on a robot process, which a simulation has none of; one of {FAULT_KINDS}",
        )
    d = dict(d)
    if d.get("duration") is None:
        d.pop("duration", None)
    return Fault(**d)


def check_chains(faults, n: int) -> None:
    """Refuse a fault on a chain the mechanism does not have."""
    for f in faults:
        if f.chain > n:
            raise ParameterError("fault.chain", f.chain, f"the mechanism has chains 1..{n}")
