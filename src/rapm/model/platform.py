"""Frozen, self-validating parameter records of a planar machine with a moving platform.

Conventions (SI units, radians): the task coordinates are the platform pose
``qe = [px, py, phi]``, the platform frame's origin [m] and its angle [rad],
counter-clockwise from +x. Chain ``i`` meets the platform at the attachment point
``C_i = p + R(phi) c_i`` (``c_i`` in the platform frame) through a passive revolute
joint, and is one of three kinds:

``RRR``  an actuated revolute at the base ``A_i`` (angle ``qa_i`` [rad], torque [N m]),
         an active link ``A_i -> B_i``, a passive revolute at ``B_i``, a passive link
         ``B_i -> C_i``: the point machine's RR chain with its tip at ``C_i``. Its keys
         are the point machine's chain keys (:class:`~.parameters.ChainParameters`);
         ``working_mode = +1`` puts the active link counter-clockwise from
         ``A_i -> C_i``.
``PRR``  an actuated slider on a fixed axis through ``A_i`` at ``axis_angle`` [rad]:
         the slider point ``B_i = A_i + s_i u(axis_angle)`` (``qa_i = s_i`` [m], force
         [N]) within ``stroke = [s_min, s_max]`` [m]; a passive revolute at ``B_i``, a
         passive link ``B_i -> C_i``. ``working_mode = +1`` takes the slider position
         beyond the foot of ``C_i`` on the axis (the larger root), ``-1`` the smaller.
``RPR``  a passive revolute at the base ``A_i``, an actuated leg of length
         ``qa_i = rho_i = |C_i - A_i|`` [m] (force [N]) within ``stroke`` [m]: a
         cylinder pivoting at ``A_i`` (mass, COM from ``A_i``, inertia) and a rod
         sliding in it (mass, COM measured back from ``C_i``, inertia).

Friction acts on the actuated coordinate: ``coulomb_friction`` and ``static_friction``
in N m (RRR) or N (PRR, RPR), ``viscous_friction`` in N m s/rad or N s/m,
``stribeck_velocity`` in rad/s or m/s (the model of :mod:`rapm.dynamics.friction`).

``gravity`` [m/s^2] is the gravity acceleration in the plane of motion (``[0, -9.81]``
for a vertical machine with +y up); absent = a horizontal machine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ..errors import ParameterError
from .parameters import ChainParameters, _finite, _nonnegative, _point, _positive

#: Attachments closer than this to each other are "coincident" [m].
MIN_ATTACHMENT_SPREAD = 1e-6

KINDS = ("RRR", "PRR", "RPR")


def _stroke(name: str, value: object, positive: bool = False) -> tuple[float, float]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 2:
        raise ParameterError(name, value, "must be a list of 2 numbers [min, max] in metres")
    lo = _finite(f"{name}[0]", value[0])
    hi = _finite(f"{name}[1]", value[1])
    if not lo < hi:
        raise ParameterError(name, value, "must satisfy min < max [m]")
    if positive and lo <= 0.0:
        raise ParameterError(name, value, "a leg's length must stay > 0: need min > 0 [m]")
    return lo, hi


def _friction_fields(obj) -> None:
    set_ = object.__setattr__
    if obj.static_friction is None:
        set_(obj, "static_friction", obj.coulomb_friction)
    for name in ("coulomb_friction", "viscous_friction", "static_friction", "stribeck_velocity"):
        set_(obj, name, _nonnegative(name, getattr(obj, name)))


def _on_link(name: str, value: object, length_name: str, length: float) -> float:
    v = _finite(name, value)
    if not 0.0 <= v <= length:
        raise ParameterError(
            name,
            value,
            f"the centre of mass must lie on its link: 0 <= {name} <= {length_name} = {length}",
        )
    return v


class _Replace:
    def replace(self, **changes):
        """A copy with some fields changed (validated again)."""
        values = {f.name: getattr(self, f.name) for f in fields(self) if f.init}
        values.update(changes)
        return type(self)(**values)


@dataclass(frozen=True)
class RRRChainParameters(ChainParameters):
    """An RRR chain: the point machine's RR chain (every key of
    :class:`~.parameters.ChainParameters`, same units) ending at the platform attachment
    ``attachment`` [m] (platform frame) through a passive revolute."""

    attachment: tuple[float, float] | None = None

    kind = "RRR"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.attachment is None:
            raise ParameterError("attachment", None, "missing: a platform chain needs [x, y] [m]")
        object.__setattr__(self, "attachment", _point("attachment", self.attachment))

    def replace(self, **changes) -> RRRChainParameters:
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return RRRChainParameters(**values)


@dataclass(frozen=True)
class PRRChainParameters(_Replace):
    """A PRR chain: an actuated slider on a fixed axis, a passive link to the platform.

    ``base`` [m] a point on the axis (world), ``axis_angle`` [rad] the axis direction;
    ``stroke = [s_min, s_max]`` [m] the slider's range, measured from ``base`` along the
    axis; ``slider_mass`` [kg] everything that translates with the slider (carriage,
    reflected drive inertia); passive link ``B -> C`` of ``passive_length`` [m],
    ``passive_mass`` [kg], COM ``passive_com`` [m] from ``B``, ``passive_inertia``
    [kg m^2] about its COM; friction on the slider in N and N s/m.
    """

    base: tuple[float, float]
    attachment: tuple[float, float]
    axis_angle: float
    stroke: tuple[float, float]
    slider_mass: float
    passive_length: float
    passive_mass: float
    passive_com: float
    passive_inertia: float
    coulomb_friction: float
    viscous_friction: float
    working_mode: int
    static_friction: float | None = None
    stribeck_velocity: float = 0.0

    kind = "PRR"

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "base", _point("base", self.base))
        set_(self, "attachment", _point("attachment", self.attachment))
        set_(self, "axis_angle", _finite("axis_angle", self.axis_angle))
        set_(self, "stroke", _stroke("stroke", self.stroke))
        set_(self, "slider_mass", _positive("slider_mass", self.slider_mass))
        set_(self, "passive_length", _positive("passive_length", self.passive_length))
        set_(self, "passive_mass", _positive("passive_mass", self.passive_mass))
        set_(self, "passive_inertia", _nonnegative("passive_inertia", self.passive_inertia))
        set_(
            self,
            "passive_com",
            _on_link("passive_com", self.passive_com, "passive_length", self.passive_length),
        )
        _friction_fields(self)
        mode = self.working_mode
        if isinstance(mode, bool) or not isinstance(mode, (int, np.integer)) or mode not in (1, -1):
            raise ParameterError("working_mode", mode, "must be the integer +1 or -1")
        set_(self, "working_mode", int(mode))


@dataclass(frozen=True)
class RPRChainParameters(_Replace):
    """An RPR chain: a leg of actuated length between the base pivot and the platform.

    ``base`` [m] the pivot ``A`` (world); ``stroke = [rho_min, rho_max]`` [m] the leg's
    length range (``rho_min > 0``); the cylinder pivots at ``A``: ``cylinder_mass`` [kg],
    COM ``cylinder_com`` [m] from ``A`` along the leg, ``cylinder_inertia`` [kg m^2]
    about its COM; the rod slides in it and ends at ``C``: ``rod_mass`` [kg] (including
    the drive's inertia reflected to the extension), COM ``rod_com`` [m] measured from
    ``C`` back along the leg, ``rod_inertia`` [kg m^2] about its COM; friction on the leg
    in N and N s/m.
    """

    base: tuple[float, float]
    attachment: tuple[float, float]
    stroke: tuple[float, float]
    cylinder_mass: float
    cylinder_com: float
    cylinder_inertia: float
    rod_mass: float
    rod_com: float
    rod_inertia: float
    coulomb_friction: float
    viscous_friction: float
    static_friction: float | None = None
    stribeck_velocity: float = 0.0

    kind = "RPR"
    working_mode = 1  # one assembly per leg length: no branch

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "base", _point("base", self.base))
        set_(self, "attachment", _point("attachment", self.attachment))
        set_(self, "stroke", _stroke("stroke", self.stroke, positive=True))
        set_(self, "rod_mass", _positive("rod_mass", self.rod_mass))
        for name in ("cylinder_mass", "cylinder_com", "cylinder_inertia", "rod_inertia"):
            set_(self, name, _nonnegative(name, getattr(self, name)))
        set_(self, "rod_com", _nonnegative("rod_com", self.rod_com))
        _friction_fields(self)


PlatformChain = RRRChainParameters | PRRChainParameters | RPRChainParameters


@dataclass(frozen=True)
class PlatformParameters(_Replace):
    """The rigid platform: ``mass`` [kg] (> 0), ``inertia`` [kg m^2] about its centre
    of mass (>= 0), ``com`` [m] the centre of mass in the platform frame."""

    mass: float
    inertia: float
    com: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "mass", _positive("mass", self.mass))
        set_(self, "inertia", _nonnegative("inertia", self.inertia))
        set_(self, "com", _point("com", self.com))


def _pose(name: str, value: object) -> tuple[float, float, float]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise ParameterError(name, value, "must be a pose [px, py, phi] (m, m, rad)")
    if len(value) != 3:
        raise ParameterError(
            name, value, f"must be a pose [px, py, phi] (m, m, rad), got {len(value)} numbers"
        )
    return tuple(_finite(f"{name}[{k}]", value[k]) for k in range(3))


@dataclass(frozen=True)
class PlatformMechanismParameters(_Replace):
    """A planar machine of ``n >= 3`` chains carrying a rigid platform (3 task DOF).

    ``home`` [m, m, rad] an assembled pose (default: the centroid of the bases, phi = 0);
    ``gravity`` [m/s^2] in the plane (default none).
    """

    name: str
    chains: tuple
    platform: PlatformParameters
    home: tuple[float, float, float] | None = None
    gravity: tuple[float, float] = (0.0, 0.0)
    source: str = ""
    description: str = ""

    task = "platform"

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if not isinstance(self.name, str) or not self.name.strip():
            raise ParameterError("name", self.name, "must be a non-empty string")
        chains = tuple(self.chains)
        if len(chains) < 3:
            raise ParameterError(
                "chain", len(chains), "a planar 3-DOF platform machine needs n >= 3 chains"
            )
        for i, c in enumerate(chains):
            if not isinstance(c, (RRRChainParameters, PRRChainParameters, RPRChainParameters)):
                raise ParameterError(
                    f"chain[{i + 1}]", c, "must be an RRR, PRR or RPR chain parameter record"
                )
        set_(self, "chains", chains)
        if not isinstance(self.platform, PlatformParameters):
            raise ParameterError("platform", self.platform, "must be a PlatformParameters")
        att = np.array([c.attachment for c in chains])
        spread = float(np.max(np.linalg.norm(att - att.mean(axis=0), axis=1)))
        if spread < MIN_ATTACHMENT_SPREAD:
            raise ParameterError(
                "chain[*].attachment",
                [list(c.attachment) for c in chains],
                "all attachments coincide: the chains then meet at one point and the "
                "platform's angle phi is uncontrollable; spread them at least "
                f"{MIN_ATTACHMENT_SPREAD} m apart (or use a point machine)",
            )
        if self.home is None:
            home = (
                float(np.mean([c.base[0] for c in chains])),
                float(np.mean([c.base[1] for c in chains])),
                0.0,
            )
        else:
            home = _pose("home", self.home)
        set_(self, "home", home)
        set_(self, "gravity", _point("gravity", self.gravity))
        for key in ("source", "description"):
            if not isinstance(getattr(self, key), str):
                raise ParameterError(key, getattr(self, key), "must be a string")

    @property
    def n(self) -> int:
        """Number of chains (= number of actuators)."""
        return len(self.chains)

    @property
    def kinds(self) -> tuple[str, ...]:
        """Each chain's kind, ``"RRR"``, ``"PRR"`` or ``"RPR"``."""
        return tuple(c.kind for c in self.chains)

    def replace_chains(self, **changes) -> PlatformMechanismParameters:
        """A copy with the same change applied to every chain."""
        return self.replace(chains=tuple(c.replace(**changes) for c in self.chains))

    def characteristic_length(self) -> float:
        """RMS distance [m] of the attachments from the platform's centroid of
        attachments: the length that scales a rotation into a distance in the
        scale-aware condition number (see docs/model.md, "Conditioning")."""
        att = np.array([c.attachment for c in self.chains])
        return float(math.sqrt(np.mean(np.sum((att - att.mean(axis=0)) ** 2, axis=1))))
