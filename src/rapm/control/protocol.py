"""The controller protocol: what the closed loop asks of every controller.

Timing: at sample ``k`` (time ``t_k = k T_s``) the loop calls ``step(k, t_k, qa)``
with the encoder angles read at ``t_k``; the returned torques are held until
``t_{k+1}``. The simplest controller is a class with these members, constructed as
``Cls(model, trajectory, sample_time, **parameters)``; a law defined on
:class:`rapm.control.law.Law` gets them, and a compiled loop, for free.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Controller(Protocol):
    """A discrete-time controller: encoder angles in, actuator torques out."""

    name: str
    n: int

    def reset(self, qa: np.ndarray) -> None:
        """Forget all state; ``qa`` (n,) [rad] are the encoder readings at ``t = 0``."""
        ...

    def step(self, k: int, t: float, qa: np.ndarray) -> np.ndarray:
        """Actuator torques ``tau`` (n,) [N m] for sample ``k`` at time ``t`` [s] from the
        measured active-joint angles ``qa`` (n,) [rad]."""
        ...

    def signals(self) -> dict[str, np.ndarray]:
        """The last step's internal signals (e.g. ``qe_hat``), for logging."""
        ...
