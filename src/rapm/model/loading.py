"""Reading and writing mechanism files (TOML) into :class:`MechanismParameters`.

A mechanism file has a ``[mechanism]`` table and one ``[[chain]]`` table per chain,
in order; every key is required, unknown keys are refused (they are usually typos).
See ``presets/shang2009.toml`` for a commented example. ``[mechanism].task`` selects
the machine class: ``"point"`` (the default when absent: RR chains meeting at one
point) or ``"platform"`` (a moving platform, :mod:`.platform_loading`; its presets are
in ``presets/platform/``).
"""

from __future__ import annotations

import difflib
import os
import tomllib
from importlib import resources
from pathlib import Path

from ..errors import MechanismFileError, ParameterError
from ..files import check_input_path, read_text
from .parameters import ChainParameters, MechanismParameters
from .toml_text import toml_value as _fmt
from .transmission import Transmission

CHAIN_KEYS = (
    "base",
    "active_length",
    "passive_length",
    "active_mass",
    "active_com",
    "active_inertia",
    "rotor_inertia",
    "passive_mass",
    "passive_com",
    "passive_inertia",
    "coulomb_friction",
    "viscous_friction",
    "working_mode",
)
CHAIN_OPTIONAL = ("static_friction", "stribeck_velocity", "encoder_offset")
#: The compliant transmission's keys (:mod:`.transmission`); ``gear_stiffness`` makes
#: the chain compliant and the others need it.
GEAR_KEYS = (
    "gear_stiffness",
    "gear_torque_breaks",
    "gear_damping",
    "backlash",
    "backlash_smoothing",
    "encoder",
)
#: file key -> Transmission field
_GEAR_FIELDS = {
    "gear_stiffness": "stiffness",
    "gear_torque_breaks": "torque_breaks",
    "gear_damping": "damping",
    "backlash": "backlash",
    "backlash_smoothing": "backlash_smoothing",
    "encoder": "encoder",
}
MECHANISM_REQUIRED = ("name", "end_effector_mass")
MECHANISM_OPTIONAL = ("source", "home", "description", "task")
TASKS = ("point", "platform")
#: Keys of a platform file that a point machine's file must not carry.
PLATFORM_ONLY_MECHANISM_KEYS = ("gravity",)


def _platform_only_chain_keys() -> set[str]:
    from .platform_loading import CHAIN_KEYS as P

    keys = {k for req, opt in P.values() for k in req + opt} | {"kind"}
    return keys - set(CHAIN_KEYS) - set(CHAIN_OPTIONAL) - set(GEAR_KEYS)


def preset_names() -> list[str]:
    """Names of the point-machine mechanism files shipped with rapm (the platform
    presets are :func:`platform_preset_names`)."""
    folder = resources.files("rapm.model") / "presets"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def platform_preset_names() -> list[str]:
    """Names of the platform mechanism files shipped with rapm (``presets/platform/``;
    kept apart from :func:`preset_names` while the commands above the model still take
    point machines only)."""
    folder = resources.files("rapm.model") / "presets" / "platform"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def all_preset_names() -> list[str]:
    """Every shipped preset, point machines first."""
    return preset_names() + platform_preset_names()


def preset_path(name: str) -> Path:
    """Path of the shipped mechanism file ``name`` (copy it to make your own)."""
    root = resources.files("rapm.model") / "presets"
    for folder in (root, root / "platform"):
        path = Path(str(folder / f"{name}.toml"))
        if path.is_file():
            return path
    raise MechanismFileError(
        name, f"no such preset; available presets: {', '.join(all_preset_names())}"
    )


def resolve(name_or_path: str | Path) -> Path:
    """A preset name or a path to a mechanism file -> the file's path."""
    if (
        name_or_path is None
        or isinstance(name_or_path, bool)
        or not isinstance(name_or_path, (str, os.PathLike))
    ):
        raise ParameterError(
            "mechanism", name_or_path, f"must be a preset name ({all_preset_names()}) or a path"
        )
    text = os.fspath(name_or_path)
    if isinstance(text, bytes) or not text.strip():
        raise ParameterError(
            "mechanism", name_or_path, f"must be a preset name ({all_preset_names()}) or a path"
        )
    p = Path(text)
    if p.suffix == ".toml" or os.path.lexists(p) or "/" in text:
        return check_input_path(p, "mechanism")
    return preset_path(text)


def parameters_from_dict(data: dict, where: str = "<dict>"):
    """Validate a parsed mechanism document; errors name ``where``, the chain and the field.

    Returns :class:`MechanismParameters` for a point machine (``task`` absent or
    ``"point"``), :class:`~.platform.PlatformMechanismParameters` for ``task =
    "platform"``."""
    if not isinstance(data, dict):
        raise MechanismFileError(where, "the document must be a table")
    mech = data.get("mechanism")
    task = mech.get("task", "point") if isinstance(mech, dict) else "point"
    if task not in TASKS:
        raise MechanismFileError(
            where, f"[mechanism].task = {task!r}: must be 'point' (the default) or 'platform'"
        )
    if task == "platform":
        from .platform_loading import platform_parameters_from_dict

        return platform_parameters_from_dict(data, where)
    unknown = set(data) - {"mechanism", "chain"}
    if unknown:
        more = (
            ' ([platform] belongs to a platform machine: set [mechanism] task = "platform")'
            if "platform" in unknown
            else ""
        )
        raise MechanismFileError(
            where,
            f"unknown top-level table(s) {sorted(unknown)}{more}; allowed: [mechanism], [[chain]]",
        )
    if not isinstance(mech, dict):
        raise MechanismFileError(where, "missing table [mechanism]")
    for key in PLATFORM_ONLY_MECHANISM_KEYS:
        if key in mech:
            raise MechanismFileError(
                where,
                f"[mechanism].{key}: a platform machine's key, and this is a point machine "
                '(task absent or "point", horizontal); set task = "platform" for a platform',
            )
    for key in MECHANISM_REQUIRED:
        if key not in mech:
            raise MechanismFileError(where, f"[mechanism]: missing key '{key}'")
    extra = set(mech) - set(MECHANISM_REQUIRED) - set(MECHANISM_OPTIONAL)
    if extra:
        raise MechanismFileError(
            where,
            f"[mechanism]: unknown key(s) {sorted(extra)}; allowed: "
            f"{', '.join(MECHANISM_REQUIRED + MECHANISM_OPTIONAL)}",
        )
    raw_chains = data.get("chain")
    if not isinstance(raw_chains, list) or not raw_chains:
        raise MechanismFileError(where, "no [[chain]] tables: a mechanism needs n >= 2 chains")
    if len(raw_chains) < 2:
        raise MechanismFileError(
            where,
            f"{len(raw_chains)} [[chain]] table(s): a planar 2-DOF parallel manipulator "
            "needs n >= 2 chains",
        )
    chains = []
    for i, raw in enumerate(raw_chains, start=1):
        label = f"chain {i}"
        if not isinstance(raw, dict):
            raise MechanismFileError(where, f"{label}: must be a [[chain]] table")
        extra = sorted(set(raw) - set(CHAIN_KEYS) - set(CHAIN_OPTIONAL) - set(GEAR_KEYS))
        platform_only = [k for k in extra if k in _platform_only_chain_keys()]
        if platform_only:
            raise MechanismFileError(
                where,
                f"{label}: '{platform_only[0]}' is a platform chain's key, and this is a point "
                'machine (task absent or "point"); set [mechanism] task = "platform" '
                "for a platform",
            )
        if extra:
            allowed = CHAIN_KEYS + CHAIN_OPTIONAL + GEAR_KEYS
            hint = difflib.get_close_matches(extra[0], allowed, n=1)
            raise MechanismFileError(
                where,
                f"{label}: unknown key '{extra[0]}'"
                + (f" (did you mean '{hint[0]}'?)" if hint else "")
                + f"; allowed: {', '.join(allowed)}",
            )
        missing = [k for k in CHAIN_KEYS if k not in raw]
        if missing:
            raise MechanismFileError(where, f"{label}: missing key(s) {', '.join(missing)}")
        try:
            values = {k: raw[k] for k in CHAIN_KEYS + CHAIN_OPTIONAL if k in raw}
            values["transmission"] = _transmission(raw)
            chains.append(ChainParameters(**values))
        except ParameterError as exc:
            raise MechanismFileError(where, f"{label}: {exc}") from None
    try:
        params = MechanismParameters(
            name=mech["name"],
            chains=tuple(chains),
            end_effector_mass=mech["end_effector_mass"],
            source=str(mech.get("source", "")),
            home=mech.get("home"),
            description=str(mech.get("description", "")),
        )
    except ParameterError as exc:
        if exc.field.startswith("chain["):
            idx, rest = exc.field[6:].split("].", 1) if "]." in exc.field else (exc.field, "")
            detail = str(exc)[len(exc.field) :]
            raise MechanismFileError(where, f"chain {idx}: {rest}{detail}") from None
        raise MechanismFileError(where, f"[mechanism]: {exc}") from None
    return params


def _transmission(raw: dict) -> Transmission | None:
    """The chain's :class:`Transmission` from its gear keys (``None`` without them)."""
    given = [k for k in GEAR_KEYS if k in raw]
    if not given:
        return None
    if "gear_stiffness" not in raw:
        raise ParameterError(
            given[0],
            raw[given[0]],
            "needs gear_stiffness [N m/rad] in the same [[chain]] (without it the "
            "transmission is rigid: no damping, no play, one angle)",
        )
    return Transmission(**{_GEAR_FIELDS[k]: raw[k] for k in given})


def load_parameters(name_or_path: str | Path) -> MechanismParameters:
    """Read and validate a mechanism file (or a shipped preset, by name)."""
    path = resolve(name_or_path)
    text = read_text(path, "mechanism")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise MechanismFileError(str(path), f"not valid TOML: {exc}") from None
    return parameters_from_dict(data, where=str(path))


def dumps(params, header: str = "") -> str:
    """The TOML text of ``params`` (loads back to an equal record)."""
    if getattr(params, "task", "point") == "platform":
        from .platform_loading import dumps_platform

        return dumps_platform(params, header)
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    lines += ["[mechanism]", f"name = {_fmt(params.name)}"]
    if params.source:
        lines.append(f"source = {_fmt(params.source)}")
    if params.description:
        lines.append(f"description = {_fmt(params.description)}")
    lines.append(f"end_effector_mass = {_fmt(params.end_effector_mass)}")
    lines.append(f"home = {_fmt(list(params.home))}")
    for c in params.chains:
        lines += ["", "[[chain]]"]
        for key in CHAIN_KEYS:
            v = getattr(c, key)
            lines.append(f"{key} = {_fmt(list(v) if key == 'base' else v)}")
        if c.stribeck_velocity > 0 or c.static_friction != c.coulomb_friction:
            lines.append(f"static_friction = {_fmt(c.static_friction)}")
            lines.append(f"stribeck_velocity = {_fmt(c.stribeck_velocity)}")
        if c.encoder_offset != 0.0:
            lines.append(f"encoder_offset = {_fmt(c.encoder_offset)}")
        tr = c.transmission
        if tr is not None:
            k = tr.stiffness
            lines.append(f"gear_stiffness = {_fmt(k[0] if len(k) == 1 else list(k))}")
            if tr.torque_breaks:
                lines.append(f"gear_torque_breaks = {_fmt(list(tr.torque_breaks))}")
            if tr.damping:
                lines.append(f"gear_damping = {_fmt(tr.damping)}")
            if tr.backlash:
                lines.append(f"backlash = {_fmt(tr.backlash)}")
                lines.append(f"backlash_smoothing = {_fmt(tr.backlash_smoothing)}")
            if tr.encoder != "link":
                lines.append(f"encoder = {_fmt(tr.encoder)}")
    return "\n".join(lines) + "\n"
