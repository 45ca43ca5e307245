"""The :class:`Mechanism`: one manipulator's parameters with its kinematics and dynamics.

A thin, validated front over the pure kernels in :mod:`rapm.kinematics` and
:mod:`rapm.dynamics`; those take the packed parameter array ``m.P`` and can be
called directly (and batched, or compiled into larger kernels) by advanced users.

Vocabulary and units: ``qe, dqe, ddqe`` task position [m], velocity [m/s] and
acceleration [m/s^2] of the common joint O; ``qa, dqa`` active-joint angles [rad] and
rates [rad/s] (absolute, counter-clockwise from +x); ``phi`` the passive links'
absolute angles [rad]; ``tau`` actuator torques [N m]; ``S`` the active-joint
Jacobian with ``dqa = S dqe``; ``Me, Ce`` the task-space inertia and Coriolis
matrices of eq. (1): ``Me ddqe + Ce dqe + S^T f_a = S^T tau``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..dynamics import distribution as _dist
from ..dynamics import friction as _fric
from ..dynamics import open_chain as _oc
from ..dynamics import task as _task
from ..errors import ParameterError, SingularityError, WorkspaceError
from ..kinematics import chain as _chain
from ..kinematics import parallel as _par
from ..model.parameters import MechanismParameters
from .base import (
    DEFAULT_MIN_TRANSMISSION,
    BaseMechanism,
    ForwardKinematicsSolution,
    _chain_index,
    _max_condition,
    _smoothing,
    _transmission_floor,
    _vec,
)

__all__ = ["DEFAULT_MIN_TRANSMISSION", "ForwardKinematicsSolution", "Mechanism"]


@dataclass(frozen=True)
class Mechanism(BaseMechanism):
    """A planar parallel manipulator of ``n`` RR chains meeting at O (2 task DOF): the
    point machine (``task = "point"``, ``qe = [x, y]``)."""

    params: MechanismParameters

    #: The task: the common joint O, ``qe = [x, y]`` [m].
    task = "point"
    #: Task dimension m (``qe`` has m entries).
    task_dim = 2

    # ------------------------------------------------------------------ basics
    @property
    def P(self) -> np.ndarray:
        """Packed parameters (n, NCOL), read-only; see :mod:`rapm.model.layout`."""
        return self.params.packed

    @property
    def me(self) -> float:
        """End-effector mass at O [kg]."""
        return self.params.end_effector_mass

    # -------------------------------------------------------------- kinematics
    def _ik(self, qe) -> tuple[np.ndarray, np.ndarray]:
        qe = _vec("qe", qe, 2)
        qa, phi, bad = _chain.inverse_kinematics(self.P, qe)
        if bad >= 0:
            c = self.params.chains[bad]
            d = float(np.hypot(qe[0] - c.base[0], qe[1] - c.base[1]))
            lo = abs(c.active_length - c.passive_length)
            hi = c.active_length + c.passive_length
            raise WorkspaceError(
                f"chain {bad + 1} cannot reach qe = ({qe[0]:.6g}, {qe[1]:.6g}) m: its distance "
                f"{d:.6g} m from the base is outside the chain's reach [{lo:.6g}, {hi:.6g}] m",
                chain=bad,
            )
        return qa, phi

    def _check_singular(self, qe, qa, phi, min_transmission: float) -> None:
        t = _chain.transmission(self.P, qa, phi)
        i = int(np.argmin(t))
        if t[i] < min_transmission:
            raise SingularityError(
                f"chain {i + 1} is singular at qe = ({qe[0]:.6g}, {qe[1]:.6g}) m: its links are "
                f"aligned (|sin(phi - qa)| = {t[i]:.3g} < {min_transmission:.3g})",
                chain=i,
            )

    def inverse_kinematics(self, qe) -> np.ndarray:
        """Active-joint angles ``qa`` (n,) [rad] of the task point ``qe`` (2,) [m].

        Raises :class:`WorkspaceError` naming the chain that cannot reach ``qe``.
        """
        return self._ik(qe)[0]

    def passive_angles(self, qe) -> np.ndarray:
        """Absolute passive-link angles ``phi`` (n,) [rad] at ``qe`` (2,) [m]."""
        return self._ik(qe)[1]

    def forward_kinematics_lsq(
        self, qa, guess=None, tol: float = 1e-14, max_iter: int = 50
    ) -> ForwardKinematicsSolution:
        """Task position from all ``n`` encoders, least squares in joint space.

        Minimises ``|qa - IK(qe)|^2``; ``guess`` (2,) [m], e.g. the previous sample's
        estimate, speeds it up and selects the branch. Without one, the start is the
        circle intersection of chains 1 and 2 that the encoders and working modes
        explain, the one in ``home``'s assembly mode when both do (``n = 2``: the
        five-bar's two assembly modes), so the machine's own branch is found. Raises
        :class:`WorkspaceError` if the encoder readings cannot be explained by any
        assembled configuration.
        """
        qa = _vec("qa", qa, self.n)
        g = self.home if guess is None else _vec("guess", guess, 2)
        qe, r, it, status = _par.forward_kinematics(self.P, qa, g, guess is not None, tol, max_iter)
        if status == 1:
            raise WorkspaceError(
                f"forward kinematics failed: the active angles qa = {np.round(qa, 6).tolist()} "
                "rad do not assemble (an iterate left a chain's reach)"
            )
        if status == 2:
            raise SingularityError(
                f"forward kinematics did not converge in {max_iter} iterations for qa = "
                f"{np.round(qa, 6).tolist()} rad (near a singularity?)"
            )
        return ForwardKinematicsSolution(qe, r, int(it))

    def jacobian(self, qe, min_transmission: float = DEFAULT_MIN_TRANSMISSION) -> np.ndarray:
        """Active-joint Jacobian ``S`` (n, 2) [rad/m] at ``qe``: ``dqa = S dqe``.

        Raises :class:`SingularityError` naming a chain whose links are aligned.
        """
        min_transmission = _transmission_floor(min_transmission)
        qe = _vec("qe", qe, 2)
        qa, phi = self._ik(qe)
        self._check_singular(qe, qa, phi, min_transmission)
        return _par.jacobian_from_angles(self.P, qa, phi)[0]

    def jacobian_rate(self, qe, dqe) -> np.ndarray:
        """``S'(qe, dqe) dqe`` (n,) [rad/s^2], so that ``ddqa = S ddqe + S' dqe``."""
        qe = _vec("qe", qe, 2)
        qa, phi = self._ik(qe)
        self._check_singular(qe, qa, phi, DEFAULT_MIN_TRANSMISSION)
        return _par.jacobian_rate_from_angles(self.P, qa, phi, _vec("dqe", dqe, 2))

    def transmission(self, qe) -> np.ndarray:
        """Per chain ``|sin(phi_i - qa_i)|`` (n,): 1 best, 0 at the chain's singularity."""
        qa, phi = self._ik(qe)
        return _chain.transmission(self.P, qa, phi)

    def reach_margin(self, qe) -> np.ndarray:
        """Per chain, the distance [m] of ``qe`` to the boundary of the chain's reach."""
        return _chain.reach_margin(self.P, _vec("qe", qe, 2))

    def condition_number(self, qe) -> float:
        """``cond(S)`` at ``qe``: large near a parallel (direct-kinematic) singularity."""
        sv = _par.singular_values(self.jacobian(qe))
        return float(sv[0] / sv[1]) if sv[1] > 0 else float("inf")

    def in_workspace(
        self, qe, min_transmission: float = 0.05, max_condition: float = 100.0
    ) -> bool:
        """Whether every chain reaches ``qe`` with ``|sin(phi - qa)| >= min_transmission``
        and ``cond(S) <= max_condition``."""
        min_transmission = _transmission_floor(min_transmission)
        max_condition = _max_condition(max_condition)
        qe = _vec("qe", qe, 2)
        qa, phi, bad = _chain.inverse_kinematics(self.P, qe)
        if bad >= 0:
            return False
        if np.min(_chain.transmission(self.P, qa, phi)) < min_transmission:
            return False
        sv = _par.singular_values(_par.jacobian_from_angles(self.P, qa, phi)[0])
        return bool(sv[1] > 0 and sv[0] / sv[1] <= max_condition)

    # ---------------------------------------------------------------- dynamics
    def _model(self, qe, dqe):
        qe = _vec("qe", qe, 2)
        dqe = _vec("dqe", dqe, 2)
        out = _task.task_model(self.P, self.me, qe, dqe)
        if out[7] >= 0:
            self._ik(qe)  # raises the WorkspaceError with its message
        self._check_singular(qe, out[4], out[5], DEFAULT_MIN_TRANSMISSION)
        return out

    def task_dynamics(self, qe, dqe) -> tuple[np.ndarray, np.ndarray]:
        """``(Me, Ce)``: task inertia (2, 2) [kg] and Coriolis matrix (2, 2) [kg/s]."""
        Me, Ce, *_ = self._model(qe, dqe)
        return Me, Ce

    def task_dynamics_relative(self, qe, dqe) -> tuple[np.ndarray, np.ndarray]:
        """``(Me, Ce)`` projected from open chains written in relative passive angles
        (an independent derivation of :meth:`task_dynamics`)."""
        self._model(qe, dqe)
        return _task.task_dynamics_relative(self.P, self.me, _vec("qe", qe, 2), _vec("dqe", dqe, 2))

    def open_chain_dynamics(
        self, i: int, theta, dtheta, coordinates: str = "absolute"
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(M_i, C_i)`` (2, 2) of open chain ``i`` (0-based) at ``theta = (qa_i, phi_i)``
        (``coordinates="absolute"``) or ``(qa_i, qb_i = phi_i - qa_i)`` (``"relative"``)."""
        i = _chain_index(i, self.n)
        t = _vec("theta", theta, 2)
        dt = _vec("dtheta", dtheta, 2)
        if coordinates == "absolute":
            return _oc.open_chain_absolute(self.P, i, t[0], t[1], dt[0], dt[1])
        if coordinates == "relative":
            return _oc.open_chain_relative(self.P, i, t[0], t[1], dt[0], dt[1])
        raise ParameterError("coordinates", coordinates, "must be 'absolute' or 'relative'")

    def friction(self, dqa, smoothing: float = 0.0) -> np.ndarray:
        """Active-joint friction ``f_a`` (n,) [N m] at rates ``dqa`` (n,) [rad/s].

        ``smoothing`` [rad/s] > 0 replaces ``sgn(v)`` by ``tanh(v / smoothing)``.
        """
        return _fric.friction(self.P, _vec("dqa", dqa, self.n), _smoothing(smoothing))

    def forward_dynamics(
        self, qe, dqe, tau, friction: bool = True, smoothing: float = 0.0
    ) -> np.ndarray:
        """Task acceleration ``ddqe`` (2,) [m/s^2] under actuator torques ``tau`` (n,) [N m]."""
        self._model(qe, dqe)
        ddqe, _, _ = _task.forward_dynamics(
            self.P,
            self.me,
            _vec("qe", qe, 2),
            _vec("dqe", dqe, 2),
            _vec("tau", tau, self.n),
            bool(friction),
            float(smoothing),
        )
        return ddqe

    def _inverse_terms(self, qe, dqe, ddqe):
        Me, Ce, S, _, _, _, dqa, _, _ = self._model(qe, dqe)
        tau_e = Me @ _vec("ddqe", ddqe, 2) + Ce @ _vec("dqe", dqe, 2)
        return S, tau_e, dqa

    def _distribute(self, S, tau_e, w, preload) -> np.ndarray:
        if w is None:
            tau = _dist.distribute_min_norm(S, tau_e)
        else:
            tau = _dist.distribute_weighted(S, tau_e, w)
        if preload is not None:
            tau = _dist.add_preload(S, tau, preload)
        return tau

    def summary(self) -> str:
        p = self.params
        return (
            f"{p.name}: {p.n} RR chains, {p.n - 2} degree(s) of actuation redundancy; "
            f"home = {tuple(round(v, 4) for v in p.home)} m; source: {p.source or 'n/a'}"
        )
