"""The fault registry: every fault kind once, with its side, its effect, what its
``magnitude`` means and how it is checked, and its random stream.

A kind's **side** says what it acts on:

* ``"plant"`` -- the drives: the torques the plant receives (a plant wrapper of
  :mod:`rapm.simulation.plant_faults`);
* ``"sensor"`` -- the encoders: what the plant's ``measure`` returns (a plant wrapper
  too, applied after the encoder quantisation);
* ``"robot"`` -- the machine's own process (the virtual robot of
  :mod:`rapm.hardware.virtual`); a simulation has none, so an experiment file refuses it.

The contract of a kind (what an implementer of its effect must do): from ``start`` [s]
(the plant's clock: the sum of ``advance`` durations since ``reset``; the robot's: time
since enabling) for ``duration`` [s], on chain ``chain`` (1-based), do what ``effect``
says with ``magnitude`` as ``magnitude_means`` says, and otherwise pass everything
through; a kind that draws random numbers draws them from :func:`stream` only.

The random stream of a fault is keyed by its kind's **name**, its seed and its chain
(never by the kind's position in a list, so adding a kind changes no other kind's noise).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

SIDES = ("plant", "sensor", "robot")


def _any(m: float) -> bool:
    return True


@dataclass(frozen=True)
class FaultKind:
    """One fault kind (see the module docstring): ``check(magnitude)`` is True for an
    allowed magnitude, else the fault is refused with ``requires``."""

    name: str
    side: str
    effect: str
    magnitude_means: str = "(unused)"
    check: Callable[[float], bool] = _any
    requires: str = ""
    random: bool = False

    def __post_init__(self):
        if self.side not in SIDES:
            raise ParameterError(f"fault kind {self.name}.side", self.side, f"one of {SIDES}")

    def validate(self, magnitude: float) -> None:
        """Refuse a ``magnitude`` this kind does not allow (naming ``fault.magnitude``)."""
        if not self.check(magnitude):
            raise ParameterError("fault.magnitude", magnitude, self.requires)


#: Torsional stiffness of a seized joint [N m/rad] when ``magnitude`` is 0: the order of a
#: harmonic drive's (an **estimate**, no published value for the paper's machine).
SEIZED_STIFFNESS = 1.0e4

#: Every kind, in the order the documentation lists them.
KINDS: dict[str, FaultKind] = {
    k.name: k
    for k in (
        FaultKind(
            "actuator_lost",
            "plant",
            "the actuator's torque is 0: the joint free-wheels with its friction",
        ),
        FaultKind(
            "actuator_seized",
            "plant",
            "the joint locks (a stiff, damped spring holds it at its angle at start)",
            "stiffness [N m/rad] (0: SEIZED_STIFFNESS, an estimate)",
            lambda m: math.isfinite(m) and m >= 0,
            "a stiffness >= 0 [N m/rad] (0: default)",
        ),
        FaultKind(
            "derating",
            "plant",
            "the actuator delivers at most magnitude [N m] in either direction",
            "limit [N m] (> 0)",
            lambda m: math.isfinite(m) and m > 0,
            "derating needs a torque limit > 0 [N m]",
        ),
        FaultKind("encoder_frozen", "sensor", "the encoder keeps its reading at start"),
        FaultKind(
            "encoder_bias",
            "sensor",
            "the encoder reads magnitude [rad] too much (a slipped coupling, a wrong offset)",
            "bias [rad]",
            math.isfinite,
            "an encoder bias must be finite [rad]",
        ),
        FaultKind(
            "encoder_noise",
            "sensor",
            "Gaussian noise of std magnitude [rad] plus, with probability spike_rate per "
            "reading, a spike of 20 std",
            "std [rad] (> 0)",
            lambda m: math.isfinite(m) and m > 0,
            "a noise std > 0 [rad]",
            random=True,
        ),
        FaultKind(
            "dropped_samples",
            "sensor",
            "with probability magnitude per reading the encoder repeats its previous one",
            "drop probability in (0, 1]",
            lambda m: 0 < m <= 1,
            "a drop probability in (0, 1]",
            random=True,
        ),
        FaultKind(
            "robot_dies",
            "robot",
            "the robot process exits without a word at start [s] after enabling",
        ),
    )
}


def kind(name, field: str = "fault.kind") -> FaultKind:
    """The :class:`FaultKind` called ``name``, or a :class:`ParameterError` listing all."""
    if not isinstance(name, str) or name not in KINDS:
        raise ParameterError(field, name, f"must be one of {tuple(KINDS)}")
    return KINDS[name]


def kinds(*sides: str) -> tuple[str, ...]:
    """The names of the kinds on ``sides`` (all kinds without arguments), in order."""
    return tuple(k for k, v in KINDS.items() if not sides or v.side in sides)


def stream_key(name: str) -> int:
    """The kind's part of a stream's seed: the first 4 bytes of SHA-256 of its name."""
    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:4], "big")


def stream(name: str, seed: int, chain: int) -> np.random.Generator:
    """The random stream of a fault of kind ``name`` with ``seed`` on ``chain``:
    ``SeedSequence([seed, chain, stream_key(name)])`` (by name, not by position)."""
    return np.random.default_rng(np.random.SeedSequence([seed, chain, stream_key(name)]))
