"""Passivity-based adaptive control in task space (Slotine & Li, "On the adaptive
control of robot manipulators", IJRR 1987), adapting the joints' Coulomb and viscous
friction on line -- the friction the paper identifies off line by least squares.

    e = qe_d - qe,   s = e' + Lambda e,   qe_r' = qe_d' + Lambda e,  qe_r'' = qe_d'' + Lambda e'
    tau_e = Me qe_r'' + Ce qe_r' + K s + S^T Y(dqa) theta_hat,   tau = (S^T)^+ tau_e
    Y(dqa) theta = [F_c,i sgn(dqa_i) + F_v,i dqa_i]_i       (theta = [F_c (n), F_v (n)])
    d/dt theta_hat = Gamma Y^T S s      (then projected onto theta_hat >= 0)

With ``V = 1/2 s^T Me s + 1/2 theta_err^T Gamma^-1 theta_err`` and the skew symmetry of
``Me' - 2 Ce``, ``V' = -s^T K s`` on the exact model: ``s -> 0`` and the estimates stay
bounded. The adaptation starts from ``theta0_scale`` times the model's friction.

A user's law in one file with a compiled kernel: rapm's closed loop then runs compiled
end to end with this kernel inlined. The kernel is written in numba's subset on rapm's
kernels (:func:`rapm.dynamics.task.task_terms`, ``distribute_min_norm``).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np
from numba import njit

from rapm.control import Gain, Law, ObserverParams, Signal
from rapm.control.params import gain_array
from rapm.mechanism.kernels.actuators import distribute_min_norm
from rapm.mechanism.kernels.point import task_terms, wrap_angle
from rapm.model.layout import FC, FV


@dataclasses.dataclass(frozen=True, kw_only=True)
class AdaptiveFrictionParams(ObserverParams):
    """Gains (SI units) and adaptation rates."""

    Lambda: Gain = 60.0  # [1/s]
    K: Gain = 200.0  # [N s/m]
    gamma_coulomb: float = 20.0  # adaptation rate of F_c [N m / (rad/s * rad) ...]
    gamma_viscous: float = 5.0  # adaptation rate of F_v
    theta0_scale: float = 1.0  # initial estimate = scale x the model's friction


class Gains(NamedTuple):
    L: np.ndarray  # (m, m)
    K: np.ndarray  # (m, m)
    gc: float
    gv: float
    dt: float


class State(NamedTuple):
    fc: np.ndarray  # (n,) Coulomb estimates [N m]
    fv: np.ndarray  # (n,) viscous estimates [N m s/rad]


@njit(cache=True)
def adaptive_step(model, g, state, est, ref, tau, sig):
    """One step; signals: ``s`` (m), ``Fc_hat`` (n), ``Fv_hat`` (n), ``e_a`` (n)."""
    Me, Ce, S, _, _, _, _ = task_terms(model.P, model.me, est.qe, est.dqe)
    n = S.shape[0]
    m = 2
    e = ref.qe - est.qe
    de = ref.dqe - est.dqe
    s = de + g.L @ e
    vr = ref.dqe + g.L @ e
    ar = ref.ddqe + g.L @ de
    tau_e = Me @ ar + Ce @ vr + g.K @ s
    Ss = S @ s  # (n,) the sliding variable seen by each joint
    for i in range(n):
        v = est.dqa[i]
        sg = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
        f = state.fc[i] * sg + state.fv[i] * v
        for j in range(m):
            tau_e[j] += S[i, j] * f
        # d/dt theta_hat = Gamma Y^T S s, explicit Euler over one sample, projected >= 0
        state.fc[i] = max(0.0, state.fc[i] + g.dt * g.gc * sg * Ss[i])
        state.fv[i] = max(0.0, state.fv[i] + g.dt * g.gv * v * Ss[i])
    u = distribute_min_norm(S, tau_e)
    for i in range(n):
        tau[i] = u[i]
        sig[m + i] = state.fc[i]
        sig[m + n + i] = state.fv[i]
        # the joint error, wrapped: on the paper's circle qa_2 crosses +-pi, where the
        # plain difference jumps by 2 pi
        sig[m + 2 * n + i] = wrap_angle(ref.qa[i] - est.qa[i])
    for j in range(m):
        sig[j] = s[j]


class AdaptiveFriction(Law):
    """Slotine-Li adaptive task-space control with on-line friction adaptation."""

    name = "adaptive_friction"
    label = "adaptive (Slotine-Li)"
    color = "#17becf"
    Params = AdaptiveFrictionParams
    fair_gains = ("K",)
    kernel = adaptive_step
    signals_spec = (
        Signal("s", "m", "m/s", "the sliding variable s = e' + Lambda e"),
        Signal("Fc_hat", "n", "N m", "Coulomb friction estimates"),
        Signal("Fv_hat", "n", "N m s/rad", "viscous friction estimates"),
        Signal("e_a", "n", "rad", "joint error qa_d - qa_hat, wrapped to (-pi, pi]"),
    )

    def kernel_params(self):
        p = self.params
        return Gains(
            gain_array(p.Lambda),
            gain_array(p.K),
            p.gamma_coulomb,
            p.gamma_viscous,
            self.sample_time,
        )

    def initial_state(self):
        P = self.model.P
        a = self.params.theta0_scale
        return State(a * P[:, FC].copy(), a * P[:, FV].copy())
