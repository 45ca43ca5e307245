"""The machine as the fault detectors see it: one small view per machine class, so that
:mod:`.detect` and :class:`.tolerant.FaultTolerant` are written once for the point
machine (m = 2, its compiled kernels on ``P``) and the platform (m = 3, its compiled
kernels on the chain table ``T``).

A view answers, for a subset ``rows`` of the chains (the healthy encoders or drives):
least-squares FK and its inconsistency, per-chain IK, ``S`` and the task dynamics at
an estimate, the actuators' friction; and it says how task-space forces and
conditioning are measured:

* ``force_norm(v)``: the size of a task-space force ``v`` (m,) [N]: ``|v|`` on a point
  machine; on a platform ``|(Fx, Fy, M / L)|`` (a moment M [N m] counted as the force
  at the characteristic distance L [m] that makes it), so that a momentum threshold in
  N means the same along every task direction;
* ``condition(S_H)``: ``cond(S_H)`` on a point machine, the scale-aware
  ``cond(S_H diag(1, 1, 1/L))`` on a platform (a raw cond mixes 1/m with rad/rad:
  docs/model.md, "Conditioning").

The point view calls exactly the kernels the detectors called before the platform view
existed, in the same order with the same arguments (the point runs stay bit for bit).
"""

from __future__ import annotations

import numpy as np

from ..mechanism.kernels.actuators import friction
from ..mechanism.kernels.point import forward_kinematics, inverse_kinematics, task_terms


class PointView:
    """The point machine (``qe = [x, y]``, every ``qa`` an angle [rad])."""

    m = 2

    def __init__(self, model):
        self.model = model
        self.P = model.P
        self.me = model.me
        self.n = model.n

    def fk(self, rows, qa_rows, guess):
        """``(qe (m,), r (len(rows),))``: least-squares FK of the encoders ``rows`` and its
        inconsistency; NaNs if the readings do not assemble."""
        P = np.ascontiguousarray(self.P[np.asarray(rows, dtype=np.int64)])
        qe, r, _, status = forward_kinematics(
            P, np.ascontiguousarray(qa_rows, float), guess, True, 1e-13, 30
        )
        if status == 1:
            return np.full(self.m, np.nan), np.full(len(qa_rows), np.nan)
        return qe, r

    def ik(self, qe):
        """``qa`` (n,) of every chain at ``qe``, or None where some chain cannot reach."""
        qa, _, bad = inverse_kinematics(self.P, qe)
        return None if bad >= 0 else qa

    def ik_all(self, qe) -> np.ndarray:
        """``qa`` (n,) at ``qe`` as the kernel returns it (NaN where a chain cannot reach)."""
        return inverse_kinematics(self.P, qe)[0]

    def unreachable(self, qe) -> int:
        """The first chain (0-based) that cannot reach ``qe``, or -1."""
        return int(inverse_kinematics(self.P, qe)[2])

    def jacobian(self, rows, qe):
        """``S`` (len(rows), m) of the chains ``rows`` at ``qe``, or None."""
        rows = list(rows)
        P = self.P if len(rows) == self.n else np.ascontiguousarray(self.P[rows])
        _, _, S, _, _, bad, _ = task_terms(P, self.me, qe, np.zeros(2))
        return None if bad >= 0 else S

    def terms(self, qe, dqe):
        """``(Me, Ce, S, g)`` at the estimate, or None where it does not assemble."""
        Me, Ce, S, _, _, bad, _ = task_terms(self.P, self.me, qe, dqe)
        if bad >= 0 or not np.all(np.isfinite(S)):
            return None
        return Me, Ce, S, None

    def friction(self, dqa, smoothing):
        return friction(self.P, np.ascontiguousarray(dqa, float), smoothing)

    #: weights of the actuator-isolation fit (None: unweighted)
    fit_scale = None
    #: what :meth:`condition` computes, for messages
    cond_name = "cond"

    def force_norm(self, v) -> float:
        return float(np.hypot(*v))

    def distance(self, d) -> float:
        """The size [m] of a task-space difference ``d`` (m,)."""
        return float(np.hypot(*d))

    def condition(self, SH) -> float:
        return float(np.linalg.cond(SH))


class PlatformView:
    """A platform machine (``qe = [px, py, phi]``; ``qa`` in rad for RRR chains, in m for
    PRR and RPR chains: the encoder statistics are in the chains' own units)."""

    m = 3

    def __init__(self, model):
        from ..mechanism.kernels import platform as K

        self._K = K
        self.model = model
        self.T = model.T
        self.pl = model.pl
        self.n = model.n
        self.L = float(model.characteristic_length())
        self._w = {}
        self._scale = np.array([1.0, 1.0, 1.0 / self.L])

    def _work(self, k: int):
        w = self._w.get(k)
        if w is None:
            w = self._w[k] = self._K.platform_work(k)
        return w

    def fk(self, rows, qa_rows, guess):
        rows = np.asarray(rows, dtype=np.int64)
        T = self.T if len(rows) == self.n else np.ascontiguousarray(self.T[rows])
        w = self._work(len(rows))
        qe = np.empty(3)
        _, st = self._K.forward_kinematics_into(
            T, np.ascontiguousarray(qa_rows, float), np.asarray(guess, float), 1e-13, 30, w, qe
        )
        if st == 1:
            return np.full(3, np.nan), np.full(len(rows), np.nan)
        return qe, w.r.copy()

    def ik(self, qe):
        w = self._work(self.n)
        bad, _ = self._K.kinematics_into(self.T, np.asarray(qe, float), w)
        return None if bad >= 0 else w.qa.copy()

    def ik_all(self, qe) -> np.ndarray:
        w = self._work(self.n)
        bad, _ = self._K.kinematics_into(self.T, np.asarray(qe, float), w)
        qa = w.qa.copy()
        if bad >= 0:
            qa[bad:] = np.nan
        return qa

    def unreachable(self, qe) -> int:
        w = self._work(self.n)
        return int(self._K.kinematics_into(self.T, np.asarray(qe, float), w)[0])

    def jacobian(self, rows, qe):
        w = self._work(self.n)
        bad, _ = self._K.kinematics_into(self.T, np.asarray(qe, float), w)
        if bad >= 0:
            return None
        return w.S[np.asarray(rows, dtype=np.int64)].copy()

    def terms(self, qe, dqe):
        from ..mechanism.kernels.platform import task_terms_into

        qe = np.ascontiguousarray(qe, float)
        dqe = np.ascontiguousarray(dqe, float)
        w = self._work(self.n)
        bad, _ = self._K.kinematics_into(self.T, qe, w)
        if bad >= 0 or not np.all(np.isfinite(w.S)):
            return None
        task_terms_into(self.T, self.pl, qe, dqe, w)
        return w.Me.copy(), w.Ce.copy(), w.S.copy(), w.g.copy()

    def friction(self, dqa, smoothing):
        from ..mechanism.kernels.platform import friction_into

        out = np.empty(self.n)
        friction_into(self.T, np.ascontiguousarray(dqa, float), float(smoothing), out)
        return out

    cond_name = "scale-aware cond"

    @property
    def fit_scale(self) -> np.ndarray:
        return self._scale

    def force_norm(self, v) -> float:
        return float(np.linalg.norm(np.asarray(v, float) * self._scale))

    def distance(self, d) -> float:
        """``|(dx, dy, L dphi)|`` [m]: the rotation as the arc at the distance L."""
        d = np.asarray(d, float)
        return float(np.linalg.norm([d[0], d[1], self.L * d[2]]))

    def condition(self, SH) -> float:
        from ..mechanism.kernels.platform import scaled_singular_values

        sv = scaled_singular_values(np.asarray(SH, float), self.L)
        return float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")


def view(model):
    """The detectors' view of ``model`` (a point or platform mechanism)."""
    platform = getattr(model, "task", "point") == "platform"
    return PlatformView(model) if platform else PointView(model)
