"""Controller wrappers that model the real-time computer and the drives; they compose
(``TorqueSaturation(OneSampleDelay(APD(...)), 60.0)``) around any controller.

Each known wrapper also describes itself to the closed loop (:meth:`drive`), which then
applies the same kernels (:func:`delay_push`, :func:`saturate`) itself -- compiled or
not -- instead of calling the wrapper's ``step``; a wrapper the loop does not know is
run through its ``step`` like any controller.
"""

from __future__ import annotations

import numpy as np

from .._jit import inline_kernel
from ..errors import ParameterError
from .protocol import prepare


@inline_kernel
def delay_push(pending, u):
    """A pure delay line: ``pending`` (d, n) holds the last ``d`` commands, oldest first.
    ``u`` (n,) goes in; the oldest comes out into ``u`` (in place). ``d = 0``: no delay."""
    d = pending.shape[0]
    if d == 0:
        return
    n = u.shape[0]
    for i in range(n):
        out = pending[0, i]
        for j in range(d - 1):
            pending[j, i] = pending[j + 1, i]
        pending[d - 1, i] = u[i]
        u[i] = out


@inline_kernel
def saturate(u, limit):
    """Clip ``u`` (n,) to ``[-limit_i, limit_i]`` in place (``limit`` may be ``inf``)."""
    for i in range(u.shape[0]):
        if u[i] > limit[i]:
            u[i] = limit[i]
        elif u[i] < -limit[i]:
            u[i] = -limit[i]


class ControllerWrapper:
    """Base of every controller wrapper (the drive models here, the fault-tolerant
    controller of :mod:`rapm.faults.tolerant`, the hardware safety layer): forwards
    ``reset``, ``prepare``, ``signals``, ``settings`` and the identity attributes (``n``,
    ``name``, ``sample_time``) to ``inner``, written once here.

    A wrapper defines ``step(k, t, qa)`` and overrides only what it adds: a ``reset``
    that also clears its own state calls ``super().reset(qa)``; ``settings`` and
    ``signals`` that add entries start from ``super()``'s. :meth:`drive` tells the
    closed loop whether it may apply the wrapper itself (the drive models) or must call
    its ``step`` (None, the default)."""

    def __init__(self, inner):
        self.inner = inner
        self.n = inner.n
        self.name = getattr(inner, "name", type(inner).__name__)
        if hasattr(inner, "sample_time"):
            self.sample_time = inner.sample_time

    def reset(self, qa) -> None:
        self.inner.reset(qa)

    def prepare(self) -> None:
        prepare(self.inner)

    def signals(self) -> dict:
        return self.inner.signals()

    def settings(self) -> dict:
        fn = getattr(self.inner, "settings", None)
        return fn() if fn is not None else {}

    def drive(self):
        """``{"delay": samples, "limit": (n,)}`` contributions of this wrapper to the
        loop's drive model, or None if the loop must call :meth:`step`."""
        return None


class OneSampleDelay(ControllerWrapper):
    """The torque computed from sample ``k`` is applied from ``t_{k+1}`` (computation
    delay); during the first sample the drives output zero."""

    def reset(self, qa) -> None:
        super().reset(qa)
        self._pending = np.zeros((1, self.n))

    def step(self, k, t, qa) -> np.ndarray:
        u = np.array(self.inner.step(k, t, qa), dtype=float)
        delay_push(self._pending, u)
        return u

    def drive(self):
        return {"delay": 1}


class TorqueSaturation(ControllerWrapper):
    """Clips each actuator torque to ``[-limit_i, limit_i]`` [N m]."""

    def __init__(self, inner, limit):
        super().__init__(inner)
        lim = np.broadcast_to(np.asarray(limit, dtype=float), (self.n,)).copy()
        if not np.all(np.isfinite(lim)) or np.any(lim <= 0):
            raise ParameterError("torque_limit", limit, "must be finite and > 0 [N m]")
        self.limit = lim

    def step(self, k, t, qa) -> np.ndarray:
        u = np.array(self.inner.step(k, t, qa), dtype=float)
        saturate(u, self.limit)
        return u

    def drive(self):
        return {"limit": self.limit}
