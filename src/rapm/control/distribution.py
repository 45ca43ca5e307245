"""Internal-force control and limit-aware torque distribution for every law (issue 23).

:class:`Redistribute` wraps any controller -- a built-in law, a user's law, compiled
or Python -- and re-distributes its torques: from the law's ``tau`` (n,) it forms the
task force ``F = S^T tau`` with the nominal model's ``S`` at the law's own pose
estimate ``qe_hat``, and chooses new torques with ``S^T tau' = F`` (the task-space
effect unchanged; only the null-space part, the internal load, changes):

* ``distribution = "law"`` (default): the law's own torques, plus the preload;
* ``"min_norm"``: ``(S^T)^+ F`` plus the preload;
* ``"limits"``: nearest the preloaded minimum-norm torques with every
  ``|tau_i| <= torque_limit``; when no distribution of ``F`` is within the limits, the
  largest fraction of ``F`` that is (its direction kept), and the sample is flagged;
* ``"minimax"``: the least ``max_i |tau_i|`` (among several, the one nearest the
  preload);
* ``"flank"``: every motor keeps its sign with a margin (``flank_signs``,
  ``flank_margin`` [N m]; within ``torque_limit`` if given), nearest the preload; when
  impossible, the ``"limits"`` torques and the sample flagged.

``preload`` [N m] is the internal torque along the unit null vector(s) ``Z`` of
``S^T`` (:func:`rapm.dynamics.distribution.null_basis_into`: on the paper's machine
the unit vector with all entries positive): one number per null direction, constant
or a schedule ``{t = [...], value = [...]}`` (piecewise linear in time [s], held
outside). The kernels are :mod:`rapm.dynamics.distribution`'s, which user laws may
call directly.

With a compiled law inside, the wrapper is itself a compiled controller step (the
law's step, then :func:`redistribute_into`), inlined into the compiled closed loop and
the lock-step batches; otherwise the loop calls :meth:`Redistribute.step`. Each sample
records the signals ``internal_torque`` (``Z^T tau``, N m) and ``distribution_status``
(0 ok, 1 the task force infeasible within the limits, 2 a flank lost).
"""

from __future__ import annotations

import copy
import math
from typing import NamedTuple

import numpy as np

from .._jit import describe, kernel, specialize
from ..errors import ParameterError
from ..mechanism.kernels import actuators as dist
from ..mechanism.kernels.point import jacobian_into
from .law import Signal, box_data, boxed_step, did_you_mean, signal_layout
from .wrappers import ControllerWrapper

#: The distributions, in the order of their kernel codes.
DISTRIBUTIONS = ("law", "min_norm", "limits", "minimax", "flank")

#: The ``[controller]`` keys this wrapper takes (every other key is the law's).
OPTION_KEYS = ("distribution", "preload", "torque_limit", "flank_margin", "flank_signs")

#: The flank margin when none is given [N m] (a design choice, not a measurement).
DEFAULT_FLANK_MARGIN = 0.1


class DistData(NamedTuple):
    """What :func:`redistribute_into` reads (and its scratch)."""

    mode: int  # index in DISTRIBUTIONS
    times: np.ndarray  # (K,) preload schedule knots [s]
    values: np.ndarray  # (K, r) preload at the knots [N m]
    limit: np.ndarray  # (n,) [N m], inf: none
    signs: np.ndarray  # (n,) +-1
    margin: np.ndarray  # (n,) [N m]
    sample_time: float  # [s]
    S: np.ndarray  # (n, m) scratch: S at the estimate
    F: np.ndarray  # (m,) scratch: the task force
    target: np.ndarray  # (r,) scratch: the preload now
    out: np.ndarray  # (n,) scratch
    work: dist.DistributionWork


class RedistData(NamedTuple):
    """The compiled step's record: the law's and the distribution's."""

    law: tuple  # the law's LawData
    dist: DistData


@kernel
def preload_at(times, values, t, out):
    """The preload schedule at time ``t`` [s] into ``out`` (r,): piecewise linear
    between the knots ``times`` (K,), ``values`` (K, r); the end values outside."""
    K, r = values.shape
    if K == 1 or t <= times[0]:
        for a in range(r):
            out[a] = values[0, a]
        return
    if t >= times[K - 1]:
        for a in range(r):
            out[a] = values[K - 1, a]
        return
    j = 0
    while times[j + 1] < t:
        j += 1
    w = (t - times[j]) / (times[j + 1] - times[j])
    for a in range(r):
        out[a] = values[j, a] + w * (values[j + 1, a] - values[j, a])


@kernel
def redistribute_into(P, qe, tau, d, k, sig):
    """Re-distribute the torques ``tau`` (n,) [N m] in place at sample ``k``: ``F = S^T
    tau`` with ``S`` of the chain data ``P`` at the estimate ``qe`` (m,), then the
    distribution ``d.mode`` of ``F`` with the preload of ``d`` (a :class:`DistData`).
    Writes ``Z^T tau`` (r,) and the status into ``sig`` (r + 1,); returns the status
    (:data:`rapm.dynamics.distribution.FEASIBLE` ...). Allocates nothing."""
    S, F, target, out, work = d.S, d.F, d.target, d.out, d.work
    n, m = S.shape
    r = n - m
    bad, _ = jacobian_into(P, qe[0], qe[1], S)
    if bad >= 0:
        for i in range(n):
            tau[i] = np.nan
        return dist.INFEASIBLE
    for a in range(m):
        acc = 0.0
        for i in range(n):
            acc += S[i, a] * tau[i]
        F[a] = acc
    preload_at(d.times, d.values, k * d.sample_time, target)
    mode = d.mode
    st = dist.FEASIBLE
    if mode == 0 or mode == 1:
        if mode == 0:
            for i in range(n):
                out[i] = tau[i]
        if not dist.min_norm_into(S, F, work, work.tau0):
            st = dist.INFEASIBLE
        dist.null_basis_into(S, work)
        Z = work.Z
        for i in range(n):
            acc = out[i] if mode == 0 else work.tau0[i]
            for a in range(r):
                acc += Z[i, a] * target[a]
            tau[i] = acc
    elif mode == 2:
        st = dist.limits_into(S, F, d.limit, target, work, tau)
    elif mode == 3:
        st = dist.minimax_into(S, F, target, work, tau)
    else:
        st = dist.flank_into(S, F, d.signs, d.margin, d.limit, target, work, tau)
    Z = work.Z
    for a in range(r):
        acc = 0.0
        for i in range(n):
            acc += Z[i, a] * tau[i]
        sig[a] = acc
    sig[r] = st
    return st


def redistributed_step(ctl, k, qa, tau, sig):
    """Template of the wrapped compiled step (``LAW_STEP`` bound: the law's compiled
    controller step): the law, then :func:`redistribute_into` at its estimate, its
    signals after the law's. ``ctl`` a :class:`RedistData`."""
    st = LAW_STEP(ctl.law, k, qa, tau, sig)  # noqa: F821
    if st != 0:
        return st
    d = ctl.dist
    nsig = sig.shape[0]
    r1 = d.target.shape[0] + 1
    redistribute_into(ctl.law.model.P, ctl.law.est.qe, tau, d, k, sig[nsig - r1 :])
    return 0


# ------------------------------------------------------------------ the options
def _number(field, v, what="a finite number"):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ParameterError(field, v, f"must be {what}")
    return float(v)


def _per_motor(field, v, n, check, what):
    """``v`` as (n,) floats: a number for every motor or a list of ``n``."""
    vals = list(v) if isinstance(v, (list, tuple, np.ndarray)) else [v]
    if len(vals) not in (1, n):
        raise ParameterError(field, v, f"must be one number or a list of {n} (one per motor)")
    out = np.array([_number(field, x, what) for x in vals], dtype=float)
    if not all(check(x) for x in out):
        raise ParameterError(field, v, f"must be {what}")
    return np.broadcast_to(out, (n,)).copy()


def _preload_vector(field, v, r):
    vals = list(v) if isinstance(v, (list, tuple, np.ndarray)) else [v]
    vals = [_number(field, x, "a finite number [N m]") for x in vals]
    if r == 0:
        if any(x != 0.0 for x in vals):
            raise ParameterError(
                field, v, "must be 0: this mechanism has no internal (null-space) direction"
            )
        return np.zeros(0)
    if len(vals) == 1 and r > 1 and vals[0] == 0.0:
        return np.zeros(r)
    if len(vals) != r:
        raise ParameterError(
            field, v, f"must be {r} number(s) [N m], one per null direction of S^T (n - m = {r})"
        )
    return np.array(vals, dtype=float)


def preload_schedule(value, r: int):
    """``(times (K,), values (K, r))`` of a ``preload`` option: a number, a list of ``r``
    numbers, or a table ``{t = [...], value = [...]}`` (times increasing, >= 0 [s])."""
    if isinstance(value, dict):
        extra = sorted(set(value) - {"t", "value"})
        if extra or "t" not in value or "value" not in value:
            raise ParameterError(
                "controller.preload",
                value,
                "a schedule is a table {t = [times, s], value = [preloads, N m]}",
            )
        ts, vs = value["t"], value["value"]
        if not isinstance(ts, (list, tuple)) or not isinstance(vs, (list, tuple)) or not ts:
            raise ParameterError("controller.preload", value, "t and value must be lists")
        if len(ts) != len(vs):
            raise ParameterError(
                "controller.preload.value", vs, f"must have one entry per time ({len(ts)})"
            )
        times = np.array([_number("controller.preload.t", t, "a time >= 0 [s]") for t in ts])
        if np.any(times < 0) or np.any(np.diff(times) <= 0):
            raise ParameterError("controller.preload.t", ts, "must be increasing times >= 0 [s]")
        values = np.array([_preload_vector("controller.preload.value", v, r) for v in vs])
        return times, values.reshape(len(ts), r)
    return np.zeros(1), _preload_vector("controller.preload", value, r).reshape(1, r)


def split_options(options: dict, law_parameters=None) -> tuple[dict, dict]:
    """``(law options, distribution options)`` of a ``[controller]`` table: the keys of
    :data:`OPTION_KEYS` are the wrapper's unless the law declares them itself (in
    ``law_parameters``)."""
    own = set(law_parameters or ())
    mine = {k: v for k, v in options.items() if k in OPTION_KEYS and k not in own}
    return {k: v for k, v in options.items() if k not in mine}, mine


# ------------------------------------------------------------------ the wrapper
class Redistribute(ControllerWrapper):
    """``inner``'s torques re-distributed (see the module): ``Redistribute(law, model,
    distribution="limits", torque_limit=20.0, preload=1.5)``. ``model`` is the nominal
    mechanism the law was built for; ``trajectory`` (optional) gives the start pose
    that fixes the default ``flank_signs`` (the signs of the first null vector there)."""

    #: The lock-step batches' cache tag (their typed lists of wrapped laws' records).
    kernel = redistribute_into

    def __init__(
        self,
        inner,
        model,
        *,
        distribution: str = "law",
        preload=0.0,
        torque_limit=None,
        flank_margin=None,
        flank_signs=None,
        trajectory=None,
    ):
        super().__init__(inner)
        self.model = model
        n = self.n
        qe0 = None
        if trajectory is not None:
            qe0 = np.asarray(trajectory.evaluate(0.0)[0], dtype=float)
        S0 = model.jacobian(qe0 if qe0 is not None else model.home)
        m = S0.shape[1]
        r = n - m
        self.r = r
        if not isinstance(distribution, str) or distribution not in DISTRIBUTIONS:
            raise ParameterError(
                "controller.distribution",
                distribution,
                f"must be one of {', '.join(DISTRIBUTIONS)}"
                + did_you_mean(distribution, DISTRIBUTIONS),
            )
        if torque_limit is None:
            if distribution == "limits":
                raise ParameterError(
                    "controller.torque_limit",
                    None,
                    'is required with distribution = "limits" (N m per motor)',
                )
            limit = np.full(n, np.inf)
        else:
            limit = _per_motor(
                "controller.torque_limit", torque_limit, n, lambda x: x > 0, "> 0 [N m]"
            )
        margin = _per_motor(
            "controller.flank_margin",
            DEFAULT_FLANK_MARGIN if flank_margin is None else flank_margin,
            n,
            lambda x: x >= 0,
            ">= 0 [N m]",
        )
        if distribution == "flank" and np.any(margin >= limit):
            raise ParameterError(
                "controller.flank_margin", flank_margin, "must be below the torque_limit"
            )
        if flank_signs is None:
            Z = dist.null_basis(S0) if r > 0 else np.ones((n, 1))
            signs = np.where(Z[:, 0] >= 0, 1.0, -1.0)
        else:
            signs = _per_motor(
                "controller.flank_signs", flank_signs, n, lambda x: x in (1.0, -1.0), "+1 or -1"
            )
        times, values = preload_schedule(preload, r)
        if len(times) > 1 and not hasattr(inner, "sample_time"):
            raise ParameterError(
                "controller.preload",
                preload,
                "a schedule needs a controller with a sample_time (the time of sample k)",
            )
        self.options = {
            "distribution": distribution,
            "preload": preload,
            "torque_limit": torque_limit,
            "flank_margin": float(margin[0]) if flank_margin is None else flank_margin,
            "flank_signs": signs.tolist() if flank_signs is None else flank_signs,
        }
        self._dist = DistData(
            DISTRIBUTIONS.index(distribution),
            times,
            values,
            limit,
            signs,
            margin,
            float(getattr(inner, "sample_time", 0.002)),
            np.zeros((n, m)),
            np.zeros(m),
            np.zeros(r),
            np.zeros(n),
            dist.distribution_work(n, m),
        )
        self._extra = (
            *(
                (Signal("internal_torque", r, "N m", "Z^T tau along the null basis of S^T"),)
                if r
                else ()
            ),
            Signal(
                "distribution_status", 1, "1", "0 ok, 1 infeasible within the limits, 2 flank lost"
            ),
        )
        self._esig = np.full(r + 1, np.nan)
        self._data = None
        self._boxed = None

    # -------------------------------------------------------------- identity
    @property
    def label(self):
        return getattr(self.inner, "label", None)

    @property
    def color(self):
        return getattr(self.inner, "color", None)

    @property
    def _kparams(self):  # what the lock-step batches compare between lanes
        return (getattr(self.inner, "_kparams", None), self._dist)

    @property
    def state(self):
        return getattr(self.inner, "state", None)

    def settings(self) -> dict:
        return {**super().settings(), **self.options}

    # --------------------------------------------------------------- signals
    def _inner_layout(self) -> dict:
        fn = getattr(self.inner, "signal_names", None)
        return fn() if callable(fn) else {}

    def signal_names(self) -> dict:
        lay = self._inner_layout()
        start = max((sl.stop for sl in lay.values()), default=0)
        own = signal_layout(self._extra, self.n)
        return {**lay, **{k: slice(sl.start + start, sl.stop + start) for k, sl in own.items()}}

    def signal_units(self) -> dict:
        fn = getattr(self.inner, "signal_units", None)
        units = fn() if callable(fn) else {}
        return {**units, **{s.name: s.unit for s in self._extra}}

    def signals(self) -> dict:
        out = dict(self.inner.signals())
        r = self.r
        if r:
            out["internal_torque"] = self._esig[:r]
        out["distribution_status"] = self._esig[r:]
        return out

    def clone(self):
        """A fresh wrapper with the same options around a clone of the law (its own
        scratch: clones may run in parallel threads)."""
        other = object.__new__(type(self))
        other.__dict__.update(self.__dict__)
        fn = getattr(self.inner, "clone", None)
        other.inner = fn() if callable(fn) else copy.deepcopy(self.inner)
        d = self._dist
        n, m = d.S.shape
        other._dist = d._replace(
            S=np.zeros((n, m)),
            F=np.zeros(m),
            target=np.zeros(n - m),
            out=np.zeros(n),
            work=dist.distribution_work(n, m),
        )
        other._esig = np.full(self._esig.shape, np.nan)
        other._data = None
        other._boxed = None
        return other

    # ------------------------------------------------------------------ steps
    def reset(self, qa) -> None:
        super().reset(qa)
        self._esig[:] = np.nan
        self._data = None
        self._boxed = None

    def compiled_step(self):
        """The law's compiled step followed by :func:`redistribute_into`, or None when
        the law runs in Python (the loop then calls :meth:`step`)."""
        fn = getattr(self.inner, "compiled_step", None)
        step = fn() if callable(fn) else None
        if step is None or not hasattr(self.inner, "kernel_data"):
            return None
        return specialize(redistributed_step, inline=True, LAW_STEP=step)

    def kernel_data(self, steps: int | None = None) -> RedistData:
        law = self.inner.kernel_data(steps)
        if self._data is None or self._data.law is not law:
            self._data = RedistData(law, self._dist)
        return self._data

    def python_step(self, steps: int | None = None):
        """``(fn, arg)`` running the compiled step from Python (as
        :meth:`rapm.control.law.Law.python_step`), or None."""
        step = self.compiled_step()
        if step is None:
            return None
        data = self.kernel_data(steps)
        if self._boxed is None or self._boxed[0] is not data:
            box = specialize(box_data, LAW=type(self.inner).kernel, DIST=redistribute_into)
            self._boxed = (data, box(data))
        fn = specialize(boxed_step, CTL_STEP=step)
        return describe(fn, f"the controller step for {self.name} (redistributed)"), self._boxed[1]

    def _estimate(self, qa):
        obs = getattr(self.inner, "observer", None)
        if obs is not None:
            return np.ascontiguousarray(obs.estimate.qe, dtype=float)
        sig = self.inner.signals() or {}
        if "qe_hat" in sig:
            return np.ascontiguousarray(sig["qe_hat"], dtype=float)
        return np.ascontiguousarray(self.model.forward_kinematics(qa), dtype=float)

    def step(self, k, t, qa) -> np.ndarray:
        tau = np.array(self.inner.step(k, t, qa), dtype=float)
        if tau.shape != (self.n,):
            return tau  # the loop names the wrong shape
        redistribute_into(self.model.P, self._estimate(qa), tau, self._dist, int(k), self._esig)
        return tau


def with_distribution(ctl, model, trajectory=None, **options):
    """``ctl`` wrapped in :class:`Redistribute` with ``options`` (the keys of
    :data:`OPTION_KEYS`), or ``ctl`` itself when there are none."""
    if not options:
        return ctl
    return Redistribute(ctl, model, trajectory=trajectory, **options)
