"""The effects of the plant and sensor fault kinds (:mod:`rapm.faults.kinds`): wrappers
implementing :class:`rapm.simulation.base.Plant`, on the one
:class:`~rapm.simulation.wrappers.PlantWrapper` base (:data:`WRAPPERS`: kind -> class,
one for every kind of side ``"plant"`` or ``"sensor"``).

Each wrapper keeps its own clock (the sum of ``advance`` durations since ``reset``),
acts on one chain while its :class:`~.records.Fault` is active and otherwise passes
everything through, so they compose (several faults at once, in any order) around any
plant: the rigid model, MuJoCo, another wrapper. Actuator faults change the torques
the plant receives, encoder faults what ``measure`` returns; ``state`` and
``closure_residual`` are always the truth.

:func:`apply_faults` wraps a plant in all the records of a tuple.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..faults.kinds import stream
from ..faults.records import (
    ACTUATOR_KINDS,
    ENCODER_KINDS,
    FAULT_KINDS,
    ROBOT_KINDS,
    SEIZED_STIFFNESS,
    Fault,
)
from ..mechanism.kernels.point import wrap_angle
from .wrappers import PlantWrapper


class _PlantFault(PlantWrapper):
    """A :class:`~rapm.simulation.wrappers.PlantWrapper` with its own clock: ``self.t``
    is the plant time [s] of the current sample; ``_reset`` clears a fault's state."""

    def __init__(self, plant, fault: Fault):
        super().__init__(plant)
        self.fault = fault
        if fault.chain > plant.n:
            raise ParameterError("fault.chain", fault.chain, f"the plant has chains 1..{plant.n}")
        self.i = fault.index
        self.t = 0.0

    def reset(self, qe, dqe) -> None:
        super().reset(qe, dqe)
        self.t = 0.0
        self._reset()

    def _reset(self) -> None:
        pass

    def advance(self, tau, duration: float) -> None:
        super().advance(tau, duration)
        self.t += float(duration)

    def settings(self) -> dict:
        inner = getattr(self.plant, "settings", None)
        return {"fault": self.fault.settings(), "inner": inner() if inner else None}


class ActuatorLost(_PlantFault):
    """The actuator of the chain delivers no torque; its joint free-wheels with the
    plant's own friction (the rotor stays coupled through the gear)."""

    def advance(self, tau, duration: float) -> None:
        tau = np.array(tau, dtype=float)
        if self.fault.active(self.t):
            tau[self.i] = 0.0
        super().advance(tau, duration)


class TorqueDerating(_PlantFault):
    """The actuator delivers at most ``fault.magnitude`` [N m] in either direction."""

    def advance(self, tau, duration: float) -> None:
        tau = np.array(tau, dtype=float)
        if self.fault.active(self.t):
            lim = self.fault.magnitude
            tau[self.i] = min(max(tau[self.i], -lim), lim)
        super().advance(tau, duration)


class ActuatorSeized(_PlantFault):
    """The joint locks at its angle at ``fault.start``: the drive's torque is replaced by
    a stiff, damped spring ``-K (qa_i - q_lock) - D dqa_i`` (``K`` = ``fault.magnitude``
    or :data:`SEIZED_STIFFNESS`, damping ratio ~0.5 on a 0.05 kg m^2 joint), evaluated
    every ``duration / pieces`` from the true joint angle.

    The closed machine keeps one degree of freedom (O on the circle of the passive link
    about the locked elbow B_i): it cannot follow a planar path any more, so a
    controller must detect the seizure and stop.
    """

    def __init__(self, plant, fault: Fault, pieces: int = 20):
        super().__init__(plant, fault)
        self.K = fault.magnitude if fault.magnitude > 0 else SEIZED_STIFFNESS
        self.D = 2 * 0.5 * np.sqrt(self.K * 0.05)
        self.pieces = int(pieces)

    def _reset(self) -> None:
        self._lock = None

    def advance(self, tau, duration: float) -> None:
        if not self.fault.active(self.t):
            return super().advance(tau, duration)
        tau = np.array(tau, dtype=float)
        h = float(duration) / self.pieces
        q = self.plant.measure()[self.i]
        if self._lock is None:
            self._lock = q
            self._q_prev = q
        rate = wrap_angle(q - self._q_prev) / h if h > 0 else 0.0
        for _ in range(self.pieces):
            q = self.plant.measure()[self.i]
            if _ > 0:
                rate = wrap_angle(q - self._q_prev) / h
            self._q_prev = q
            tau[self.i] = -self.K * wrap_angle(q - self._lock) - self.D * rate
            self.plant.advance(tau, h)
        self.t += float(duration)


class _EncoderFault(_PlantFault):
    def measure(self) -> np.ndarray:
        qa = np.array(self.plant.measure(), dtype=float)
        if self.fault.active(self.t):
            qa[self.i] = self._reading(qa[self.i])
        else:
            self._idle(qa[self.i])
        return qa

    def _idle(self, q) -> None:
        pass


class EncoderFrozen(_EncoderFault):
    """The encoder keeps returning its reading at ``fault.start``."""

    def _reset(self) -> None:
        self._held = None

    def _reading(self, q):
        if self._held is None:
            self._held = q
        return self._held


class EncoderBias(_EncoderFault):
    """The encoder reads ``fault.magnitude`` [rad] too much (a slipped coupling)."""

    def _reading(self, q):
        return q + self.fault.magnitude


def _rng(fault: Fault) -> np.random.Generator:
    """The fault's own stream, keyed by its kind's name (:func:`rapm.faults.kinds.stream`)."""
    return stream(fault.kind, fault.seed, fault.chain)


class EncoderNoise(_EncoderFault):
    """Gaussian noise of std ``fault.magnitude`` [rad] and, with probability
    ``fault.spike_rate`` per reading, a spike of +-20 std (seeded by ``fault.seed``)."""

    def _reset(self) -> None:
        self._rng = _rng(self.fault)

    def _reading(self, q):
        s = self.fault.magnitude
        v = q + s * self._rng.standard_normal()
        if self.fault.spike_rate > 0 and self._rng.random() < self.fault.spike_rate:
            v += 20 * s * (1 if self._rng.random() < 0.5 else -1)
        return v


class DroppedSamples(_EncoderFault):
    """With probability ``fault.magnitude`` per reading the encoder's sample is lost and
    its previous reading is repeated (seeded by ``fault.seed``)."""

    def _reset(self) -> None:
        self._rng = _rng(self.fault)
        self._last = None

    def _idle(self, q) -> None:
        self._last = q

    def _reading(self, q):
        if self._last is not None and self._rng.random() < self.fault.magnitude:
            return self._last
        self._last = q
        return q


WRAPPERS = {
    "actuator_lost": ActuatorLost,
    "actuator_seized": ActuatorSeized,
    "derating": TorqueDerating,
    "encoder_frozen": EncoderFrozen,
    "encoder_bias": EncoderBias,
    "encoder_noise": EncoderNoise,
    "dropped_samples": DroppedSamples,
}


def apply_faults(plant, faults, kinds=FAULT_KINDS):
    """``plant`` wrapped in every fault of ``faults`` whose kind is in ``kinds``, in order;
    a robot's fault (:data:`~rapm.faults.records.ROBOT_KINDS`) is refused: a simulated
    plant has no robot process to act on."""
    for f in faults:
        if f.kind in ROBOT_KINDS:
            raise ParameterError("fault.kind", f.kind, "acts on a robot process, not a plant")
        if f.kind in kinds:
            plant = WRAPPERS[f.kind](plant, f)
    return plant


def apply_actuator_faults(plant, faults):
    return apply_faults(plant, faults, ACTUATOR_KINDS)


def apply_encoder_faults(plant, faults):
    return apply_faults(plant, faults, ENCODER_KINDS)
