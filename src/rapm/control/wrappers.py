"""Controller wrappers that model the real-time computer and the drives; they compose
(``TorqueSaturation(OneSampleDelay(APD(...)), 60.0)``) around any controller."""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError


class _Wrapper:
    def __init__(self, inner):
        self.inner = inner
        self.n = inner.n
        self.name = inner.name

    def reset(self, qa) -> None:
        self.inner.reset(qa)

    def signals(self) -> dict:
        return self.inner.signals()

    def settings(self) -> dict:
        return self.inner.settings()


class OneSampleDelay(_Wrapper):
    """The torque computed from sample ``k`` is applied from ``t_{k+1}`` (computation
    delay); during the first sample the drives output zero."""

    def reset(self, qa) -> None:
        super().reset(qa)
        self._pending = np.zeros(self.n)

    def step(self, k, t, qa) -> np.ndarray:
        out = self._pending
        self._pending = np.asarray(self.inner.step(k, t, qa), dtype=float)
        return out


class TorqueSaturation(_Wrapper):
    """Clips each actuator torque to ``[-limit_i, limit_i]`` [N m]."""

    def __init__(self, inner, limit):
        super().__init__(inner)
        lim = np.broadcast_to(np.asarray(limit, dtype=float), (self.n,)).copy()
        if not np.all(np.isfinite(lim)) or np.any(lim <= 0):
            raise ParameterError("torque_limit", limit, "must be finite and > 0 [N m]")
        self.limit = lim

    def step(self, k, t, qa) -> np.ndarray:
        return np.clip(self.inner.step(k, t, qa), -self.limit, self.limit)
