"""The Stribeck term's underflow cut-off changes nothing, and the friction slope the
semi-implicit integrator uses is the derivative of the friction."""

import math

import numpy as np
import pytest

from rapm.dynamics.friction import STRIBECK_CUTOFF, friction_core, friction_core_slope


def _unclamped(fc, fv, dfs, ivs, v, smoothing):
    """The friction law with ``exp`` evaluated everywhere (the formula before the cut-off)."""
    sg = math.tanh(v * (1.0 / smoothing)) if smoothing > 0 else float(np.sign(v))
    g = fc
    if ivs > 0.0:
        r = v * ivs
        g += dfs * math.exp(-r * r)
    return g * sg + fv * v


RATES = np.concatenate(
    [
        np.linspace(-3.0, 3.0, 2001),
        # straddle the cut-off: (v / v_s)^2 = 708 at v = 0.02 sqrt(708) = 0.532 rad/s
        0.02 * math.sqrt(STRIBECK_CUTOFF) * (1 + np.linspace(-1e-3, 1e-3, 201)),
        -0.02 * math.sqrt(STRIBECK_CUTOFF) * (1 + np.linspace(-1e-3, 1e-3, 201)),
        [1e3, -1e3, 1e-300, 0.0],
    ]
)


@pytest.mark.parametrize("smoothing", [0.0, 1e-3])
@pytest.mark.parametrize("fc", [1e-3, 0.35, 2.0])
def test_cutoff_is_bit_for_bit(fc, smoothing):
    fv, dfs, ivs = 0.05, 0.3 * fc, 1.0 / 0.02
    for v in RATES:
        a = friction_core(fc, fv, dfs, ivs, float(v), smoothing)
        b = _unclamped(fc, fv, dfs, ivs, float(v), smoothing)
        assert a == b, (v, a, b)
        assert friction_core.py_func(fc, fv, dfs, ivs, float(v), smoothing) == b
        # the slope kernel's force is the same number
        assert friction_core_slope(fc, fv, dfs, ivs, float(v), smoothing)[0] == b


def test_cutoff_lies_where_exp_underflows():
    assert math.exp(-STRIBECK_CUTOFF) < 2.3e-308 * 1.5  # at the edge of the normal range
    assert math.exp(-(STRIBECK_CUTOFF - 1.0)) > 2.2250738585072014e-308  # still normal


@pytest.mark.parametrize("smoothing", [1e-3, 1e-2])
def test_slope_is_the_derivative(smoothing):
    fc, fv, dfs, ivs = 0.35, 0.05, 0.1, 1.0 / 0.02
    for v in np.linspace(-0.2, 0.2, 41) + 1.234e-4:
        h = 1e-7 * max(smoothing, abs(v))
        fd = (
            friction_core(fc, fv, dfs, ivs, v + h, smoothing)
            - friction_core(fc, fv, dfs, ivs, v - h, smoothing)
        ) / (2 * h)
        slope = friction_core_slope(fc, fv, dfs, ivs, v, smoothing)[1]
        assert slope == pytest.approx(fd, rel=1e-5, abs=1e-6 * fc / smoothing)
        assert slope >= fv - 2.0 * dfs * ivs  # tanh part non-negative
