"""Loading a machine from a preset name or a mechanism file: :func:`load_mechanism`
dispatches on the file's ``[mechanism].task`` (``"point"``, the default, or
``"platform"``) and checks the machine assembles at its ``home``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import MechanismFileError, ParameterError
from ..kinematics import chain as _chain
from ..model.loading import load_parameters
from ..model.platform import PlatformMechanismParameters
from .base import BaseMechanism
from .point import Mechanism

#: Shipped presets already loaded, by name (package data: read once per process; a
#: Mechanism is immutable, its packed parameters read-only).
_PRESETS: dict[str, BaseMechanism] = {}


def _preset_name(name_or_path) -> str | None:
    """``name_or_path`` if it names a shipped preset (as :func:`~.model.loading.resolve`
    decides), else None."""
    if not isinstance(name_or_path, str) or "\x00" in name_or_path or not name_or_path.strip():
        return None
    p = Path(name_or_path)
    if p.suffix == ".toml" or "/" in name_or_path or p.exists():
        return None
    return name_or_path


#: What ``load_mechanism(..., task=)`` accepts.
TASK_FILTERS = ("point", "platform", "any")


def load_mechanism(name_or_path: str | Path, task: str = "point") -> BaseMechanism:
    """Load a shipped preset by name (point machines ``"shang2009"``, ``"fivebar"``,
    ``"fourchain"``; platforms, see :func:`rapm.model.loading.platform_preset_names`) or a
    mechanism TOML file by path, validate it, and check it assembles at ``home``.

    Returns a :class:`~.point.Mechanism` for a point machine (the file's ``task``
    absent or ``"point"``) and a :class:`~.platform.PlatformMechanism` for ``task =
    "platform"``. ``task`` says which the caller takes: ``"point"`` (the default, for
    the layers above the model that take point machines only so far: a platform is
    refused in one line naming ``mechanism``), ``"platform"``, or ``"any"``.

    A preset is read once per process (later calls return the same immutable object);
    a file given by path is read on every call."""
    if task not in TASK_FILTERS:
        raise ParameterError("task", task, f"must be one of {', '.join(TASK_FILTERS)}")
    m = _cached(name_or_path)
    if task != "any" and m.task != task:
        hint = (
            "; `rapm model` loads and checks it (from Python: load_mechanism(..., task='any'))"
            if m.task == "platform"
            else ""
        )
        raise ParameterError(
            "mechanism",
            str(name_or_path),
            f'is a {m.task} machine (task = "{m.task}"); this takes {task} machines only '
            f"so far{hint}",
        )
    return m


def _cached(name_or_path) -> BaseMechanism:
    if (
        name_or_path is None
        or isinstance(name_or_path, bool)
        or not isinstance(name_or_path, (str, Path))
    ):
        from ..model.loading import all_preset_names as preset_names

        raise ParameterError(
            "name_or_path", name_or_path, f"must be a preset name ({preset_names()}) or a path"
        )
    preset = _preset_name(name_or_path)
    if preset is not None and preset in _PRESETS:
        return _PRESETS[preset]
    m = _load_mechanism(name_or_path)
    if preset is not None:
        _PRESETS[preset] = m
    return m


def _load_mechanism(name_or_path: str | Path) -> BaseMechanism:
    params = load_parameters(name_or_path)
    if isinstance(params, PlatformMechanismParameters):
        from .platform import load_platform

        return load_platform(params, str(name_or_path))
    m = Mechanism(params)
    home = m.home
    qa, phi, bad = _chain.inverse_kinematics(m.P, home)
    where = str(name_or_path)
    if bad >= 0:
        raise MechanismFileError(
            where,
            f"[mechanism].home = {list(m.params.home)}: chain {bad + 1} cannot reach it; "
            "the mechanism cannot be assembled there (set home to a point every chain reaches)",
        )
    t = _chain.transmission(m.P, qa, phi)
    if np.min(t) < 1e-3:
        raise MechanismFileError(
            where,
            f"[mechanism].home = {list(m.params.home)}: chain {int(np.argmin(t)) + 1} is "
            "singular there (links aligned); choose another home",
        )
    return m
