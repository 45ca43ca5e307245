"""Naming controllers: built-ins by short name, a user's law by import path or by an
installed package's entry point, and the check that a class meets the interface.

``kind`` in an experiment file's ``[controller]`` table (or ``Experiment.controller``):

* a built-in's short name: ``"apd"``, ``"coordination"``, ``"computed_torque"``, ``"pd"``,
  ``"adaptive"``, ``"nonlinear_ct"``, ``"smc"`` (sliding mode), ``"ilc"``;
* an import path ``"package.module:ClassName"``;
* the name of an entry point in the group ``rapm.controllers`` of an installed
  package (``[project.entry-points."rapm.controllers"] mylaw = "pkg.mod:MyLaw"``).

The class is constructed as ``ClassName(model, trajectory, sample_time, **parameters)``
and must have ``reset(qa)``, ``step(k, t, qa)`` and ``signals()``; ``name`` (a
non-empty string) and ``n`` are read from the instance, so ``__init__`` may set them.
Everything else is optional (see docs/controllers.md).

A law's metadata (:mod:`.law`: ``label``, ``color``, ``linestyle``, ``search_space``,
``variants``, ``references``, ``variant_looks``) is read here, so that nothing outside
``control/`` names a law:

* :func:`entries` -- the rows a name stands for in ``rapm compare`` and ``rapm sweep``:
  a kind (one row per variant of a law that has variants, else one), or a variant's row
  name ``<name>_<variant>`` (``coordination_pinv``);
* :func:`variant` -- ``(kind, options)`` of a kind or a variant's row name (what a
  sweep's ``kind`` grid takes);
* :func:`comparable` -- the built-ins that declare a search space (``rapm compare``'s
  default);
* :func:`reference` -- a named reference parameter set, ``<name>-<reference>``
  (``apd-paper``; ``_`` in the name may be written ``-``);
* :func:`look`, :func:`installed_look` -- ``(color, label, linestyle)`` of a built-in
  row name or an installed law's, for figures.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Mapping
from importlib.metadata import entry_points
from typing import NamedTuple

from ..errors import ParameterError, RapmError
from .distribution import split_options, with_distribution
from .law import Law, check_metadata, check_parameters, did_you_mean

#: The shipped laws: short name -> import path.
BUILTINS = {
    "apd": "rapm.control.apd:APD",
    "coordination": "rapm.control.coordination:Coordination",
    "computed_torque": "rapm.control.computed_torque:ComputedTorque",
    "pd": "rapm.control.pd:JointPD",
    "adaptive": "rapm.control.adaptive:Adaptive",
    "nonlinear_ct": "rapm.control.nonlinear_ct:NonlinearComputedTorque",
    "smc": "rapm.control.sliding_mode:SlidingMode",
    "ilc": "rapm.control.ilc:ILC",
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
    try:
        check_metadata(cls)
    except ParameterError as exc:
        raise ControllerError(f"{where}{exc}") from None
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
    """Refuse anything but a machine of :mod:`rapm.mechanism` (a point ``Mechanism`` or a
    ``PlatformMechanism``) where one is wanted (a preset's name, a path, a parameter
    record: an ``AttributeError`` deep in a law otherwise)."""
    from ..mechanism import BaseMechanism

    if not isinstance(model, BaseMechanism):
        hint = f" (load it: rapm.load_mechanism({model!r}))" if isinstance(model, str) else ""
        raise ParameterError(
            field, type(model).__name__, f"must be a rapm mechanism (point or platform){hint}"
        )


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
    # preload / distribution / torque_limit ...: the re-distribution wrapper's, for every law
    params, options = split_options(params, allowed)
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
    return with_distribution(ctl, model, trajectory, **options)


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


# ----------------------------------------------------------------- metadata
class Entry(NamedTuple):
    """One row of a comparison or a sweep: ``name`` the row's name (``coordination_pinv``),
    ``kind`` what :func:`resolve` takes, ``options`` the variant's fixed options (empty
    for a law without variants), ``cls`` the law's class."""

    name: str
    kind: str
    options: Mapping
    cls: type

    def search_space(self) -> dict[str, tuple[float, float]]:
        """The law's tunable parameters and bounds, those a variant fixes left out: its
        ``search_space``; for a law that declares none, its ``fair_gains`` a decade
        either side of their defaults (as ``rapm tune`` bounds an option by default),
        where those defaults are positive numbers; else empty (nothing to tune)."""
        space = getattr(self.cls, "search_space", {}) or derived_search_space(self.cls)
        return {k: tuple(float(x) for x in b) for k, b in space.items() if k not in self.options}

    def declared(self) -> bool:
        """Whether the law declares its search space (else it is derived)."""
        return bool(getattr(self.cls, "search_space", {}))

    def reference(self) -> tuple[str, dict]:
        """``(name, options)`` of the law's first named reference with the variant's
        options on top (the row's context run): ``("default", variant options)`` for a
        law that names none."""
        refs = getattr(self.cls, "references", {}) or {}
        name = next(iter(refs), "default")
        return name, {**dict(refs.get(name, {})), **dict(self.options)}


def derived_search_space(cls) -> dict[str, tuple[float, float]]:
    """A decade either side of the default of each of ``cls.fair_gains`` that is a
    positive number (the fallback of :meth:`Entry.search_space`)."""
    defaults = parameters(cls) if inspect.isclass(cls) else None
    out = {}
    for name in getattr(cls, "fair_gains", ()) or ():
        v = (defaults or {}).get(name)
        if isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0:
            out[name] = (v / 10.0, v * 10.0)
    return out


def _law_name(cls, kind: str) -> str:
    name = getattr(cls, "name", None)
    return name if isinstance(name, str) and name else kind


def _split(text: str, sep: str):
    """``(head, tail)`` splits of ``text`` at each ``sep``, the longest head first."""
    i = len(text)
    while (i := text.rfind(sep, 0, i)) > 0:
        yield text[:i], text[i + 1 :]


def _named(head: str) -> bool:
    return head in BUILTINS or ":" in head or head in _entry_points()


def entries(name: str) -> list[Entry]:
    """The rows ``name`` stands for (see the module docstring): a kind gives one row
    per variant of its law (``coordination`` -> ``coordination_pinv``,
    ``coordination_transpose``), or one; ``<kind>_<variant>`` gives that variant."""
    if not isinstance(name, str) or not name.strip():
        raise ParameterError("laws", name, "must be a controller name or 'module:Class'")
    name = name.strip()
    if _named(name):
        cls = resolve(name)
        base = _law_name(cls, name)
        variants = getattr(cls, "variants", {}) or {}
        if variants:
            return [Entry(f"{base}_{v}", name, dict(o), cls) for v, o in variants.items()]
        return [Entry(base, name, {}, cls)]
    for head, tail in _split(name, "_"):
        if _named(head):
            cls = resolve(head)
            variants = getattr(cls, "variants", {}) or {}
            if tail in variants:
                return [Entry(f"{_law_name(cls, head)}_{tail}", head, dict(variants[tail]), cls)]
    resolve(name)  # raises the unknown-controller message (with a did-you-mean)
    raise AssertionError("unreachable")  # pragma: no cover


def variant(name: str) -> tuple[str, dict]:
    """``(kind, options)`` of ``name``: a kind itself with no options, or a variant's row
    name ``<kind>_<variant>`` with the variant's fixed options (``coordination_pinv`` ->
    ``("coordination", {"map": "pinv"})``)."""
    if isinstance(name, str) and _named(name.strip()):
        resolve(name.strip())
        return name.strip(), {}
    (e,) = entries(name)
    return e.kind, dict(e.options)


def comparable() -> list[str]:
    """The built-in laws that declare a search space, in :data:`BUILTINS` order."""
    return [k for k in BUILTINS if getattr(resolve(k), "search_space", None)]


def references() -> list[str]:
    """The named references of the built-in laws (``apd-paper``...)."""
    return [f"{_law_name(resolve(k), k)}-{r}" for k in BUILTINS for r in resolve(k).references]


def reference(text: str, field: str = "budget") -> tuple[str, dict]:
    """``(kind, options)`` of the named reference ``<name>-<reference>`` (``apd-paper``,
    ``mypkg.laws:MyLaw-paper``; ``-`` may stand for ``_`` in the name, as in
    ``computed-torque-default``)."""
    if isinstance(text, str):
        for head, tail in _split(text, "-"):
            for kind in dict.fromkeys((head, head.replace("-", "_"))):
                if _named(kind):
                    refs = getattr(resolve(kind), "references", {}) or {}
                    if tail in refs:
                        return kind, dict(refs[tail])
    raise ParameterError(
        field,
        text,
        "reference must be a number > 0, base, or a law's named reference "
        f"NAME-REFERENCE ({', '.join(references())})",
    )


def _look_of(cls) -> tuple[str | None, str | None, object]:
    return (
        getattr(cls, "color", None),
        getattr(cls, "label", None),
        getattr(cls, "linestyle", "-"),
    )


def look(name: str) -> tuple[str | None, str | None, object] | None:
    """``(color, label, linestyle)`` of the built-in row ``name`` from its law's
    metadata (a built-in law's ``name``, or ``<name>_<suffix>`` with a suffix in its
    ``variant_looks``); None for any other name (see :func:`installed_look`)."""
    for kind in BUILTINS:
        cls = resolve(kind)
        base = _law_name(cls, kind)
        own = _look_of(cls)
        if name == base:
            return own
        if name.startswith(base + "_"):
            extra = (getattr(cls, "variant_looks", {}) or {}).get(name[len(base) + 1 :])
            if extra is not None:
                return (
                    extra.get("color", own[0]),
                    extra.get("label", own[1]),
                    extra.get("linestyle", own[2]),
                )
    return None


def installed_look(name: str) -> tuple[str | None, str | None, object] | None:
    """``(color, label, linestyle)`` of the installed law whose entry-point name is
    ``name`` (that one entry point is loaded; one that does not load has none), else
    None."""
    if isinstance(name, str) and name in _entry_points():
        try:
            return _look_of(resolve(name))
        except RapmError:
            return None
    return None
