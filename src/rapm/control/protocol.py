"""The controller protocol: what the closed loop asks of every controller.

Timing: at sample ``k`` (time ``t_k = k T_s``) the loop calls ``step(k, t_k, qa)``
with the encoder angles read at ``t_k``; the returned torques are held until
``t_{k+1}``. The simplest controller is a class with these members, constructed as
``Cls(model, trajectory, sample_time, **parameters)``; a law defined on
:class:`rapm.control.law.Law` gets them, and a compiled loop, for free.

One member is optional: ``prepare()``, called after ``reset`` by a loop whose first
``step`` must be as cheap as the others (the real-time runner), does there whatever a
first step would otherwise do once (a :class:`~rapm.control.law.Law` sets up its
compiled entry, ~0.13 ms). :func:`prepare` calls it where it exists; wrappers forward it.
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


def prepare(ctl) -> None:
    """Call ``ctl.prepare()`` if the controller has one (see the module): after
    ``reset``, before a first ``step`` that must not pay for set-up."""
    fn = getattr(ctl, "prepare", None)
    if fn is not None:
        fn()
