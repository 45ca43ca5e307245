"""The paper's fairness rule for any law: its gains scaled down together until its
control input is no larger than a reference run's.

:func:`match_peak_torque` finds, by bisection on the same plant draw, the largest
``s`` in (0, 1] such that the experiment's law with each named gain multiplied by ``s``
stays stable with a whole-run peak torque no larger than ``peak_limit``. It works for
every law, built-in or registered: the gains are read from the experiment's
``controller_options`` or, if not given there, from the law's defaults.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from ..control.law import Law
from ..control.registry import parameters, resolve
from ..errors import ParameterError
from ..experiments.run import Experiment, run
from ..simulation.result import metrics

#: The reference of the paper's rule: APD at the paper's gains.
REFERENCES = {"apd": ("apd", {"Kp": 35000.0, "Kv": 300.0})}


def _scaled(value, s: float, name: str):
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"controller.{name}", value, "is not a numeric gain") from None
    if a.size == 0 or not np.all(np.isfinite(a)):
        raise ParameterError(f"controller.{name}", value, "is not a numeric gain")
    return float(a * s) if a.ndim == 0 else (a * s).tolist()


def gain_values(exp: Experiment, names: Sequence[str]) -> dict:
    """The current values of the gains ``names`` of ``exp``'s law (given, or as the law
    filled them in)."""
    cls = resolve(exp.controller)
    defaults = parameters(cls) or {}
    record = None
    if issubclass(cls, Law):
        record = cls.Params(**exp.controller_options)
    out = {}
    for name in names:
        if name in exp.controller_options:
            out[name] = exp.controller_options[name]
        elif record is not None and getattr(record, name, None) is not None:
            value = getattr(record, name)
            out[name] = [list(r) for r in value] if isinstance(value, tuple) else value
        elif name in defaults and defaults[name] is not None:
            out[name] = defaults[name]
        else:
            raise ParameterError(
                "fair-params",
                name,
                f"not a gain of '{exp.controller}' with a value; its parameters: "
                f"{', '.join(defaults) or '(unknown)'}",
            )
        _scaled(out[name], 1.0, name)
    return out


def reference_run(exp: Experiment, reference: str = "apd", model=None):
    """``(run, peak)``: the reference law's run on ``exp``'s plant draw and its whole-run
    peak torque [N m] (the baseline a fair comparison shows beside the law)."""
    if reference not in REFERENCES:
        raise ParameterError("fair-reference", reference, f"must be one of {sorted(REFERENCES)}")
    kind, opts = REFERENCES[reference]
    r = run(replace(exp, controller=kind, controller_options=dict(opts)), model)
    m = metrics(r)
    if not m["stable"]:
        raise ParameterError("fair-reference", reference, "its run is unstable on this plant")
    return r, float(max(m["peak_torque_Nm"]))


def reference_peak(exp: Experiment, reference: str = "apd", model=None) -> float:
    """Whole-run peak torque [N m] of the reference law on ``exp``'s plant draw."""
    return reference_run(exp, reference, model)[1]


def match_peak_torque(
    exp: Experiment,
    names: Sequence[str],
    peak_limit: float,
    model=None,
    iterations: int = 14,
    max_scale: float = 1.0,
) -> tuple[float, dict]:
    """``(s, options)``: the largest ``s`` in (0, ``max_scale``] (to ``2**-iterations`` of
    the bracket) with the gains ``names`` scaled by ``s`` keeping the run stable and its
    peak torque <= ``peak_limit``. ``max_scale > 1`` also raises the gains of a law that
    uses less than its share (by doubling, then bisection): compared at equal peak
    torque, not only at no more."""
    if not names:
        raise ParameterError("fair-params", list(names), "name at least one gain to scale")
    base = gain_values(exp, names)

    def options(s):
        return {**exp.controller_options, **{k: _scaled(v, s, k) for k, v in base.items()}}

    def ok(s):
        m = metrics(run(replace(exp, controller_options=options(s)), model))
        return m["stable"] and max(m["peak_torque_Nm"]) <= peak_limit

    if not (np.isfinite(max_scale) and max_scale >= 1.0):
        raise ParameterError("max_scale", max_scale, "must be a finite number >= 1")
    if ok(1.0):
        lo = 1.0
        while lo < max_scale:  # raise: double while it still holds
            up = min(2.0 * lo, max_scale)
            if not ok(up):
                hi = up
                break
            lo = up
        else:
            return lo, options(lo)
        for _ in range(iterations):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ok(mid) else (lo, mid)
        return lo, options(lo)
    lo, hi = 0.0, 1.0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    if lo == 0.0:
        lo = hi * 2.0**-iterations
    return lo, options(lo)
