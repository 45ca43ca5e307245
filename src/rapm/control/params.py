"""Parameter records of controller laws: frozen dataclasses that validate themselves.

A law's parameters are one frozen dataclass deriving from :class:`LawParams`. Its fields
are validated by their annotation, once, in ``__post_init__``:

* ``Gain`` -- a (m, m) symmetric positive-semidefinite matrix given as a number
  (``k I``), ``m`` numbers (a diagonal) or a matrix; stored as a tuple of row tuples
  (hashable, frozen), read as an array with :func:`gain_array`;
* ``float`` -- a finite number, ``>= 0`` unless the field's metadata says otherwise
  (``field(default=..., metadata={"min": 0.0, "strict": True, "unit": "Hz"})``);
  ``float | None`` also accepts ``None``;
* ``int`` -- an integer (not a bool) with the same bounds;
* ``bool``;
* ``Literal["a", "b"]`` -- one of the listed strings.

Every refusal is a :class:`~rapm.errors.ParameterError` naming the field (``Kd``), the
value and what is allowed. :meth:`LawParams.settings` is the record as plain data, for
result files; :meth:`LawParams.fields` lists the parameter names a law accepts.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..errors import ParameterError

#: The annotation of a gain matrix field (see the module docstring).
Gain = typing.NewType("Gain", object)

#: Task-space dimension of the planar machines (``qe = [x, y]``).
TASK_DIM = 2


def gain_matrix(value, name: str, size: int = TASK_DIM) -> np.ndarray:
    """A gain as a (size, size) matrix from a scalar (``k I``), a diagonal list, or a
    full symmetric positive-semidefinite matrix."""
    allowed = f"must be a number, {size} numbers (a diagonal) or a {size}x{size} matrix"
    if isinstance(value, bool) or isinstance(value, str):
        raise ParameterError(name, value, allowed)
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(name, value, allowed) from None
    if a.ndim == 0:
        a = float(a) * np.eye(size)
    elif a.shape == (size,):
        a = np.diag(a)
    if a.shape != (size, size) or not np.all(np.isfinite(a)):
        raise ParameterError(name, value, allowed)
    if not np.allclose(a, a.T) or np.min(np.linalg.eigvalsh(0.5 * (a + a.T))) < 0:
        raise ParameterError(name, value, "must be symmetric positive semi-definite")
    return np.ascontiguousarray(a)


def gain_array(value) -> np.ndarray:
    """A stored ``Gain`` field (tuple of rows) as a C-contiguous float array."""
    return np.ascontiguousarray(np.asarray(value, dtype=float))


def check_number(name: str, value, minimum: float = 0.0, strict: bool = False) -> float:
    """``value`` as a float, or a :class:`ParameterError` naming ``name``."""
    ok = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
    if ok:
        v = float(value)
        ok = math.isfinite(v) and (v > minimum if strict else v >= minimum)
    if not ok:
        rel = ">" if strict else ">="
        raise ParameterError(name, value, f"must be a finite number {rel} {minimum:g}")
    return v


def check_sample_time(sample_time) -> float:
    """A sample time [s]: a finite number > 0."""
    if (
        isinstance(sample_time, bool)
        or not isinstance(sample_time, (int, float))
        or not (math.isfinite(sample_time) and sample_time > 0)
    ):
        raise ParameterError("sample_time", sample_time, "must be a finite number > 0 [s]")
    return float(sample_time)


def check_choice(name: str, value, allowed: tuple) -> int:
    """The index of ``value`` in ``allowed``, or a :class:`ParameterError` naming ``name``."""
    if not isinstance(value, str) or value not in allowed:
        raise ParameterError(name, value, f"must be one of {allowed}")
    return allowed.index(value)


def _shape(value) -> tuple:
    """``np.shape(value)``, or ``()`` for what is not an array (a string, a ragged list)."""
    if isinstance(value, (str, bytes, dict)):
        return ()
    try:
        return np.shape(value)
    except (ValueError, TypeError):
        return ()


def _validate(name: str, hint, value, meta: dict):
    """``value`` checked (and normalised) against the annotation ``hint``."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if hint is Gain:  # 3 numbers or a 3x3 matrix: a platform's gain (m = 3)
        size = 3 if _shape(value) in ((3,), (3, 3)) else TASK_DIM
        return tuple(tuple(float(x) for x in row) for row in gain_matrix(value, name, size))
    if origin is Literal:
        check_choice(name, value, tuple(args))
        return value
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        if value is None and type(None) in args:
            return None
        if len(inner) == 1:
            return _validate(name, inner[0], value, meta)
        return value
    if hint is bool:
        if not isinstance(value, (bool, np.bool_)):
            raise ParameterError(name, value, "must be true or false")
        return bool(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ParameterError(name, value, "must be an integer")
        check_number(name, value, meta.get("min", 0.0), meta.get("strict", False))
        return int(value)
    if hint is float:
        return check_number(name, value, meta.get("min", 0.0), meta.get("strict", False))
    return value


_HINTS: dict[type, dict] = {}


def _hints(cls) -> dict:
    """``typing.get_type_hints(cls)``, evaluated once per class (it compiles every
    string annotation each time)."""
    hints = _HINTS.get(cls)
    if hints is None:
        hints = _HINTS[cls] = typing.get_type_hints(cls, include_extras=False)
    return hints


@dataclass(frozen=True, kw_only=True)
class LawParams:
    """Base of every law's parameter record (see the module docstring)."""

    def __post_init__(self):
        hints = _hints(type(self))
        for f in dataclasses.fields(self):
            value = _validate(f.name, hints[f.name], getattr(self, f.name), dict(f.metadata))
            object.__setattr__(self, f.name, value)
        self.check()

    def check(self) -> None:
        """Checks that involve several fields; none by default."""

    @classmethod
    def fields(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def defaults(cls) -> dict:
        out = {}
        for f in dataclasses.fields(cls):
            if f.default is not dataclasses.MISSING:
                out[f.name] = f.default
            elif f.default_factory is not dataclasses.MISSING:
                out[f.name] = f.default_factory()
        return out

    def settings(self) -> dict:
        """The record as plain data (gains as nested lists)."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = [list(r) for r in v] if isinstance(v, tuple) else v
        return out

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)

    @classmethod
    def make(cls, **parameters):
        """``cls(**parameters)``, validated once per process for each distinct set of
        values: the record is frozen, so the runs of a sweep share one. A failing set is
        validated (and refused) every time."""
        try:
            key = (cls, tuple(sorted((k, _frozen(v)) for k, v in parameters.items())))
            hit = _MADE.get(key)
        except TypeError:  # a value that cannot be a key: validate every time
            return cls(**parameters)
        if hit is None:
            hit = cls(**parameters)
            if len(_MADE) >= 512:
                _MADE.clear()
            _MADE[key] = hit
        return hit


_MADE: dict = {}


def _frozen(value):
    """A hashable, type-exact stand-in for a parameter value (TypeError if none)."""
    if isinstance(value, np.ndarray):
        return ("ndarray", str(value.dtype), value.shape, tuple(value.ravel().tolist()))
    if isinstance(value, (list, tuple)):
        return (type(value).__name__, tuple(_frozen(v) for v in value))
    if value is None or isinstance(value, (bool, int, float, str, np.generic)):
        return (type(value).__name__, value)
    raise TypeError(type(value).__name__)


@dataclass(frozen=True, kw_only=True)
class ObserverParams(LawParams):
    """The state estimator every encoder-feedback law shares (:mod:`.observer`)."""

    velocity: Literal["backward_difference", "filtered"] = "backward_difference"
    cutoff_hz: float = dataclasses.field(
        default=100.0, metadata={"min": 0.0, "strict": True, "unit": "Hz"}
    )


#: Where the friction model is evaluated: measured rates, desired rates, or not at all.
FRICTION_VELOCITY = ("measured", "desired", "none")
FrictionVelocity = Literal["measured", "desired", "none"]
