"""Plant wrappers that model the sensors; they compose around any plant.

A known wrapper describes itself to the closed loop (:meth:`QuantizedEncoders.sensor`),
which then applies the same kernel (:func:`quantize`) itself, compiled or not.
"""

from __future__ import annotations

import numpy as np

from .._jit import inline_kernel
from ..errors import ParameterError


@inline_kernel
def quantize(qa, resolution):
    """Round each reading of ``qa`` (n,) to a multiple of ``resolution`` [rad], in place
    (``resolution = 0``: exact encoders). Ties go to the even count (``np.rint``, what
    ``np.round`` does; numba compiles ``np.round``'s ``decimals`` path too)."""
    if resolution > 0.0:
        for i in range(qa.shape[0]):
            qa[i] = np.rint(qa[i] / resolution) * resolution


class PlantWrapper:
    """Base of every plant wrapper (the sensor models here, the plant faults of
    :mod:`rapm.simulation.plant_faults`): forwards the plant protocol (``reset``, ``advance``,
    ``measure``, ``state``, ``closure_residual``), ``n`` and ``settings`` to ``plant``,
    written once here. A wrapper overrides only what it changes (a fault: the torques
    ``advance`` passes on, or what ``measure`` returns), calling ``super()``'s;
    :meth:`sensor` tells the closed loop whether it may apply the wrapper itself
    (None, the default: it calls the wrapper)."""

    def __init__(self, plant):
        self.plant = plant
        self.n = plant.n

    def reset(self, qe, dqe) -> None:
        self.plant.reset(qe, dqe)

    def advance(self, tau, duration: float) -> None:
        self.plant.advance(tau, duration)

    def measure(self) -> np.ndarray:
        return self.plant.measure()

    def state(self):
        return self.plant.state()

    def closure_residual(self) -> float:
        return self.plant.closure_residual()

    def sensor(self):
        """``{"resolution": rad}`` if the loop may apply this wrapper itself, else None."""
        return None


class QuantizedEncoders(PlantWrapper):
    """Rounds every encoder reading to a multiple of ``resolution`` [rad]
    (e.g. ``2 pi / 2**17`` for a 17-bit absolute encoder on the joint)."""

    def __init__(self, plant, resolution: float):
        if not (np.isfinite(resolution) and resolution > 0):
            raise ParameterError("encoder_resolution", resolution, "must be finite and > 0 [rad]")
        super().__init__(plant)
        self.resolution = float(resolution)

    def measure(self) -> np.ndarray:
        qa = np.array(self.plant.measure(), dtype=float)
        quantize(qa, self.resolution)
        return qa

    def sensor(self):
        return {"resolution": self.resolution}
