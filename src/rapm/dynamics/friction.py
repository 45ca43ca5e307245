"""Friction of the active joints: Coulomb + viscous, with an optional Stribeck peak.

    f_ai = g_i(dqa_i) sgn(dqa_i) + F_vi dqa_i                          [N m]
    g_i(v) = F_ci + (F_si - F_ci) exp(-(v / v_si)^2)   (g_i = F_ci when v_si = 0)

``sgn`` is the sign function when ``smoothing = 0`` (the model the controllers
compensate with), and the *tanh smoothing* ``tanh(dqa_i / smoothing)`` when
``smoothing > 0`` [rad/s]; the smooth form keeps the right-hand side of the
equations of motion Lipschitz for fixed-step integration. ``F_c, F_v, F_s, v_s`` are
the columns ``FC, FV, FS, VS`` of the packed parameters
(:func:`rapm.model.derived.friction_constants`).

The Stribeck term skips ``exp`` once ``(v / v_s)^2 >= STRIBECK_CUTOFF`` (708): there
``exp(-r^2) < 3.3e-308`` would be a subnormal or zero, which libm computes on its slow
underflow path, and adding ``(F_s - F_c) exp(-r^2)`` to any Coulomb level above
1e-290 N m changes nothing, so the result is bit for bit the unclamped formula's.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import inline_kernel, kernel
from ..model.derived import friction_constants

#: ``(v / v_s)^2`` beyond which ``exp(-(v / v_s)^2)`` (< 3.3e-308) is not evaluated.
STRIBECK_CUTOFF = 708.0


@inline_kernel
def friction_one(P, i, v, smoothing):
    """Friction torque [N m] of active joint ``i`` at the rate ``v`` [rad/s]."""
    fc, fv, dfs, ivs = friction_constants(P, i)
    return friction_core(fc, fv, dfs, ivs, v, smoothing)


@inline_kernel
def friction_core(fc, fv, dfs, ivs, v, smoothing):
    """The body of :func:`friction_one` on scalars: ``dfs = F_s - F_c``, ``ivs = 1 / v_s``
    (0: no Stribeck effect)."""
    if smoothing > 0.0:
        sg = math.tanh(v * (1.0 / smoothing))
    elif v > 0.0:
        sg = 1.0
    elif v < 0.0:
        sg = -1.0
    else:
        sg = 0.0
    g = fc
    if ivs > 0.0:
        r = v * ivs
        r2 = r * r
        if r2 < STRIBECK_CUTOFF:  # else exp underflows (libm's slow path) to nothing
            g += dfs * math.exp(-r2)
    return g * sg + fv * v


@inline_kernel
def friction_core_slope(fc, fv, dfs, ivs, v, smoothing):
    """:func:`friction_core` and its derivative: ``(f, df/dv)`` [N m, N m s/rad].

    ``f`` is bit for bit :func:`friction_core`'s. With ``smoothing = 0`` the sign's
    derivative is taken as 0 (the jump is not differentiable).
    """
    if smoothing > 0.0:
        iv = 1.0 / smoothing
        sg = math.tanh(v * iv)
        dsg = (1.0 - sg * sg) * iv
    else:
        dsg = 0.0
        if v > 0.0:
            sg = 1.0
        elif v < 0.0:
            sg = -1.0
        else:
            sg = 0.0
    g = fc
    dg = 0.0
    if ivs > 0.0:
        r = v * ivs
        r2 = r * r
        if r2 < STRIBECK_CUTOFF:
            e = dfs * math.exp(-r2)
            g += e
            dg = -2.0 * r * ivs * e
    return g * sg + fv * v, dg * sg + g * dsg + fv


@kernel
def friction(P, dqa, smoothing):
    """Active-joint friction torques (n,) [N m] at the joint rates ``dqa`` (n,) [rad/s]."""
    n = P.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = friction_one(P, i, dqa[i], smoothing)
    return out


@kernel
def add_compensation(P, tau, dqa, dqad, mode):
    """``tau`` (n,) plus the model friction at the measured rates ``dqa`` (``mode`` 0),
    at the desired rates ``dqad`` (1), or nothing (2): the controllers' joint-space
    friction compensation (unsmoothed sign). In place (and returned); allocates
    nothing."""
    if mode == 0:
        for i in range(tau.shape[0]):
            tau[i] += friction_one(P, i, dqa[i], 0.0)
    elif mode == 1:
        for i in range(tau.shape[0]):
            tau[i] += friction_one(P, i, dqad[i], 0.0)
    return tau
