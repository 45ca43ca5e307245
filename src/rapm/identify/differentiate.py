"""Velocities and accelerations from sampled positions: the named, documented filters.

Offline identification may look ahead, so both filters are zero-phase (non-causal):

``"butterworth"`` (default)
    A Butterworth low-pass of order ``order`` (default 4) and cut-off ``cutoff_hz``
    (default 10 Hz), run forward and backward (``scipy.signal.sosfiltfilt``, odd
    extension at the ends): zero phase, magnitude ``|H(f)|^2`` (order doubled, -6 dB at
    the cut-off). The filtered signal is then differentiated by second-order central
    differences (``numpy.gradient``, one-sided at the ends), twice for the acceleration.
``"savgol"``
    A Savitzky-Golay filter (``scipy.signal.savgol_filter``): local least-squares
    polynomials of degree ``polyorder`` (default 3) over a centred window of
    ``window_s`` seconds (rounded up to an odd number of samples), whose value and
    first and second derivatives give position, velocity and acceleration.

Both need uniform sampling (the log reader checks it). Samples within
``edge_s`` of either end carry the filters' end transients; the identification drops
them (:attr:`Differentiator.trim`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from ..errors import ParameterError

METHODS = ("butterworth", "savgol")


@dataclass(frozen=True)
class Differentiator:
    """A zero-phase filter/differentiator; see the module docstring.

    ``edge_s`` [s]: length dropped at each end (default: ``3 / cutoff_hz`` for the
    Butterworth filter, the window length for Savitzky-Golay).
    """

    method: str = "butterworth"
    cutoff_hz: float = 10.0
    order: int = 4
    window_s: float = 0.1
    polyorder: int = 3
    edge_s: float | None = None

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ParameterError("method", self.method, f"must be one of {', '.join(METHODS)}")
        if not (math.isfinite(self.cutoff_hz) and self.cutoff_hz > 0):
            raise ParameterError("cutoff_hz", self.cutoff_hz, "must be a finite number > 0 [Hz]")
        if int(self.order) < 1:
            raise ParameterError("order", self.order, "must be an integer >= 1")
        if not (math.isfinite(self.window_s) and self.window_s > 0):
            raise ParameterError("window_s", self.window_s, "must be a finite number > 0 [s]")
        if int(self.polyorder) < 2:
            raise ParameterError(
                "polyorder", self.polyorder, "must be >= 2 (the acceleration is its 2nd derivative)"
            )

    @property
    def name(self) -> str:
        if self.method == "butterworth":
            return (
                f"zero-phase Butterworth low-pass (order {self.order}, forward-backward), "
                f"cut-off {self.cutoff_hz:g} Hz, then central differences"
            )
        return f"Savitzky-Golay (degree {self.polyorder}, window {self.window_s:g} s)"

    @property
    def edge(self) -> float:
        """Seconds dropped at each end of the record."""
        if self.edge_s is not None:
            return float(self.edge_s)
        return 3.0 / self.cutoff_hz if self.method == "butterworth" else float(self.window_s)

    def correlation_samples(self, dt: float) -> int:
        """Samples over which the filter correlates its output errors (the lag of the
        HAC covariance of :mod:`rapm.identify.friction`)."""
        if self.method == "butterworth":
            return max(1, math.ceil(2.0 / (self.cutoff_hz * dt)))
        return max(1, self.window_samples(dt))

    def window_samples(self, dt: float) -> int:
        w = math.ceil(self.window_s / dt)
        return w + 1 if w % 2 == 0 else w

    def trim(self, dt: float) -> int:
        """Samples dropped at each end."""
        return math.ceil(self.edge / dt)

    def min_samples(self, dt: float) -> int:
        """Fewest samples the filter can work with."""
        if self.method == "butterworth":
            return 2 * self.trim(dt) + 3 * (2 * int(self.order) + 1) + 1
        return max(2 * self.trim(dt) + 1, self.window_samples(dt) + 1)

    def lowpass(self, x: np.ndarray, dt: float) -> np.ndarray:
        """The filter alone (no differentiation) along axis 0: the parallel filter."""
        return self.apply(x, dt, derivatives=False)[0]

    def apply(
        self, x: np.ndarray, dt: float, derivatives: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """``(x_filtered, dx, ddx)`` along axis 0 of ``x`` (N, ...) sampled every ``dt`` s."""
        x = np.asarray(x, dtype=float)
        if self.method == "butterworth":
            nyq = 0.5 / dt
            if self.cutoff_hz >= nyq:
                raise ParameterError(
                    "cutoff_hz",
                    self.cutoff_hz,
                    f"must be below the Nyquist frequency {nyq:g} Hz of the log",
                )
            sos = signal.butter(int(self.order), self.cutoff_hz / nyq, output="sos")
            xf = signal.sosfiltfilt(sos, x, axis=0)
            if not derivatives:
                return xf, None, None
            dx = np.gradient(xf, dt, axis=0, edge_order=2)
            ddx = np.gradient(dx, dt, axis=0, edge_order=2)
            return xf, dx, ddx
        w = self.window_samples(dt)
        if w <= self.polyorder:
            raise ParameterError(
                "window_s", self.window_s, f"spans {w} samples: needs more than polyorder"
            )
        kw = dict(window_length=w, polyorder=int(self.polyorder), axis=0, mode="interp")
        xf = signal.savgol_filter(x, deriv=0, **kw)
        if not derivatives:
            return xf, None, None
        dx = signal.savgol_filter(x, deriv=1, delta=dt, **kw)
        ddx = signal.savgol_filter(x, deriv=2, delta=dt, **kw)
        return xf, dx, ddx
