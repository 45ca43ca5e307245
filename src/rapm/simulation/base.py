"""The two protocols every plant and every controller implement.

A sampled-data loop (:mod:`rapm.simulation.loop`) only ever talks to these, so every
controller runs on every plant (rigid model, MuJoCo, a wrapped one) unchanged.

Timing contract, sample ``k`` at ``t_k = k T_s``: the loop reads
``qa = plant.measure()``, asks ``tau = controller.step(k, t_k, qa)``, and holds
``tau`` on the plant for one sample with ``plant.advance(tau, T_s)`` (zero-order hold).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from ..control.protocol import Controller  # the controller protocol lives with the controllers


@runtime_checkable
class Plant(Protocol):
    """The machine being controlled (simulated).

    ``n`` actuators. ``reset`` assembles it at rest or moving; ``advance`` integrates
    it under held torques; ``measure`` returns what the encoders read.
    """

    n: int

    def reset(self, qe: np.ndarray, dqe: np.ndarray) -> None:
        """Place the machine at task position ``qe`` (2,) [m] with velocity ``dqe`` [m/s]."""
        ...

    def advance(self, tau: np.ndarray, duration: float) -> None:
        """Apply the actuator torques ``tau`` (n,) [N m], held, for ``duration`` [s].

        Raises :class:`PlantFailure` if the machine leaves its workspace or diverges.
        """
        ...

    def measure(self) -> np.ndarray:
        """Encoder readings: active-joint angles ``qa`` (n,) [rad]."""
        ...

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """The true task position and velocity ``(qe (2,), dqe (2,))`` (ground truth for
        the metrics; no controller may use it)."""
        ...

    def closure_residual(self) -> float:
        """Largest separation [m] between the chains' tips (0 for a rigid plant)."""
        ...


class PlantKernels(NamedTuple):
    """A plant's compiled form, for the closed loop to run it compiled end to end.

    Each kernel takes ``data`` first: ``measure(data, qa) -> status`` writes the encoder
    readings into ``qa`` (n,); ``advance(data, tau, dt) -> status`` integrates under the
    held torques; ``truth(data, qe, dqe)`` writes the true task state; ``closure(data)
    -> float``. A status is -1 (fine), a chain index >= 0 (it left its reach), or a
    negative code explained by ``messages``.
    """

    measure: object
    advance: object
    truth: object
    closure: object
    data: tuple
    messages: dict


__all__ = ["Controller", "Plant", "PlantFailure", "PlantKernels"]


class PlantFailure(RuntimeError):
    """The plant cannot be integrated further (left the workspace, or non-finite state)."""
