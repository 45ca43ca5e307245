"""A compliant transmission (harmonic drive) between a chain's motor and its active link.

Without one (``ChainParameters.transmission is None``, the default) the motor and the
link are one rigid body, as the rigid plant has always assumed. With one, the motor
side has its own angle ``theta_m`` and rate ``dtheta_m`` [rad, rad/s] and carries the
chain's rotor inertia ``rotor_inertia`` and friction; the link side carries the link
inertias. The model is *link-referenced*: ``theta_m`` is the motor angle divided by the
gear ratio (gear ratio 1 as far as rapm is concerned), with the same zero as the
link's absolute angle ``theta``, so a rigid transmission has ``theta_m = theta``.

The transmitted torque [N m], with the twist ``delta = theta_m - theta`` [rad]:

    tau_t = T(z(delta)) + gear_damping * z'(delta) * d(delta)/dt

* ``T`` is the stiffening torque-twist curve of a harmonic-drive datasheet, odd in its
  argument: slope ``K1`` up to the torque ``T1``, ``K2`` up to ``T2``, ``K3`` beyond
  (``gear_stiffness = [K1, K2, K3]`` [N m/rad], ``gear_torque_breaks = [T1, T2]`` [N m];
  one, two or three slopes, one break fewer than slopes). The twists at the breaks are
  ``phi1 = T1 / K1`` and ``phi2 = phi1 + (T2 - T1) / K2``.
* ``z`` is the dead zone of the backlash ``b`` (``backlash`` [rad], the total play):
  ``z = 0`` while ``|delta| <= b/2 - w/2``, ``z = sign(delta) (|delta| - b/2)`` once
  ``|delta| >= b/2 + w/2``, and between them the C1 quadratic blend
  ``sign(delta) (s + w/2)^2 / (2 w)`` with ``s = |delta| - b/2``, of smoothing width
  ``w = backlash_smoothing`` [rad] (default ``min(b, DEFAULT_BACKLASH_SMOOTHING)``;
  ``0 < w <= b``). Inside the play (``|delta| <= (b - w)/2``) no torque is transmitted,
  exactly, spring and damper alike. Without backlash ``z(delta) = delta``.
* The spring is conservative: its potential is ``U(delta) = int_0^delta T(z(s)) ds``
  (:func:`spring_energy`); the damper dissipates
  ``gear_damping z'(delta) (d(delta)/dt)^2 >= 0`` [W].

``encoder`` says what the chain's encoder reads: ``"link"`` (the default, today's
meaning of ``qa``: the link's angle) or ``"motor"`` (the motor angle, link-referenced:
``theta_m`` plus the chain's ``encoder_offset``).

Hysteresis (the datasheets' "hysteresis loss") is not modelled; ``gear_damping`` is a
viscous stand-in for the structural damping.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

#: The backlash smoothing width when not given [rad] (capped at the backlash itself):
#: 2e-5 rad is 7 % of a harmonic drive's typical 1 arcmin (2.9e-4 rad) lost motion.
DEFAULT_BACKLASH_SMOOTHING = 2e-5

ENCODERS = ("link", "motor")

#: Columns of the packed transmission row (:meth:`Transmission.packed`).
GON = 0  # 1: compliant transmission, 0: rigid (the rest unused)
GK1 = 1  # K1 [N m/rad]
GK2 = 2  # K2 [N m/rad] (= K1 with one slope)
GK3 = 3  # K3 [N m/rad] (= K2 with two slopes)
GT1 = 4  # T1 [N m] (inf with one slope)
GT2 = 5  # T2 [N m] (inf with fewer than three slopes)
GP1 = 6  # phi1 = T1 / K1 [rad]
GP2 = 7  # phi2 = phi1 + (T2 - T1) / K2 [rad]
GD = 8  # damping [N m s/rad]
GH = 9  # half the backlash b/2 [rad]
GW = 10  # smoothing width w [rad] (0 without backlash)
GJM = 11  # motor-side inertia: the chain's rotor_inertia [kg m^2]
GENC = 12  # encoder: 0 link, 1 motor
GCOL = 13


def _number(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(name, value, "must be a number")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(name, value, "must be a finite number")
    return v


def _numbers(name: str, value: object) -> tuple[float, ...]:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (_number(name, value),)
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise ParameterError(name, value, "must be a number or a list of numbers")
    return tuple(_number(f"{name}[{j}]", v) for j, v in enumerate(value))


@dataclass(frozen=True)
class Transmission:
    """A chain's compliant transmission (see the module docstring for the model).

    ``stiffness`` [N m/rad]: 1 to 3 slopes ``K1, K2, K3 > 0``; ``torque_breaks`` [N m]:
    ``len(stiffness) - 1`` torques ``0 < T1 < T2`` where the slope changes; ``damping``
    [N m s/rad] >= 0; ``backlash`` [rad] >= 0, the total play; ``backlash_smoothing``
    [rad], ``0 < w <= backlash`` (``None``: ``min(backlash,
    DEFAULT_BACKLASH_SMOOTHING)``); ``encoder`` ``"link"`` or ``"motor"``. Field names in
    messages are the mechanism file's keys (``gear_stiffness``, ...).
    """

    stiffness: tuple[float, ...]
    torque_breaks: tuple[float, ...] = ()
    damping: float = 0.0
    backlash: float = 0.0
    backlash_smoothing: float | None = None
    encoder: str = "link"

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        k = _numbers("gear_stiffness", self.stiffness)
        if not 1 <= len(k) <= 3:
            raise ParameterError(
                "gear_stiffness",
                list(k),
                "must be one number or a list of 1 to 3 slopes [K1, K2, K3] [N m/rad]",
            )
        for j, kj in enumerate(k):
            if kj <= 0.0:
                raise ParameterError(
                    "gear_stiffness" if len(k) == 1 else f"gear_stiffness[{j}]",
                    kj,
                    "must be a finite number > 0 [N m/rad]",
                )
        set_(self, "stiffness", k)
        tb = self.torque_breaks
        empty = tb is None or (hasattr(tb, "__len__") and not isinstance(tb, str) and len(tb) == 0)
        tb = () if empty else _numbers("gear_torque_breaks", tb)
        if len(tb) != len(k) - 1:
            raise ParameterError(
                "gear_torque_breaks",
                list(tb),
                f"must list {len(k) - 1} torque(s) [N m] for {len(k)} stiffness slope(s) "
                "(one break fewer than slopes)",
            )
        prev = 0.0
        for t in tb:
            if not t > prev:
                raise ParameterError(
                    "gear_torque_breaks",
                    list(tb),
                    "must be increasing torques 0 < T1 < T2 [N m]",
                )
            prev = t
        set_(self, "torque_breaks", tb)
        d = _number("gear_damping", self.damping)
        if d < 0.0:
            raise ParameterError("gear_damping", self.damping, "must be a finite number >= 0")
        set_(self, "damping", d)
        b = _number("backlash", self.backlash)
        if b < 0.0:
            raise ParameterError(
                "backlash", self.backlash, "must be a finite number >= 0 [rad, total play]"
            )
        set_(self, "backlash", b)
        w = self.backlash_smoothing
        if w is None:
            w = min(b, DEFAULT_BACKLASH_SMOOTHING)
        else:
            w = _number("backlash_smoothing", w)
            if b == 0.0:
                raise ParameterError(
                    "backlash_smoothing", w, "needs a backlash > 0 (there is no play to smooth)"
                )
            if not 0.0 < w <= b:
                raise ParameterError(
                    "backlash_smoothing", w, f"must be in (0, backlash = {b:g}] [rad]"
                )
        set_(self, "backlash_smoothing", float(w))
        if not isinstance(self.encoder, str) or self.encoder not in ENCODERS:
            raise ParameterError("encoder", self.encoder, "must be 'link' (the default) or 'motor'")

    # --------------------------------------------------------------- derived
    @property
    def break_twists(self) -> tuple[float, ...]:
        """The twists ``phi1, phi2`` [rad] at the torque breaks."""
        k, tb = self.stiffness, self.torque_breaks
        out, phi, prev_t = [], 0.0, 0.0
        for j, t in enumerate(tb):
            phi += (t - prev_t) / k[j]
            out.append(phi)
            prev_t = t
        return tuple(out)

    def packed(self, rotor_inertia: float) -> np.ndarray:
        """The row (GCOL,) the plant's kernels read (columns ``G*`` of this module)."""
        k = self.stiffness + (self.stiffness[-1],) * (3 - len(self.stiffness))
        tb = self.torque_breaks + (math.inf,) * (2 - len(self.torque_breaks))
        ph = self.break_twists + (math.inf,) * (2 - len(self.torque_breaks))
        return np.array(
            [
                1.0,
                k[0],
                k[1],
                k[2],
                tb[0],
                tb[1],
                ph[0],
                ph[1],
                self.damping,
                0.5 * self.backlash,
                self.backlash_smoothing if self.backlash > 0 else 0.0,
                rotor_inertia,
                1.0 if self.encoder == "motor" else 0.0,
            ]
        )


def rigid_row() -> np.ndarray:
    """The packed row of a chain without a transmission (``GON = 0``)."""
    return np.zeros(GCOL)


def spring_energy(t: Transmission, delta: float) -> float:
    """The spring's potential ``U(delta) = int_0^delta T(z(s)) ds`` [J] at the twist
    ``delta`` [rad] (closed form without backlash; with backlash by Gauss-Legendre
    quadrature on the pieces of ``z``, exact to rounding for the piecewise polynomial
    integrand)."""
    a = abs(float(delta))
    h = 0.5 * t.backlash
    w = t.backlash_smoothing if t.backlash > 0 else 0.0
    if h == 0.0:
        return _curve_energy(t, a)
    # U = int_{h - w/2}^{a} T(z(s)) ds; T(z) is piecewise linear in z and z piecewise
    # quadratic in s: split at the blend's ends and at the breaks, integrate each piece
    # with 3-point Gauss-Legendre (exact up to degree 5; T(z(s)) is of degree <= 2)
    lo = h - 0.5 * w
    if a <= lo:
        return 0.0
    knots = {lo, h + 0.5 * w, a}
    for phi in t.break_twists:
        knots.add(h + phi)  # z = phi past the blend (phi > w/2 for any sane datasheet)
    pts = sorted(p for p in knots if lo <= p <= a)
    xg, wg = np.polynomial.legendre.leggauss(3)
    total = 0.0
    for p, q in itertools.pairwise(pts):
        mid, half = 0.5 * (p + q), 0.5 * (q - p)
        for xi, wi in zip(xg, wg, strict=True):
            s = mid + half * xi
            z, _ = dead_zone(s, h, w)
            total += wi * half * curve_torque(t, z)
    return total


def _curve_energy(t: Transmission, a: float) -> float:
    """``int_0^a T(z) dz`` for ``a >= 0`` (no backlash), in closed form."""
    k, tb, ph = t.stiffness, t.torque_breaks, t.break_twists
    e, z0, t0 = 0.0, 0.0, 0.0
    for j in range(len(k)):
        z1 = ph[j] if j < len(ph) else math.inf
        top = min(a, z1)
        dz = top - z0
        e += t0 * dz + 0.5 * k[j] * dz * dz
        if a <= z1:
            return e
        z0, t0 = z1, tb[j]
    return e


def curve_torque(t: Transmission, z: float) -> float:
    """The torque-twist curve ``T(z)`` [N m] (odd), in Python (the kernels'
    :func:`rapm.simulation.compliant_kernels.curve_core` is the compiled one)."""
    a = abs(z)
    k, tb, ph = t.stiffness, t.torque_breaks, t.break_twists
    if len(k) == 1 or a <= ph[0]:
        v = k[0] * a
    elif len(k) == 2 or a <= ph[1]:
        v = tb[0] + k[1] * (a - ph[0])
    else:
        v = tb[1] + k[2] * (a - ph[1])
    return math.copysign(v, z)


def dead_zone(delta: float, h: float, w: float) -> tuple[float, float]:
    """``(z, dz/d delta)`` of the smoothed dead zone of half-play ``h`` and width ``w``
    [rad] (``h = 0``: no play, ``z = delta``)."""
    if h == 0.0:
        return delta, 1.0
    s = abs(delta) - h
    if s <= -0.5 * w:
        return 0.0, 0.0
    if s < 0.5 * w:
        r = s + 0.5 * w
        return math.copysign(r * r / (2.0 * w), delta), r / w
    return math.copysign(s, delta), 1.0
