"""Naming controllers: built-ins by short name, a user's law by import path or by an
installed package's entry point, and the check that a class meets the interface.

``kind`` in an experiment file's ``[controller]`` table (or ``Experiment.controller``):

* a built-in's short name: ``"apd"``, ``"coordination"``, ``"computed_torque"``, ``"pd"``;
* an import path ``"package.module:ClassName"``;
* the name of an entry point in the group ``rapm.controllers`` of an installed
  package (``[project.entry-points."rapm.controllers"] mylaw = "pkg.mod:MyLaw"``).

The class is constructed as ``ClassName(model, trajectory, sample_time, **parameters)``
and must have ``reset(qa)``, ``step(k, t, qa)`` and ``signals()``; ``name`` (a
non-empty string) and ``n`` are read from the instance, so ``__init__`` may set them.
Everything else is optional (see docs/controllers.md).
"""

from __future__ import annotations

import importlib
import inspect
from importlib.metadata import entry_points

from ..errors import ParameterError, RapmError
from .law import Law, check_parameters, did_you_mean

#: The shipped laws: short name -> import path.
BUILTINS = {
    "apd": "rapm.control.apd:APD",
    "coordination": "rapm.control.coordination:Coordination",
    "computed_torque": "rapm.control.computed_torque:ComputedTorque",
    "pd": "rapm.control.pd:JointPD",
}

#: The entry-point group installed packages register their laws in.
ENTRY_POINT_GROUP = "rapm.controllers"

#: Constructor arguments every controller takes; never a law parameter.
RESERVED = ("model", "trajectory", "sample_time")

REQUIRED_METHODS = ("reset", "step", "signals")


class ControllerError(RapmError, ValueError):
    """A controller kind that cannot be resolved, or a class that does not meet the
    controller interface."""


def _entry_points() -> dict:
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def available() -> list[str]:
    """Every kind that resolves by name: the built-ins and the installed entry points."""
    return sorted({*BUILTINS, *_entry_points()})


def _import(path: str, kind: str):
    module, _, attr = path.partition(":")
    if not module or not attr:
        raise ControllerError(
            f"controller.kind = {kind!r}: an import path must read 'package.module:ClassName'"
        )
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        raise ControllerError(
            f"controller.kind = {kind!r}: module '{module}' does not import ({exc})"
        ) from None
    except (Exception, SystemExit) as exc:  # the user's module raised (or exited) importing
        raise ControllerError(
            f"controller.kind = {kind!r}: importing '{module}' raised {type(exc).__name__}: {exc}"
        ) from None
    obj = mod
    for part in attr.split("."):
        if not hasattr(obj, part):
            names = [n for n in dir(mod) if not n.startswith("_")]
            raise ControllerError(
                f"controller.kind = {kind!r}: module '{module}' has no '{attr}'"
                f"{did_you_mean(attr, names)}"
            )
        obj = getattr(obj, part)
    return obj


def resolve(kind) -> type:
    """The controller class ``kind`` names (see the module docstring)."""
    if not isinstance(kind, str) or not kind.strip():
        raise ParameterError(
            "controller.kind", kind, f"must be a name ({', '.join(available())}) or 'module:Class'"
        )
    if kind in BUILTINS:
        cls = _import(BUILTINS[kind], kind)
    elif ":" in kind:
        cls = _import(kind, kind)
    else:
        eps = _entry_points()
        if kind not in eps:
            names = available()
            raise ParameterError(
                "controller.kind",
                kind,
                f"unknown controller{did_you_mean(kind, names)}; one of {', '.join(names)}, "
                "or an import path 'package.module:ClassName'",
            )
        try:
            cls = eps[kind].load()
        except (Exception, SystemExit) as exc:
            raise ControllerError(
                f"controller.kind = {kind!r}: its entry point {eps[kind].value!r} does not "
                f"load ({type(exc).__name__}: {exc})"
            ) from None
    check_interface(cls, kind)
    return cls


def check_interface(cls, kind: str = "") -> None:
    """Raise :class:`ControllerError` saying what ``cls`` lacks of the interface."""
    where = f"controller.kind = {kind!r}: " if kind else ""
    if not inspect.isclass(cls):
        what = type(cls).__name__
        raise ControllerError(f"{where}names a {what}, not a controller class")
    # ``name`` (and ``n``) may be set in ``__init__``: checked on the instance
    # (:func:`check_instance`)
    missing = [m for m in REQUIRED_METHODS if not callable(getattr(cls, m, None))]
    if missing:
        raise ControllerError(
            f"{where}class {cls.__qualname__} does not meet the controller interface: "
            f"missing {', '.join(missing)} (needs name, n, reset(qa), step(k, t, qa) -> tau, "
            "signals())"
        )
    if issubclass(cls, Law):
        return
    try:
        sig = inspect.signature(cls)
    except (TypeError, ValueError):
        return
    params = list(sig.parameters.values())
    positional = [
        p
        for p in params
        if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.VAR_POSITIONAL)
    ]
    if len(positional) < 3 and not any(p.kind == p.VAR_POSITIONAL for p in params):
        raise ControllerError(
            f"{where}class {cls.__qualname__} must be constructed as "
            f"{cls.__qualname__}(model, trajectory, sample_time, **parameters); its "
            f"constructor is {cls.__qualname__}{sig}"
        )


def parameters(cls) -> dict | None:
    """``{name: default}`` of the parameters ``cls`` accepts (None: any keyword)."""
    if issubclass(cls, Law):
        return cls.Params.defaults()
    sig = inspect.signature(cls)
    out = {}
    for i, p in enumerate(sig.parameters.values()):
        if p.kind == p.VAR_KEYWORD:
            return None
        if i < 3 or p.kind in (p.VAR_POSITIONAL, p.POSITIONAL_ONLY):
            continue
        out[p.name] = None if p.default is p.empty else p.default
    return out


def check_model(model, field: str = "model") -> None:
    """Refuse anything but a :class:`rapm.Mechanism` where one is wanted (a preset's name,
    a path, a parameter record: an ``AttributeError`` deep in a law otherwise)."""
    from ..mechanism import Mechanism

    if not isinstance(model, Mechanism):
        hint = f" (load it: rapm.load_mechanism({model!r}))" if isinstance(model, str) else ""
        raise ParameterError(field, type(model).__name__, f"must be a rapm.Mechanism{hint}")


def make_controller(kind, model, trajectory, sample_time: float, /, **params):
    """A controller of ``kind`` for the nominal ``model``; a parameter the law does not
    have is refused with a did-you-mean, and so are the reserved names."""
    check_model(model)
    cls = resolve(kind)
    for key in params:
        if key in RESERVED:
            raise ParameterError(
                f"controller.{key}",
                params[key],
                "is not a controller parameter: the experiment sets it"
                + (
                    " (the [trajectory] table)" if key == "trajectory" else f" ([experiment] {key})"
                ),
            )
    allowed = parameters(cls)
    if allowed is not None:
        check_parameters(params, list(allowed), kind)
    try:
        ctl = cls(model, trajectory, sample_time, **params)
    except RapmError:
        raise
    except (Exception, SystemExit) as exc:
        raise ControllerError(
            f"controller.kind = {kind!r}: constructing {cls.__qualname__} raised "
            f"{type(exc).__name__}: {exc}"
        ) from None
    check_instance(ctl, model.n, kind)
    return ctl


def check_instance(ctl, n: int, kind: str = "") -> None:
    """Raise :class:`ControllerError` when the constructed controller ``ctl`` has no
    ``name`` that is a non-empty string (results, tables and figures are labelled by
    it), or an ``n`` other than the mechanism's ``n`` chains."""
    where = f"controller.kind = {kind!r}: " if kind else ""
    who = type(ctl).__qualname__
    name = getattr(ctl, "name", None)
    if name is None:
        raise ControllerError(
            f'{where}{who} has no name: set `name = "my_law"` on the class or '
            "`self.name` in __init__ (needs name, n, reset(qa), step(k, t, qa) -> tau, "
            "signals())"
        )
    if not isinstance(name, str) or not name.strip():
        raise ControllerError(
            f"{where}{who}.name = {name!r}: must be a non-empty string (it labels the "
            "results and figures)"
        )
    got = getattr(ctl, "n", None)
    if got != n:
        raise ControllerError(
            f"{where}its n = {got!r} is not the mechanism's number of chains, {n}"
        )
