"""Frozen, self-validating parameter records of a planar RR-chain parallel manipulator.

Conventions (SI units, radians): the task coordinates are ``qe = [x, y]`` of the
common joint O; chain ``i`` has its actuated revolute joint at the base point
``A_i``, an active link ``A_i -> B_i`` at absolute angle ``qa_i`` and a passive
link ``B_i -> O`` at absolute angle ``phi_i``, both counter-clockwise from +x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from ..errors import ParameterError
from . import layout
from .transmission import Transmission

#: Bases closer than this are "coincident" [m].
MIN_BASE_SEPARATION = 1e-6


def _finite(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(name, value, "must be a number")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(name, value, "must be a finite number")
    return v


def _positive(name: str, value: object) -> float:
    v = _finite(name, value)
    if v <= 0.0:
        raise ParameterError(name, value, "must be a finite number > 0")
    return v


def _nonnegative(name: str, value: object) -> float:
    v = _finite(name, value)
    if v < 0.0:
        raise ParameterError(name, value, "must be a finite number >= 0")
    return v


def _point(name: str, value: object) -> tuple[float, float]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise ParameterError(name, value, "must be a list of 2 numbers [x, y] in metres")
    if len(value) != 2:
        raise ParameterError(
            name, value, f"must have exactly 2 coordinates [x, y], got {len(value)}"
        )
    return (_finite(f"{name}[0]", value[0]), _finite(f"{name}[1]", value[1]))


@dataclass(frozen=True)
class ChainParameters:
    """Geometry, inertia and friction of one RR chain (all SI units).

    Friction of the active joint (see :mod:`rapm.dynamics.friction`): Coulomb
    ``coulomb_friction``, viscous ``viscous_friction`` and, optionally, a Stribeck
    peak ``static_friction`` at rest decaying over ``stribeck_velocity`` [rad/s]
    (``stribeck_velocity = 0``, the default, is the plain Coulomb + viscous model).

    ``working_mode = +1`` puts the active link counter-clockwise from the
    direction ``A_i -> O`` (the elbow ``B_i`` on the left of ``A_i O``), ``-1``
    clockwise.

    ``encoder_offset`` [rad] (default 0) is the encoder's zero error: the encoder of
    the active joint reads ``qa = theta + encoder_offset`` where ``theta`` is the
    active link's absolute angle. Every ``qa`` in rapm is an encoder reading, so a
    calibrated offset is honoured by every kernel; ``|encoder_offset| <= pi``.

    ``transmission`` (default ``None``: motor and link are rigidly one body, as the
    rigid plant assumes) is a compliant harmonic drive between the motor and the link
    (:class:`~.transmission.Transmission`: stiffness, damping, backlash, which side the
    encoder reads); it needs ``rotor_inertia > 0`` (the motor side's inertia). It is not
    in the packed array ``P``: the controllers' models and the rigid plant never see
    it, only the compliant plant (:mod:`rapm.simulation.compliant`).
    """

    base: tuple[float, float]
    active_length: float
    passive_length: float
    active_mass: float
    active_com: float
    active_inertia: float
    rotor_inertia: float
    passive_mass: float
    passive_com: float
    passive_inertia: float
    coulomb_friction: float
    viscous_friction: float
    working_mode: int
    static_friction: float | None = None
    stribeck_velocity: float = 0.0
    encoder_offset: float = 0.0
    transmission: Transmission | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if self.static_friction is None:
            set_(self, "static_friction", self.coulomb_friction)
        set_(self, "base", _point("base", self.base))
        for name in ("active_length", "passive_length", "active_mass", "passive_mass"):
            set_(self, name, _positive(name, getattr(self, name)))
        for name in (
            "active_inertia",
            "passive_inertia",
            "rotor_inertia",
            "coulomb_friction",
            "viscous_friction",
            "static_friction",
            "stribeck_velocity",
        ):
            set_(self, name, _nonnegative(name, getattr(self, name)))
        for com, length in (("active_com", "active_length"), ("passive_com", "passive_length")):
            v = _finite(com, getattr(self, com))
            if not 0.0 <= v <= getattr(self, length):
                raise ParameterError(
                    com,
                    getattr(self, com),
                    f"the centre of mass must lie on its link: 0 <= {com} <= "
                    f"{length} = {getattr(self, length)}",
                )
            set_(self, com, v)
        off = _finite("encoder_offset", self.encoder_offset)
        if abs(off) > math.pi:
            raise ParameterError(
                "encoder_offset", self.encoder_offset, "must be a finite angle in [-pi, pi] [rad]"
            )
        set_(self, "encoder_offset", off)
        mode = self.working_mode
        if isinstance(mode, bool) or not isinstance(mode, (int, np.integer)) or mode not in (1, -1):
            raise ParameterError("working_mode", mode, "must be the integer +1 or -1")
        set_(self, "working_mode", int(mode))
        tr = self.transmission
        if tr is not None:
            if not isinstance(tr, Transmission):
                raise ParameterError("transmission", tr, "must be a Transmission or None")
            if self.rotor_inertia <= 0.0:
                raise ParameterError(
                    "rotor_inertia",
                    self.rotor_inertia,
                    "must be > 0 with a gear_stiffness (the motor side of a compliant "
                    "transmission needs its own inertia) [kg m^2]",
                )

    def replace(self, **changes) -> ChainParameters:
        """A copy with some fields changed (validated again)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return ChainParameters(**values)


@dataclass(frozen=True)
class MechanismParameters:
    """A planar parallel manipulator of ``n >= 2`` RR chains meeting at the point O.

    ``home`` is an assembled configuration (a task-space point every chain
    reaches away from its singularities); it defaults to the centroid of the bases.
    """

    name: str
    chains: tuple[ChainParameters, ...]
    end_effector_mass: float
    source: str = ""
    home: tuple[float, float] | None = None
    description: str = ""
    _packed: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if not isinstance(self.name, str) or not self.name.strip():
            raise ParameterError("name", self.name, "must be a non-empty string")
        chains = tuple(self.chains)
        if len(chains) < 2:
            raise ParameterError(
                "chain", len(chains), "a planar 2-DOF parallel manipulator needs n >= 2 chains"
            )
        for i, c in enumerate(chains):
            if not isinstance(c, ChainParameters):
                raise ParameterError(f"chain[{i + 1}]", c, "must be a ChainParameters")
        set_(self, "chains", chains)
        set_(
            self,
            "end_effector_mass",
            _nonnegative("end_effector_mass", self.end_effector_mass),
        )
        for i in range(len(chains)):
            for j in range(i):
                d = math.dist(chains[i].base, chains[j].base)
                if d < MIN_BASE_SEPARATION:
                    raise ParameterError(
                        f"chain[{i + 1}].base",
                        list(chains[i].base),
                        f"coincides with the base of chain {j + 1}; bases must be at least "
                        f"{MIN_BASE_SEPARATION} m apart",
                    )
        if self.home is None:
            home = tuple(float(np.mean([c.base[k] for c in chains])) for k in range(2))
        else:
            home = _point("home", self.home)
        set_(self, "home", home)
        packed = np.zeros((len(chains), layout.NCOL))
        for i, c in enumerate(chains):
            packed[i] = [
                c.base[0],
                c.base[1],
                c.active_length,
                c.passive_length,
                c.active_mass,
                c.active_com,
                c.active_inertia,
                c.rotor_inertia,
                c.passive_mass,
                c.passive_com,
                c.passive_inertia,
                c.coulomb_friction,
                c.viscous_friction,
                c.working_mode,
                c.static_friction,
                c.stribeck_velocity,
                c.encoder_offset,
            ]
        packed.setflags(write=False)
        set_(self, "_packed", packed)

    @property
    def n(self) -> int:
        """Number of chains (= number of actuators)."""
        return len(self.chains)

    @property
    def compliant(self) -> bool:
        """Whether any chain has a compliant transmission (then the simulated plant is
        :class:`rapm.simulation.compliant.CompliantPlant`)."""
        return any(getattr(c, "transmission", None) is not None for c in self.chains)

    @property
    def packed(self) -> np.ndarray:
        """The read-only ``(n, NCOL)`` parameter array the kernels use (see :mod:`layout`)."""
        return self._packed

    def replace(self, **changes) -> MechanismParameters:
        """A copy with some top-level fields changed (validated again)."""
        values = {f.name: getattr(self, f.name) for f in fields(self) if f.init}
        values.update(changes)
        return MechanismParameters(**values)

    def replace_chains(self, **changes) -> MechanismParameters:
        """A copy with the same change applied to every chain."""
        return self.replace(chains=tuple(c.replace(**changes) for c in self.chains))
