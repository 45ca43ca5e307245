"""The one way to define a controller law on encoder feedback.

A law is one class deriving from :class:`Law`, in one file, with

* ``name`` -- its short name (``"apd"``);
* optionally its metadata, class attributes read by figures, tuning and ``rapm compare``
  (checked by :func:`check_metadata` when the law is resolved):

  - ``label``, ``color``, ``linestyle`` -- its look in every figure (``None``: derived
    from the name);
  - ``search_space`` -- tunable parameter -> ``(low, high)`` bounds in the parameter's
    unit, searched log-uniformly when ``low > 0`` (what ``rapm compare`` tunes);
  - ``variants`` -- named fixed-option variants, ``{"pinv": {"map": "pinv"}}``: the row
    ``<name>_pinv`` of ``rapm compare`` and of the figures;
  - ``references`` -- named reference parameter sets, ``{"paper": {"Kp": 35000.0}}``:
    the budget reference ``<name>-paper`` (the first one is the law's context row in
    ``rapm compare``);
  - ``variant_looks`` -- the look of a named row derived from the law (a variant, or
    another row such as the reproduction's fairness-scaled one): suffix ->
    ``{"label", "color", "linestyle"}``;
* ``Params`` -- its parameter record, a frozen :class:`~.params.LawParams` dataclass
  (derive from :class:`~.params.ObserverParams` to get the shared estimator options
  ``velocity`` and ``cutoff_hz``);
* ``signals_spec`` -- the law's own signals, each a :class:`Signal` (name, size, unit);
* optionally ``fair_gains`` -- the gains the fairness rule scales together;
* its step, in one or both of two forms:

  - ``law(self, k, est, ref) -> tau`` in Python (or ``(tau, {signal: value})``), where
    ``est`` is the observer's :class:`~.observer.Estimate` and ``ref`` the
    :class:`RefRow` of sample ``k``;
  - ``kernel`` -- a compiled function (``rapm._jit.kernel`` or ``numba.njit``)
    ``kernel(model, params, state, est, ref, tau, sig)`` that writes the torques into
    ``tau`` (n,) and the law's signals, packed in ``signals_spec`` order, into ``sig``.
    ``model`` is a :class:`KernelModel`, ``params`` what :meth:`Law.kernel_params`
    returns (a ``NamedTuple``), ``state`` what :meth:`Law.initial_state` returns (an
    array or a ``NamedTuple`` of arrays, updated in place). With a kernel the closed
    loop is compiled end to end; without one it calls ``law`` from Python.

Everything else -- the reference on the sample grid, the observer, ``reset``/``step``/
``signals``/``settings``, the checks -- is this base class's. The built-in laws (APD,
coordination, computed torque, joint PD) are defined exactly this way; so is the worked
example in docs/controllers.md.

Timing: at sample ``k`` (``t_k = k T_s``) the loop calls ``step(k, t_k, qa)`` with the
encoder angles read at ``t_k``; the returned torques are held until ``t_{k+1}``.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import ClassVar, NamedTuple

import numpy as np

from .._jit import JIT_ENABLED, describe, specialize
from ..errors import ParameterError, WorkspaceError
from ..mechanism import Mechanism
from ..trajectories import Trajectory
from .observer import (
    EncoderObserver,
    Estimate,
    ObserverData,
    ObserverWork,
    observe_into,
    observer_work,
)
from .params import LawParams, ObserverParams, check_sample_time
from .platform_laws import (
    check_point_gains,
    platform_compiled_step,
    platform_entry,
    platform_kernel_model,
    platform_observer_work,
)
from .reference import Reference


class Signal(NamedTuple):
    """One named signal of a law: ``size`` a number, or ``"n"`` (one per chain) or
    ``"m"`` (one per task coordinate); ``unit`` in SI."""

    name: str
    size: int | str
    unit: str
    description: str = ""


#: The observer's signals, which every encoder law reports first.
OBSERVER_SIGNALS = (
    Signal("qe_hat", "m", "m", "least-squares forward kinematics of the encoders"),
    Signal("dqe_hat", "m", "m/s", "task velocity estimate"),
    Signal("dqa_hat", "n", "rad/s", "joint rate estimate"),
    Signal("inconsistency", "n", "rad", "encoder inconsistency qa - IK(qe_hat)"),
)


def signal_layout(spec, n: int, m: int = 2) -> dict[str, slice]:
    """Where each signal of ``spec`` lives in a packed signal array."""
    out, i = {}, 0
    for s in spec:
        size = n if s.size == "n" else m if s.size == "m" else int(s.size)
        out[s.name] = slice(i, i + size)
        i += size
    return out


class KernelModel(NamedTuple):
    """The nominal model as compiled law kernels read it, with two scratch arrays the
    built-in laws write into instead of allocating (a law may use them too: they are
    overwritten by every step, and hold nothing between steps)."""

    P: np.ndarray  # (n, k) chain data (rapm.model.layout)
    me: float  # end-effector mass [kg]
    S: np.ndarray  # (n, m) scratch: the built-in laws' S at the estimate
    work: np.ndarray  # (2, n) scratch


def kernel_model(model: Mechanism) -> KernelModel:
    """The :class:`KernelModel` of the nominal ``model``, with fresh scratch."""
    return KernelModel(model.P, model.me, np.zeros((model.n, 2)), np.zeros((2, model.n)))


class RefRow(NamedTuple):
    """The reference at one sample: desired task motion and nominal joint references."""

    qe: np.ndarray  # (m,) [m]
    dqe: np.ndarray  # (m,) [m/s]
    ddqe: np.ndarray  # (m,) [m/s^2]
    qa: np.ndarray  # (n,) [rad] IK(qe_d) of the nominal model
    dqa: np.ndarray  # (n,) [rad/s] S(qe_d) dqe_d


class LawData(NamedTuple):
    """Everything a compiled controller step reads and updates (one record)."""

    model: KernelModel
    obs: ObserverData
    est: Estimate
    ref: np.ndarray  # (N, 3 m + 2 n) reference rows (rapm.control.reference)
    params: tuple
    state: object
    work: ObserverWork  # the observer's scratch


def controller_step(ctl, k, qa, tau, sig):
    """Template of one compiled controller step (observer, then the law ``LAW``, bound by
    :func:`rapm._jit.specialize`): from the encoder angles ``qa`` (n,) at sample ``k``
    write the torques into ``tau`` (n,) and the packed signals (observer's first) into
    ``sig``. ``ctl`` is a :class:`LawData`. Returns 0, or 1 when the readings do not
    assemble (``tau`` is then NaN and nothing is updated)."""
    model, obs, est, table, params, state, work = ctl  # locals: no refcounting per access
    n = qa.shape[0]
    e_qe, e_dqe, _, e_dqa, e_inc = est
    m = e_qe.shape[0]
    if observe_into(model.P, obs, qa, est, work) == 1:
        for i in range(n):
            tau[i] = np.nan
        return 1
    row = table[k]
    ref = RefRow(
        row[0:m], row[m : 2 * m], row[2 * m : 3 * m], row[3 * m : 3 * m + n], row[3 * m + n :]
    )
    LAW(model, params, state, est, ref, tau, sig[2 * m + 2 * n :])  # noqa: F821
    for j in range(m):
        sig[j] = e_qe[j]
        sig[m + j] = e_dqe[j]
    for i in range(n):
        sig[2 * m + i] = e_dqa[i]
        sig[2 * m + n + i] = e_inc[i]
    return 0


def boxed_step(box, k, qa, tau, sig):
    """Template: :func:`controller_step` (bound as ``CTL_STEP``) on the :class:`LawData`
    held in ``box`` (a :class:`LawBox`). Calling compiled code from Python with one
    boxed object costs one pointer to unbox, not the ~15 arrays of the record (a
    structref's meminfo: ~0.4 us, against ~2 us for a one-element typed list)."""
    return CTL_STEP(box.data, k, qa, tau, sig)  # noqa: F821


if JIT_ENABLED:
    from numba.core import types as _nb_types
    from numba.experimental import structref as _structref

    @_structref.register
    class LawBoxType(_nb_types.StructRef):
        """The numba type of a :class:`LawBox` (one field, ``data``)."""

        def preprocess_fields(self, fields):
            return tuple((name, _nb_types.unliteral(typ)) for name, typ in fields)

    class LawBox(_structref.StructRefProxy):
        """A :class:`LawData` held by reference in one compiled object (a numba
        structref), for :func:`boxed_step`."""

        def __new__(cls, data):
            return _structref.StructRefProxy.__new__(cls, data)

    _structref.define_proxy(LawBox, LawBoxType, ["data"])
else:  # pragma: no cover - the interpreted reference path boxes in a plain object

    class LawBox:
        """A :class:`LawData` held by reference (interpreted: a plain object)."""

        def __init__(self, data):
            self.data = data


def box_data(data):
    """Template: ``data`` in a :class:`LawBox` (see :func:`boxed_step`), specialised per
    law (``LAW`` bound, unused) so that each law's record type has its own cache entry:
    a shared one would hold every law's types, and a law from a module another process
    cannot import would break that entry for all."""
    return LawBox(data)


def entry_point(fn, *args):
    """The compiled entry of the dispatcher ``fn`` for the types of ``args`` (compiled
    or loaded from the cache now): calling it skips the dispatcher's type resolution
    (~2 us from Python). Only for arguments of exactly those types; ``fn`` itself when
    the kernels run interpreted."""
    if not JIT_ENABLED or not hasattr(fn, "get_overload"):
        return fn
    sig = tuple(fn.typeof_pyval(a) for a in args)
    fn.compile(sig)
    return fn.get_overload(sig)


def did_you_mean(word: str, choices) -> str:
    close = difflib.get_close_matches(str(word), list(choices), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def check_parameters(parameters: dict, allowed, who: str) -> None:
    """A :class:`ParameterError` for the first of ``parameters`` that the law ``who``
    does not have (with a did-you-mean and the list of those it has)."""
    for key in parameters:
        if key not in allowed:
            raise ParameterError(
                f"controller.{key}",
                parameters[key],
                f"not a parameter of '{who}'{did_you_mean(key, allowed)}; "
                f"its parameters: {', '.join(allowed) or '(none)'}",
            )


#: The keys of a look (``variant_looks`` entries).
LOOK_KEYS = ("label", "color", "linestyle")


def _meta_error(cls, attr: str, value, allowed: str):
    return ParameterError(f"{cls.__qualname__}.{attr}", value, allowed)


def check_metadata(cls) -> None:
    """Raise :class:`~rapm.errors.ParameterError` naming the first of ``cls``'s metadata
    attributes (see the module docstring) that is malformed: a look that is not a
    string, bounds that are not finite ``low < high`` pairs of a parameter the law has, a
    variant or reference that is not a mapping of the law's parameters. ``cls`` need not
    derive from :class:`Law` (missing attributes are the defaults); the parameter names
    are checked only where ``cls.Params`` says what they are."""
    params = getattr(cls, "Params", None)
    fields = params.fields() if isinstance(params, type) and hasattr(params, "fields") else None
    for attr in ("label", "color"):
        v = getattr(cls, attr, None)
        if v is not None and not isinstance(v, str):
            raise _meta_error(cls, attr, v, "must be a string or None")
    ls = getattr(cls, "linestyle", "-")
    if not isinstance(ls, (str, tuple)):
        raise _meta_error(cls, "linestyle", ls, "must be a matplotlib line style ('-', '--', ...)")

    def mapping(attr, value):
        if not isinstance(value, Mapping) or not all(isinstance(k, str) and k for k in value):
            raise _meta_error(cls, attr, value, "must be a mapping with non-empty string keys")

    def parameter(attr, key):
        if fields is not None and key not in fields:
            raise _meta_error(
                cls, attr, key, f"not a parameter of the law; its parameters: {', '.join(fields)}"
            )

    space = getattr(cls, "search_space", {})
    mapping("search_space", space)
    for key, b in space.items():
        parameter("search_space", key)
        ok = isinstance(b, (tuple, list)) and len(b) == 2
        ok = ok and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in b)
        if not ok or not (math.isfinite(b[0]) and math.isfinite(b[1]) and b[0] < b[1]):
            raise _meta_error(
                cls, f"search_space[{key!r}]", b, "must be (low, high), finite, low < high"
            )
    for attr in ("variants", "references", "variant_looks"):
        table = getattr(cls, attr, {})
        mapping(attr, table)
        for key, opts in table.items():
            where = f"{attr}[{key!r}]"
            mapping(where, opts)
            for k in opts:
                if attr != "variant_looks":
                    parameter(where, k)
                elif k not in LOOK_KEYS:
                    raise _meta_error(cls, where, k, f"must be one of {', '.join(LOOK_KEYS)}")


class Law:
    """Base of every encoder-feedback controller law (see the module docstring).

    Constructed as ``Law(model, trajectory, sample_time, **parameters)``: ``model`` the
    nominal :class:`~rapm.mechanism.Mechanism`, ``trajectory`` anything with
    ``duration`` and ``evaluate(t)``, ``sample_time`` [s]; the parameters are the
    fields of ``Params``.
    """

    name: ClassVar[str] = "law"
    #: Figures: the law's label, colour (any matplotlib colour) and line style; None:
    #: derived from ``name``.
    label: ClassVar[str | None] = None
    color: ClassVar[str | None] = None
    linestyle: ClassVar[str] = "-"
    #: Tuning: tunable parameter -> ``(low, high)`` [the parameter's unit], searched
    #: log-uniformly when ``low > 0`` (``rapm compare`` tunes exactly these).
    search_space: ClassVar[Mapping[str, tuple[float, float]]] = MappingProxyType({})
    #: Named fixed-option variants (``{"pinv": {"map": "pinv"}}`` -> ``<name>_pinv``).
    variants: ClassVar[Mapping[str, Mapping[str, object]]] = MappingProxyType({})
    #: Named reference parameter sets (``{"paper": {...}}`` -> budget ``<name>-paper``).
    references: ClassVar[Mapping[str, Mapping[str, object]]] = MappingProxyType({})
    #: The look of rows derived from the law: suffix -> ``{"label", "color", "linestyle"}``.
    variant_looks: ClassVar[Mapping[str, Mapping[str, object]]] = MappingProxyType({})
    Params: ClassVar[type[LawParams]] = ObserverParams
    signals_spec: ClassVar[tuple[Signal, ...]] = ()
    kernel: ClassVar = None
    #: The gains the paper's fairness rule scales together (``rapm simulate --fair``).
    fair_gains: ClassVar[tuple[str, ...]] = ()

    def __init__(
        self, model: Mechanism, trajectory: Trajectory, sample_time: float = 0.002, **parameters
    ):
        check_parameters(parameters, self.Params.fields(), self.name)
        self.params = self.Params.make(**parameters)
        self.model = model
        self.n = model.n
        self.trajectory = trajectory
        self.sample_time = check_sample_time(sample_time)
        p = self.params
        self.observer = EncoderObserver(
            model,
            self.sample_time,
            getattr(p, "velocity", "backward_difference"),
            getattr(p, "cutoff_hz", 100.0),
        )
        self.ref = Reference(model, trajectory, self.sample_time)
        self._platform = getattr(model, "task", "point") == "platform"
        self._layout = signal_layout(
            (*OBSERVER_SIGNALS, *self.signals_spec), self.n, getattr(model, "task_dim", 2)
        )
        self._nsig = max((s.stop for s in self._layout.values()), default=0)
        if not self._platform:
            check_point_gains(self)
        self._kparams = _platform_params(self) if self._platform else self.kernel_params()
        self.state = self.initial_state()
        self._tau = np.zeros(self.n)
        self._sig = np.full(self._nsig, np.nan)
        self._nobs = self._layout["inconsistency"].stop
        self._data = None
        self._boxed = None
        self._entry = None

    # ------------------------------------------------------- what a law defines
    def kernel_params(self):
        """The parameters as the kernel reads them (a ``NamedTuple`` of arrays and
        numbers); None by default."""
        return ()

    def initial_state(self):
        """The law's memory after ``reset`` (an array or a ``NamedTuple`` of arrays);
        none by default."""
        return np.zeros(0)

    def law(self, k: int, est: Estimate, ref: RefRow):
        """The law in Python: torques ``tau`` (n,) [N m], or ``(tau, {signal: value})``.
        By default the compiled ``kernel`` called from Python."""
        if self.kernel is None:
            raise NotImplementedError(f"{type(self).__name__} defines neither law() nor kernel")
        tau = np.zeros(self.n)
        type(self).kernel(
            kernel_model(self.model),
            self._kparams,
            self.state,
            est,
            ref,
            tau,
            self._sig[self._nobs :],
        )
        return tau

    # ----------------------------------------------------------- the protocol
    def settings(self) -> dict:
        """Every parameter of this controller, for the record beside results."""
        return {"kind": self.name, **self.params.settings()}

    def signal_units(self) -> dict[str, str]:
        return {s.name: s.unit for s in (*OBSERVER_SIGNALS, *self.signals_spec)}

    def reset(self, qa) -> None:
        """Back to the start with the encoder angles ``qa`` (n,) [rad]. The compiled
        entry of :meth:`step` is set up by the first step, or by :meth:`prepare`."""
        self.observer.reset(qa)
        self.state = self.initial_state()
        self._sig[:] = np.nan
        self._data = None
        self._boxed = None
        self._entry = None

    def prepare(self) -> None:
        """Set up the compiled entry of :meth:`step` (the record boxed for calls from
        Python, ~0.13 ms warm) now, not in the first step: a real-time loop calls it
        after :meth:`reset`. The compiled closed loop runs the step itself and never
        needs it."""
        self._entry = self._step_entry()

    def compiled_step(self):
        """The compiled controller step of this law (:func:`controller_step` with the
        law's kernel bound), or None if the law runs in Python."""
        if _python_law(type(self)):
            return None
        if self._platform:  # the law's registered platform kernel (.platform_laws)
            return platform_compiled_step(type(self))
        return specialize(controller_step, inline=True, LAW=type(self).kernel)

    def python_step(self, steps: int | None = None):
        """``(fn, arg)`` to run the compiled step from Python as ``fn(arg, k, qa, tau,
        sig)`` (the record boxed once: see :func:`boxed_step`), or None for a Python law."""
        step = self.compiled_step()
        if step is None:
            return None
        data = self.kernel_data(steps)
        if self._boxed is None or self._boxed[0] is not data:
            box = specialize(box_data, LAW=type(self).kernel)
            self._boxed = (data, box(data))
        fn = specialize(boxed_step, CTL_STEP=step)
        return describe(fn, f"the controller step for {self.name}"), self._boxed[1]

    def _step_entry(self, steps: int | None = None):
        """``(fn, box)`` for :meth:`step`: :meth:`python_step` with ``fn`` the compiled
        entry for ``step``'s argument types (:func:`entry_point`); ``()`` for a Python
        law."""
        entry = self.python_step(steps)
        if entry is None:
            return ()
        fn, box = entry
        return entry_point(fn, box, 0, self._tau, self._tau, self._sig), box

    def kernel_data(self, steps: int | None = None) -> LawData:
        """The compiled step's :class:`LawData`, sharing this object's memory (a run
        through it leaves this object where the run ended). ``steps``: the samples
        the reference must cover."""
        grew = self.ref.extend(steps) if steps is not None else False
        if self._data is None or grew:
            if self._platform:
                km, ow = platform_kernel_model(self.model), platform_observer_work(self.n)
            else:
                km, ow = kernel_model(self.model), observer_work(self.n)
            self._data = LawData(
                km,
                self.observer.data,
                self.observer.estimate,
                self.ref.table,
                self._kparams,
                self.state,
                ow,
            )
        return self._data

    def step(self, k: int, t: float, qa) -> np.ndarray:
        qa = np.ascontiguousarray(qa, dtype=float)
        if qa.shape != self._tau.shape:  # the compiled entry reads n floats
            raise ParameterError("qa", qa.tolist(), f"must be {self.n} encoder angles [rad]")
        entry = self._entry
        if entry is None or k >= len(self.ref.table):
            entry = self._entry = self._step_entry(k + 1)
        if entry:
            fn, arg = entry
            if fn(arg, int(k), qa, self._tau, self._sig) == 1:
                raise WorkspaceError(
                    f"the encoder readings qa = {np.round(qa, 6).tolist()} rad do not assemble"
                )
            return self._tau.copy()
        self.observer.update(qa)
        est = self.observer.estimate
        out = self.law(k, est, RefRow(*self.ref.at(k)))
        if isinstance(out, tuple):
            out, extra = out
            for key, value in extra.items():
                if key not in self._layout:
                    raise ParameterError(
                        f"{self.name}.signals",
                        key,
                        f"not in signals_spec{did_you_mean(key, self._layout)}",
                    )
                self._sig[self._layout[key]] = value
        lay = self._layout
        self._sig[lay["qe_hat"]] = est.qe
        self._sig[lay["dqe_hat"]] = est.dqe
        self._sig[lay["dqa_hat"]] = est.dqa
        self._sig[lay["inconsistency"]] = est.inconsistency
        return np.asarray(out, dtype=float)

    def signals(self) -> dict[str, np.ndarray]:
        """The last step's signals, by name (views of one packed array)."""
        return {key: self._sig[sl] for key, sl in self._layout.items()}

    def signal_names(self) -> dict[str, slice]:
        """The packed layout of :meth:`signals` (name -> slice)."""
        return dict(self._layout)

    def clone(self):
        """A fresh controller with the same parameters, sharing the reference (cheap:
        for many runs of one configuration)."""
        other = object.__new__(type(self))
        other.__dict__.update(self.__dict__)
        other.observer = EncoderObserver(
            self.model,
            self.sample_time,
            self.observer.params.velocity,
            self.observer.params.cutoff_hz,
        )
        other.state = other.initial_state()
        other._tau = np.zeros(self.n)
        other._sig = np.full(self._nsig, np.nan)
        other._data = None
        other._boxed = None
        other._entry = None
        return other


def _platform_params(law):
    """The kernel parameters of ``law`` on a platform machine: a built-in law's with its
    gains made 3x3 (:func:`rapm.control.platform_laws.platform_gain`); a compiled law
    without a platform kernel is refused naming ``controller``; a Python law keeps its
    own."""
    if _python_law(type(law)):
        return law.kernel_params()
    entry = platform_entry(type(law))
    if entry is None:
        raise ParameterError(
            "controller",
            law.name,
            "has a compiled kernel for point machines only; on a platform machine a law "
            "defines law(self, k, est, ref) in Python (3-vector est.qe, ref.qe), or "
            "registers a platform kernel (rapm.control.platform_laws.register_platform_kernel)",
        )
    return entry[1](law)


def _python_law(cls) -> bool:
    """Whether ``cls`` runs its law in Python: the nearest class in its MRO that defines
    ``law`` or ``kernel`` decides (a subclass of a compiled law that overrides ``law``
    runs its own Python law)."""
    for klass in cls.__mro__:
        if klass is Law:
            return True
        if klass.__dict__.get("kernel") is not None:
            return False
        if "law" in klass.__dict__:
            return True
    return True
