"""Platform mechanism files (TOML, ``[mechanism] task = "platform"``) into
:class:`~.platform.PlatformMechanismParameters`, and back.

A platform file has a ``[mechanism]`` table (``name``, ``task = "platform"``, optional
``home = [px, py, phi]``, ``gravity = [gx, gy]``, ``source``, ``description``), a
``[platform]`` table (``mass``, ``inertia``, optional ``com``) and one ``[[chain]]`` per
chain with ``kind`` (``"RRR"`` default, ``"PRR"``, ``"RPR"``), ``base``, ``attachment``
and the kind's keys (:data:`CHAIN_KEYS`). Unknown keys are refused (usually typos), and
so are the point machine's keys (``end_effector_mass``).
"""

from __future__ import annotations

import difflib

from ..errors import MechanismFileError, ParameterError
from .platform import (
    KINDS,
    PlatformMechanismParameters,
    PlatformParameters,
    PRRChainParameters,
    RPRChainParameters,
    RRRChainParameters,
)
from .toml_text import toml_value as _fmt

MECHANISM_REQUIRED = ("name", "task")
MECHANISM_OPTIONAL = ("home", "gravity", "source", "description")
PLATFORM_REQUIRED = ("mass", "inertia")
PLATFORM_OPTIONAL = ("com",)

#: The keys every chain with a passive link has (its inertia), and every chain's
#: friction; the kinds' lists below are composed of them in file order.
_PASSIVE_LINK = ("passive_mass", "passive_com", "passive_inertia")
_FRICTION = ("coulomb_friction", "viscous_friction")
_RRR = (
    "active_length",
    "passive_length",
    "active_mass",
    "active_com",
    "active_inertia",
    "rotor_inertia",
    *_PASSIVE_LINK,
    *_FRICTION,
    "working_mode",
)
_FRICTION_OPTIONAL = ("static_friction", "stribeck_velocity")

#: Per kind: (required keys, optional keys), ``kind`` itself aside.
CHAIN_KEYS = {
    "RRR": (("base", "attachment", *_RRR), (*_FRICTION_OPTIONAL, "encoder_offset")),
    "PRR": (
        (
            "base",
            "attachment",
            "axis_angle",
            "stroke",
            "slider_mass",
            "passive_length",
            *_PASSIVE_LINK,
            *_FRICTION,
            "working_mode",
        ),
        _FRICTION_OPTIONAL,
    ),
    "RPR": (
        (
            "base",
            "attachment",
            "stroke",
            "cylinder_mass",
            "cylinder_com",
            "cylinder_inertia",
            "rod_mass",
            "rod_com",
            "rod_inertia",
            *_FRICTION,
        ),
        _FRICTION_OPTIONAL,
    ),
}
_CLASSES = {"RRR": RRRChainParameters, "PRR": PRRChainParameters, "RPR": RPRChainParameters}


def _check_keys(where: str, label: str, table: dict, required, optional) -> None:
    extra = sorted(set(table) - set(required) - set(optional))
    if extra:
        allowed = tuple(required) + tuple(optional)
        hint = difflib.get_close_matches(extra[0], allowed, n=1)
        more = ""
        if extra[0] == "end_effector_mass":
            more = " (a point machine's key: a platform's mass is [platform].mass)"
        raise MechanismFileError(
            where,
            f"{label}: unknown key '{extra[0]}'"
            + more
            + (f" (did you mean '{hint[0]}'?)" if hint and not more else "")
            + f"; allowed: {', '.join(allowed)}",
        )
    missing = [k for k in required if k not in table]
    if missing:
        raise MechanismFileError(where, f"{label}: missing key(s) {', '.join(missing)}")


def platform_parameters_from_dict(data: dict, where: str = "<dict>") -> PlatformMechanismParameters:
    """Validate a parsed platform mechanism document; errors name ``where``, the table
    (or chain) and the field."""
    unknown = set(data) - {"mechanism", "platform", "chain"}
    if unknown:
        raise MechanismFileError(
            where,
            f"unknown top-level table(s) {sorted(unknown)}; allowed: [mechanism], [platform], "
            "[[chain]]",
        )
    mech = data["mechanism"]
    _check_keys(where, "[mechanism]", mech, MECHANISM_REQUIRED, MECHANISM_OPTIONAL)
    plat = data.get("platform")
    if not isinstance(plat, dict):
        raise MechanismFileError(
            where, "missing table [platform] (mass [kg], inertia [kg m^2], com [m]) of a platform"
        )
    _check_keys(where, "[platform]", plat, PLATFORM_REQUIRED, PLATFORM_OPTIONAL)
    try:
        platform = PlatformParameters(**plat)
    except ParameterError as exc:
        raise MechanismFileError(where, f"[platform]: {exc}") from None
    raw_chains = data.get("chain")
    if not isinstance(raw_chains, list) or len(raw_chains) < 3:
        count = len(raw_chains) if isinstance(raw_chains, list) else 0
        raise MechanismFileError(
            where, f"{count} [[chain]] table(s): a planar 3-DOF platform needs n >= 3 chains"
        )
    chains = []
    for i, raw in enumerate(raw_chains, start=1):
        label = f"chain {i}"
        if not isinstance(raw, dict):
            raise MechanismFileError(where, f"{label}: must be a [[chain]] table")
        kind = raw.get("kind", "RRR")
        if kind not in KINDS:
            raise MechanismFileError(
                where, f"{label}: kind = {kind!r}: must be one of {', '.join(map(repr, KINDS))}"
            )
        required, optional = CHAIN_KEYS[kind]
        body = {k: v for k, v in raw.items() if k != "kind"}
        _check_keys(where, f"{label} ({kind})", body, required, optional)
        try:
            chains.append(_CLASSES[kind](**body))
        except ParameterError as exc:
            raise MechanismFileError(where, f"{label}: {exc}") from None
    try:
        return PlatformMechanismParameters(
            name=mech["name"],
            chains=tuple(chains),
            platform=platform,
            home=mech.get("home"),
            gravity=mech.get("gravity", (0.0, 0.0)),
            source=str(mech.get("source", "")),
            description=str(mech.get("description", "")),
        )
    except ParameterError as exc:
        raise MechanismFileError(where, f"[mechanism]: {exc}") from None


def dumps_platform(params: PlatformMechanismParameters, header: str = "") -> str:
    """The TOML text of ``params`` (loads back to an equal record)."""

    lines = [f"# {h}" for h in header.splitlines()] if header else []
    lines += ["[mechanism]", f"name = {_fmt(params.name)}", 'task = "platform"']
    if params.source:
        lines.append(f"source = {_fmt(params.source)}")
    if params.description:
        lines.append(f"description = {_fmt(params.description)}")
    lines.append(f"home = {_fmt(list(params.home))}")
    if any(params.gravity):
        lines.append(f"gravity = {_fmt(list(params.gravity))}")
    p = params.platform
    lines += ["", "[platform]", f"mass = {_fmt(p.mass)}", f"inertia = {_fmt(p.inertia)}"]
    lines.append(f"com = {_fmt(list(p.com))}")
    for c in params.chains:
        lines += ["", "[[chain]]", f"kind = {_fmt(c.kind)}"]
        required = CHAIN_KEYS[c.kind][0]
        for key in required:
            v = getattr(c, key)
            lines.append(f"{key} = {_fmt(list(v) if isinstance(v, tuple) else v)}")
        if c.stribeck_velocity > 0 or c.static_friction != c.coulomb_friction:
            lines.append(f"static_friction = {_fmt(c.static_friction)}")
            lines.append(f"stribeck_velocity = {_fmt(c.stribeck_velocity)}")
        if getattr(c, "encoder_offset", 0.0) != 0.0:
            lines.append(f"encoder_offset = {_fmt(c.encoder_offset)}")
    return "\n".join(lines) + "\n"
