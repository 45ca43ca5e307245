"""Plant wrappers that model the sensors; they compose around any plant."""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError


class QuantizedEncoders:
    """Rounds every encoder reading to a multiple of ``resolution`` [rad]
    (e.g. ``2 pi / 2**17`` for a 17-bit absolute encoder on the joint)."""

    def __init__(self, plant, resolution: float):
        if not (np.isfinite(resolution) and resolution > 0):
            raise ParameterError("encoder_resolution", resolution, "must be finite and > 0 [rad]")
        self.plant = plant
        self.n = plant.n
        self.resolution = float(resolution)

    def reset(self, qe, dqe) -> None:
        self.plant.reset(qe, dqe)

    def advance(self, tau, duration: float) -> None:
        self.plant.advance(tau, duration)

    def measure(self) -> np.ndarray:
        return np.round(self.plant.measure() / self.resolution) * self.resolution

    def state(self):
        return self.plant.state()

    def closure_residual(self) -> float:
        return self.plant.closure_residual()
