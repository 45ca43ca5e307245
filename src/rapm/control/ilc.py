"""Iterative learning control over repeated trials of the same path, wrapping any law
(Arimoto et al. 1984; the Q-filtered form of Bristow, Tharayil & Alleyne, "A survey of
iterative learning control", IEEE Control Systems 26, 2006).

Within a trial ``j`` the wrapped law runs unchanged and a learned joint-torque
feed-forward is added, sample by sample:

    tau_j(k) = law(k) + u_j(k)                                   (n,) [N m]

and the measured joint error ``e_j(k) = qa_d(k) - qa(k)`` (the encoders against the
nominal IK of the path: what the controller sees) is logged. Between trials
(:meth:`ILC.end_trial`, :func:`ilc_update`):

    u_{j+1}(k) = Q[ u_j(k) + gamma_p e_j(k + lead) + gamma_d e_j'(k + lead) ]

* ``update = "p"``: P-type (``gamma_d`` unused); ``"d"``: D-type (``gamma_p`` unused);
  ``"pd"``: both. ``e'`` is the central difference of the logged error [rad/s].
* ``Q``: a zero-phase low-pass (Butterworth of order ``q_order`` and cut-off
  ``q_cutoff_hz``, run forwards and backwards: ``scipy.signal.filtfilt``) -- it bounds
  the learning to the band where the update contracts, and adds no phase lag.
* ``lead`` [samples]: a torque applied at sample ``k`` shows in the encoders from
  ``k + 1`` on, from ``k + 2`` with a computation delay (default 2).
* ``project`` (default): ``e_j(k)`` is replaced by its projection
  ``S (S^T S)^{-1} S^T e_j(k)`` on the range of ``S(qe_d(k))`` (the nominal model's).
  With ``n > m`` encoders the readings of a miscalibrated machine disagree: the part of
  ``e`` orthogonal to ``range(S)`` is no motion of the machine and no torque can remove
  it (a torque there is internal force: ``S^T tau = 0``). Learning it would pile up
  internal torque trial after trial; projected, the learned torque lies in ``range(S)``
  and only moves the machine.

``law`` names the wrapped law (any kind :func:`rapm.control.resolve` accepts) and
``law_options`` its parameters. A trial is a run from :meth:`reset`: the feed-forward
and the learning survive ``reset``, the wrapped law's memory and the observer do not.
With a compiled wrapped law the step is compiled with the wrapped kernel inlined; a
Python wrapped law runs through :meth:`ILC.law`. Signals: the wrapped law's, then
``u_ff`` (n) [N m]. The trial-to-trial study is :func:`rapm.studies.learn.learn`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, Literal, NamedTuple

import numpy as np

from .._jit import specialize
from ..errors import ParameterError
from .law import Law, Signal, _python_law, check_parameters
from .params import LawParams

UPDATES = ("p", "d", "pd")


@dataclasses.dataclass(frozen=True, kw_only=True)
class ILCParams(LawParams):
    """The wrapped law and the learning update (SI units)."""

    law: str = "apd"
    law_options: dict = dataclasses.field(default_factory=dict)
    update: Literal["p", "d", "pd"] = "pd"
    gamma_p: float = 300.0  # [N m/rad]
    gamma_d: float = 3.0  # [N m s/rad]
    q_cutoff_hz: float = dataclasses.field(default=100.0, metadata={"strict": True})  # [Hz]
    q_order: int = dataclasses.field(default=2, metadata={"min": 1.0})
    lead: int = 2  # [samples]
    project: bool = True  # learn only the part of e in range(S(qe_d))

    def check(self):
        if not isinstance(self.law, str) or not self.law.strip() or self.law == "ilc":
            raise ParameterError(
                "law", self.law, "must name the wrapped law (a kind other than 'ilc')"
            )
        if not isinstance(self.law_options, dict):
            raise ParameterError(
                "law_options", self.law_options, "must be a table of the wrapped law's parameters"
            )
        if self.q_order > 8:
            raise ParameterError("q_order", self.q_order, "must be an integer in [1, 8]")

    def settings(self) -> dict:
        out = super().settings()
        out["law_options"] = dict(self.law_options)
        return out


class ILCParamsK(NamedTuple):
    inner: object  # the wrapped law's kernel parameters
    ff: np.ndarray  # (N, n) [N m] the learned feed-forward, per sample
    off: int  # where u_ff starts in the law's packed signals


class ILCState(NamedTuple):
    inner: object  # the wrapped law's state
    k: np.ndarray  # (1,) int64: the sample of the trial
    e: np.ndarray  # (N, n) [rad] the measured joint error of the trial


def ilc_template(model, params, state, est, ref, tau, sig):
    """Template of the compiled ILC step (``INNER``: the wrapped law's kernel)."""
    INNER(model, params.inner, state.inner, est, ref, tau, sig)  # noqa: F821
    k = state.k[0]
    ff = params.ff
    n = tau.shape[0]
    off = params.off
    if k < ff.shape[0]:
        for i in range(n):
            tau[i] += ff[k, i]
            sig[off + i] = ff[k, i]
    else:
        for i in range(n):
            sig[off + i] = 0.0
    if k < state.e.shape[0]:
        for i in range(n):
            d = ref.qa[i] - est.qa[i]
            state.e[k, i] = d - 2.0 * math.pi * math.floor((d + math.pi) / (2.0 * math.pi))
    state.k[0] = k + 1


def range_projectors(model, trajectory, sample_time: float, steps: int) -> np.ndarray:
    """``S (S^T S)^{-1} S^T`` (steps, n, n) of the nominal ``model`` at the desired
    ``qe_d(k T_s)``: the orthogonal projectors on the range of ``S``."""
    out = np.empty((steps, model.n, model.n))
    for k in range(steps):
        t = min(k * sample_time, trajectory.duration)
        S = model.jacobian(np.asarray(trajectory.evaluate(t)[0], dtype=float))
        out[k] = S @ np.linalg.solve(S.T @ S, S.T)
    return out


def ilc_update(
    ff: np.ndarray, e: np.ndarray, sample_time: float, p: ILCParams, proj=None
) -> np.ndarray:
    """The next trial's feed-forward ``Q[ff + gamma_p e(. + lead) + gamma_d e'(. +
    lead)]`` (N, n) [N m] from this trial's ``ff`` (N, n) [N m] and measured joint error
    ``e`` (K, n) [rad], K <= N samples (a shorter trial learns nothing past its end;
    the last ``lead`` samples of the shifted error hold its last value); ``proj``
    (N, n, n): projectors applied to ``e`` first (see ``project``). A pure function
    (see the module)."""
    from scipy.signal import butter, filtfilt

    N = ff.shape[0]
    K = min(len(e), N)
    if K == 0:
        return ff.copy()
    full = e[:K] if proj is None else np.einsum("kij,kj->ki", proj[:K], e[:K])
    lead = min(p.lead, K)
    shifted = np.concatenate([full[lead:], np.repeat(full[-1:], lead, axis=0)])
    step = np.zeros_like(ff)
    if p.update in ("p", "pd"):
        step[:K] += p.gamma_p * shifted
    if p.update in ("d", "pd") and K > 1:
        step[:K] += p.gamma_d * np.gradient(shifted, sample_time, axis=0)
    x = ff + step
    wn = p.q_cutoff_hz * 2.0 * sample_time  # of the Nyquist frequency
    if wn >= 1.0:
        return x
    b, a = butter(p.q_order, wn)
    if N <= 3 * max(len(a), len(b)):
        return x
    return filtfilt(b, a, x, axis=0)


_CLASSES: dict = {}


def _compiled_class(inner_cls):
    """The ILC class whose kernel is :func:`ilc_template` with ``inner_cls``'s kernel
    inlined (one per wrapped law class, memoised)."""
    hit = _CLASSES.get(inner_cls)
    if hit is None:
        kern = specialize(ilc_template, inline=True, INNER=inner_cls.kernel)
        hit = _CLASSES[inner_cls] = type(
            f"ILC_{inner_cls.__name__}", (ILC,), {"kernel": kern, "__module__": __name__}
        )
    return hit


class ILC(Law):
    """Iterative learning control wrapping any law (see the module)."""

    name = "ilc"
    label = "ILC"
    color = "#e377c2"
    linestyle = "-"
    Params = ILCParams
    search_space: ClassVar[dict] = {
        "gamma_p": (0.0, 3000.0),
        "gamma_d": (0.0, 30.0),
        "q_cutoff_hz": (5.0, 200.0),
    }
    references: ClassVar[dict] = {"p_type": {"update": "p"}, "d_type": {"update": "d"}}
    variants: ClassVar[dict] = {"p": {"update": "p"}, "d": {"update": "d"}, "pd": {"update": "pd"}}

    def __new__(cls, model=None, trajectory=None, sample_time=0.002, **parameters):
        if cls is ILC:
            from .registry import resolve

            law = parameters.get("law", "apd")
            if isinstance(law, str) and law.strip() and law != "ilc":
                inner_cls = resolve(law)
                if isinstance(inner_cls, type) and issubclass(inner_cls, Law):
                    if not _python_law(inner_cls):
                        cls = _compiled_class(inner_cls)
        return object.__new__(cls)

    def __init__(self, model, trajectory, sample_time: float = 0.002, **parameters):
        from .registry import make_controller

        check_parameters(parameters, ILCParams.fields(), "ilc")
        p = ILCParams.make(**parameters)
        inner = make_controller(p.law, model, trajectory, sample_time, **p.law_options)
        if not isinstance(inner, Law):
            raise ParameterError(
                "controller.law", p.law, "must name a law on rapm.control.Law to be wrapped"
            )
        self.inner = inner
        self.signals_spec = (
            *inner.signals_spec,
            Signal("u_ff", "n", "N m", "the learned feed-forward torque"),
        )
        self._steps = round(trajectory.duration / sample_time) + 1
        self._ff = np.zeros((self._steps, model.n))
        self._proj = (
            range_projectors(model, trajectory, sample_time, self._steps) if p.project else None
        )
        self.trials = 0
        super().__init__(model, trajectory, sample_time, **parameters)
        op = inner.observer.params
        self.observer = type(self.observer)(model, self.sample_time, op.velocity, op.cutoff_hz)

    # ----------------------------------------------------------- the law
    def kernel_params(self):
        lay = self.inner._layout
        off = self.inner._nsig - lay["inconsistency"].stop
        return ILCParamsK(self.inner._kparams, self._ff, off)

    def initial_state(self):
        return ILCState(
            self.inner.initial_state(),
            np.zeros(1, dtype=np.int64),
            np.zeros((self._steps, self.model.n)),
        )

    def law(self, k, est, ref):
        out = self.inner.law(k, est, ref)
        extra = {}
        if isinstance(out, tuple):
            out, extra = out
        tau = np.array(out, dtype=float)
        u = self._ff[k] if k < len(self._ff) else np.zeros(self.n)
        tau += u
        if k < len(self.state.e):
            d = ref.qa - est.qa
            self.state.e[k] = d - 2.0 * np.pi * np.floor((d + np.pi) / (2.0 * np.pi))
        self.state.k[0] = k + 1
        return tau, {**extra, "u_ff": u}

    def settings(self) -> dict:
        return {**super().settings(), "law_settings": self.inner.settings()}

    # ---------------------------------------------------- trial to trial
    @property
    def feedforward(self) -> np.ndarray:
        """The feed-forward of the next trial (N, n) [N m] (a copy)."""
        return self._ff.copy()

    def trial_error(self) -> np.ndarray:
        """The measured joint error of the trial run since the last :meth:`reset`
        (K, n) [rad], K the samples it ran."""
        k = int(self.state.k[0])
        return self.state.e[: min(k, len(self.state.e))].copy()

    def end_trial(self) -> np.ndarray:
        """Learn from the trial just run (:func:`ilc_update`); returns the new
        feed-forward (N, n) [N m], which the next trial (after :meth:`reset`) applies."""
        new = ilc_update(self._ff, self.trial_error(), self.sample_time, self.params, self._proj)
        self._ff[:] = new  # in place: the compiled record shares this array
        self.trials += 1
        return self.feedforward
