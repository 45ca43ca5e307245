"""The :class:`PlatformMechanism`: n RRR, PRR or RPR chains carrying a rigid platform.

Task ``qe = [px, py, phi]`` (m, m, rad): the platform frame's origin and its angle,
counter-clockwise from +x; ``dqe = [px', py', phi']``. The actuated coordinates ``qa``
are angles [rad] for RRR chains and lengths [m] for PRR (slider position) and RPR (leg
length) chains; ``tau`` is in N m or N accordingly. The model
(:mod:`rapm.kinematics.platform`, :mod:`rapm.dynamics.platform`, docs/model.md):

    Me ddqe + Ce dqe + g(qe) + S^T f_a = S^T tau,   dqa = S dqe,  S (n, 3).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..dynamics import friction as _fric
from ..dynamics import platform as _dyn
from ..dynamics import platform_kernels as _dynk
from ..errors import MechanismFileError, ParameterError, SingularityError, WorkspaceError
from ..kinematics import platform as _kin
from ..kinematics import platform_kernels as _kink
from ..model.platform import PlatformMechanismParameters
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

#: A pose whose scale-aware condition number exceeds this is reported as singular
#: (a parallel singularity: the platform moves with the actuators locked).
SINGULAR_CONDITION = 1e8

_UNITS = {"RRR": ("rad", "N m"), "PRR": ("m", "N"), "RPR": ("m", "N")}


class _Checked(NamedTuple):
    """What the singularity checks read of the kinematics: ``S`` and the transmissions."""

    S: np.ndarray
    transmission: np.ndarray


def _pose_text(qe) -> str:
    return f"qe = ({qe[0]:.6g} m, {qe[1]:.6g} m, {qe[2]:.6g} rad)"


@dataclass(frozen=True)
class PlatformMechanism(BaseMechanism):
    """A planar machine of ``n >= 3`` chains carrying a moving platform (3 task DOF)."""

    params: PlatformMechanismParameters

    task = "platform"
    task_dim = 3

    def __post_init__(self) -> None:
        if not isinstance(self.params, PlatformMechanismParameters):
            raise ParameterError(
                "params", type(self.params).__name__, "must be a PlatformMechanismParameters"
            )
        object.__setattr__(self, "_friction_P", _dyn.friction_table(self.params))
        object.__setattr__(self, "_T", _kink.platform_table(self.params))
        object.__setattr__(self, "_pl", _kink.platform_vector(self.params))

    @property
    def T(self) -> np.ndarray:
        """The packed chain table (n, PCOL) of the compiled platform kernels
        (:mod:`rapm.kinematics.platform_kernels`), read-only."""
        return self._T

    @property
    def pl(self) -> np.ndarray:
        """The packed platform vector (6,) of the compiled kernels, read-only."""
        return self._pl

    def kernel_work(self) -> _kink.PlatformWork:
        """Fresh scratch for the compiled kernels of this machine."""
        return _kink.platform_work(self.n)

    # ------------------------------------------------------------------ basics
    @property
    def angular(self) -> np.ndarray:
        return np.array([False, False, True])

    @property
    def kinds(self) -> tuple[str, ...]:
        return self.params.kinds

    @property
    def P(self):
        """Not available: the packed array ``P`` belongs to the point machine's kernels."""
        raise ParameterError(
            "mechanism",
            self.name,
            'is a platform machine (task = "platform"); this part of rapm takes point '
            'machines only (task = "point") so far',
        )

    @property
    def me(self):
        """Not available (a point machine's end-effector mass): see :attr:`P`."""
        return self.P

    def characteristic_length(self) -> float:
        """RMS distance [m] of the attachments from their centroid (platform frame)."""
        return self.params.characteristic_length()

    # -------------------------------------------------------------- kinematics
    def _kinematics(self, qe) -> _kin.PlatformKinematics:
        qe = _vec("qe", qe, 3)
        try:
            return _kin.kinematics(self.params, qe)
        except _kin.PlatformReachError as exc:
            i = exc.chain
            c = self.params.chains[i]
            C = _kin.attachment_points(self.params, qe)[i]
            where = f"chain {i + 1} ({c.kind}) cannot reach {_pose_text(qe)}"
            if exc.reason == "stroke":
                what = "slider position" if c.kind == "PRR" else "leg length"
                raise WorkspaceError(
                    f"{where}: its {what} would be {exc.value:.6g} m, outside its stroke "
                    f"[{c.stroke[0]:.6g}, {c.stroke[1]:.6g}] m",
                    chain=i,
                ) from None
            raise WorkspaceError(
                f"{where}: its attachment at ({C[0]:.6g}, {C[1]:.6g}) m is outside the "
                "chain's reach",
                chain=i,
            ) from None

    def _fast_kinematics(self, qe) -> _kink.PlatformWork:
        """The compiled kinematics at ``qe`` (``S``, ``tr``, ``qa`` ... of a fresh
        :class:`~rapm.kinematics.platform_kernels.PlatformWork`), or the NumPy model's
        :class:`WorkspaceError` naming the chain that does not reach ``qe``."""
        qe = _vec("qe", qe, 3)
        w = self.kernel_work()
        bad, _ = _kink.kinematics_into(self._T, qe, w)
        if bad >= 0:
            self._kinematics(qe)  # raises naming the chain
        return w

    def _check_singular(self, qe, kin, min_transmission: float) -> None:
        """A chain's own singularity (as the point machine checks in every call)."""
        i = int(np.argmin(kin.transmission))
        if kin.transmission[i] < min_transmission:
            raise SingularityError(
                f"chain {i + 1} ({self.params.chains[i].kind}) is singular at "
                f"{_pose_text(qe)}: transmission {kin.transmission[i]:.3g} < "
                f"{min_transmission:.3g}",
                chain=i,
            )

    def _check_parallel(self, qe, kin) -> None:
        """A parallel singularity (S of rank < 3): ``Me`` stays regular there, so the
        dynamics need no such check; ``jacobian`` and ``distribute`` refuse it."""
        sv = _kin.scaled_singular_values(kin.S, self.characteristic_length())
        if not sv[-1] > sv[0] / SINGULAR_CONDITION:
            raise SingularityError(
                f"the platform is at a parallel singularity at {_pose_text(qe)}: S has "
                "rank < 3 (it can move with every actuator locked)"
            )

    def inverse_kinematics(self, qe) -> np.ndarray:
        """Actuated coordinates ``qa`` (n,) [rad or m] of the pose ``qe`` (3,).

        Raises :class:`WorkspaceError` naming the chain that cannot reach ``qe`` (out
        of reach, or a slider or leg beyond its stroke)."""
        qe = _vec("qe", qe, 3)
        w = self.kernel_work()
        bad, _ = _kink.kinematics_into(self._T, qe, w)
        if bad >= 0:
            self._kinematics(qe)  # raises naming the chain
        return w.qa.copy()

    def chain_coordinates(self, qe) -> np.ndarray:
        """The open chains' coordinates ``theta`` (n, 2) at ``qe`` (the actuated one
        first; see :mod:`rapm.kinematics.platform`)."""
        return self._kinematics(qe).theta

    def attachment_points(self, qe) -> np.ndarray:
        """The attachments ``C_i = p + R(phi) c_i`` (n, 2) [m] in the world."""
        return _kin.attachment_points(self.params, _vec("qe", qe, 3))

    def forward_kinematics_lsq(
        self, qa, guess=None, tol: float = 1e-14, max_iter: int = 50
    ) -> ForwardKinematicsSolution:
        """Pose from all ``n`` encoders, least squares in the actuated coordinates.

        Minimises ``|qa - IK(qe)|^2`` by Gauss-Newton from ``guess`` (3,) (default
        ``home``), on every chain's branch; ``phi`` stays continuous from the guess (not
        wrapped). Raises :class:`WorkspaceError` if no assembled pose explains ``qa``.
        """
        qa = _vec("qa", qa, self.n)
        g = self.home if guess is None else _vec("guess", guess, 3)
        w = self.kernel_work()
        qe = np.empty(3)
        it, status = _kink.forward_kinematics_into(self._T, qa, g, float(tol), int(max_iter), w, qe)
        r = w.r.copy()
        if status == 1:
            raise WorkspaceError(
                f"forward kinematics failed: the actuated coordinates qa = "
                f"{np.round(qa, 6).tolist()} do not assemble from the guess "
                f"{np.round(g, 6).tolist()} (an iterate left a chain's reach or stroke)"
            )
        if status == 2:
            raise SingularityError(
                f"forward kinematics did not converge in {max_iter} iterations for qa = "
                f"{np.round(qa, 6).tolist()} (near a singularity?)"
            )
        return ForwardKinematicsSolution(qe, r, int(it))

    def jacobian(self, qe, min_transmission: float = DEFAULT_MIN_TRANSMISSION) -> np.ndarray:
        """``S`` (n, 3) at ``qe``: ``dqa = S dqe`` (rows in rad or m per [m, m, rad])."""
        min_transmission = _transmission_floor(min_transmission)
        w = self._fast_kinematics(qe)
        kin = _Checked(w.S.copy(), w.tr.copy())
        self._check_singular(qe, kin, min_transmission)
        self._check_parallel(qe, kin)
        return kin.S

    def jacobian_rate(self, qe, dqe) -> np.ndarray:
        """``S'(qe, dqe) dqe`` (n,), so that ``ddqa = S ddqe + S' dqe``."""
        kin = self._kinematics(qe)
        self._check_singular(qe, kin, DEFAULT_MIN_TRANSMISSION)
        return _kin.jacobian_rate(self.params, kin, _vec("dqe", dqe, 3))

    def transmission(self, qe) -> np.ndarray:
        """Per chain transmission in [0, 1]
        (:func:`rapm.kinematics.platform.chain_transmission`)."""
        return self._fast_kinematics(qe).tr.copy()

    def condition_number(self, qe) -> float:
        """Raw ``cond(S)`` (mixes 1/m with rad/rad: about 10 for a lab-size platform)."""
        sv = np.linalg.svd(self.jacobian(qe), compute_uv=False)
        return float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")

    def scaled_condition_number(self, qe) -> float:
        """``cond(S diag(1, 1, 1/L))``, L = :meth:`characteristic_length`: the
        conditioning with the rotation measured as the speed ``L phi'`` of a point at
        distance L (docs/model.md, "Conditioning")."""
        sv = _kin.scaled_singular_values(self.jacobian(qe), self.characteristic_length())
        return float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")

    def in_workspace(self, qe, min_transmission: float = 0.05, max_condition: float = 100.0):
        """Whether every chain reaches ``qe`` (within its stroke) with transmission >=
        ``min_transmission`` and the scale-aware condition number <= ``max_condition``."""
        min_transmission = _transmission_floor(min_transmission)
        max_condition = _max_condition(max_condition)
        qe = _vec("qe", qe, 3)
        w = self.kernel_work()
        bad, _ = _kink.kinematics_into(self._T, qe, w)
        if bad >= 0:
            return False
        if np.min(w.tr) < min_transmission:
            return False
        sv = _kin.scaled_singular_values(w.S, self.characteristic_length())
        return bool(sv[-1] > 0 and sv[0] / sv[-1] <= max_condition)

    # ---------------------------------------------------------------- dynamics
    def _terms(self, qe, dqe):
        qe = _vec("qe", qe, 3)
        dqe = _vec("dqe", dqe, 3)
        kin = self._kinematics(qe)
        self._check_singular(qe, kin, DEFAULT_MIN_TRANSMISSION)
        Me, Ce, g = _dyn.task_terms(self.params, qe, kin, dqe)
        return kin, Me, Ce, g

    def task_dynamics(self, qe, dqe) -> tuple[np.ndarray, np.ndarray]:
        """``(Me, Ce)`` (3, 3): task inertia [kg, kg m, kg m^2 blocks] and Coriolis matrix."""
        _, Me, Ce, _ = self._terms(qe, dqe)
        return Me, Ce

    def task_gravity(self, qe) -> np.ndarray:
        """``g(qe)`` (3,) [N, N, N m]: the generalised gravity force (zero when the
        file has no ``gravity``)."""
        return self._terms(qe, np.zeros(3))[3]

    def open_chain_dynamics(self, i: int, theta, dtheta) -> tuple[np.ndarray, np.ndarray]:
        """``(M_i, C_i)`` (2, 2) of open chain ``i`` (0-based) at ``theta`` (2,)."""
        i = _chain_index(i, self.n)
        M, dM = _dyn.chain_inertia(self.params.chains[i], _vec("theta", theta, 2))
        return M, _dyn.christoffel(dM, _vec("dtheta", dtheta, 2))

    def friction(self, dqa, smoothing: float = 0.0) -> np.ndarray:
        """Actuator friction ``f_a`` (n,) [N m or N] at the rates ``dqa`` (n,) [rad/s or
        m/s]; ``smoothing`` > 0 replaces ``sgn(v)`` by ``tanh(v / smoothing)``."""
        return _fric.friction(self._friction_P, _vec("dqa", dqa, self.n), _smoothing(smoothing))

    def forward_dynamics(
        self, qe, dqe, tau, friction: bool = True, smoothing: float = 0.0
    ) -> np.ndarray:
        """``ddqe`` (3,) [m/s^2, m/s^2, rad/s^2] under the actuator efforts ``tau`` (n,)
        (the compiled kernel :func:`rapm.dynamics.platform_kernels.forward_dynamics_into`;
        the NumPy model of :mod:`rapm.dynamics.platform` names what is wrong when it
        fails)."""
        qe_v = _vec("qe", qe, 3)
        dqe_v = _vec("dqe", dqe, 3)
        f = _vec("tau", tau, self.n)
        if friction:
            self.friction(np.zeros(self.n), smoothing)  # validates smoothing
        w = self.kernel_work()
        out = np.empty(3)
        bad, st = _dynk.forward_dynamics_into(
            self._T, self._pl, qe_v, dqe_v, f, bool(friction), float(smoothing), w, out
        )
        if bad >= 0 or st != 0 or np.min(w.tr) < DEFAULT_MIN_TRANSMISSION:
            kin, Me, Ce, g = self._terms(qe_v, dqe_v)  # raises naming the chain
            if friction:
                f = f - self.friction(kin.S @ dqe_v, smoothing)
            return np.linalg.solve(Me, kin.S.T @ f - Ce @ dqe_v - g)
        return out

    def _inverse_terms(self, qe, dqe, ddqe):
        kin, Me, Ce, g = self._terms(qe, dqe)
        dqe = _vec("dqe", dqe, 3)
        tau_e = Me @ _vec("ddqe", ddqe, 3) + Ce @ dqe + g
        return kin.S, tau_e, kin.S @ dqe

    def _distribute(self, S, tau_e, w, preload) -> np.ndarray:
        if w is None:
            tau = S @ np.linalg.solve(S.T @ S, tau_e)
        else:
            Sw = S / w[:, None]
            tau = Sw @ np.linalg.solve(S.T @ Sw, tau_e)
        if preload is not None:
            tau = tau + preload - S @ np.linalg.solve(S.T @ S, S.T @ preload)
        return tau

    def potential_energy(self, qe) -> float:
        """Gravitational potential energy [J] (0 without ``gravity``)."""
        qe = _vec("qe", qe, 3)
        return _dyn.potential_energy(self.params, qe, self._kinematics(qe))

    def summary(self) -> str:
        p = self.params
        kinds = "/".join(sorted(set(p.kinds)))
        units = ", ".join(
            sorted({f"{k}: qa [{_UNITS[k][0]}], tau [{_UNITS[k][1]}]" for k in p.kinds})
        )
        return (
            f"{p.name}: platform on {p.n} {kinds} chains, {p.n - 3} degree(s) of actuation "
            f"redundancy; home = {tuple(round(v, 4) for v in p.home)} (m, m, rad); "
            f"{units}; L = {self.characteristic_length():.4g} m; "
            f"gravity = {list(p.gravity)} m/s^2; source: {p.source or 'n/a'}"
        )


def load_platform(params: PlatformMechanismParameters, where: str) -> PlatformMechanism:
    """A :class:`PlatformMechanism` of ``params``, refused (:class:`MechanismFileError`
    naming ``[mechanism].home``) unless it assembles at ``home`` away from singularities."""
    m = PlatformMechanism(params)
    home = list(params.home)
    try:
        kin = m._kinematics(m.home)
    except WorkspaceError as exc:
        raise MechanismFileError(
            where,
            f"[mechanism].home = {home}: {exc}; the machine cannot be assembled there "
            "(set home to a pose every chain reaches)",
        ) from None
    i = int(np.argmin(kin.transmission))
    if kin.transmission[i] < 1e-3:
        raise MechanismFileError(
            where,
            f"[mechanism].home = {home}: chain {i + 1} is singular there (transmission "
            f"{kin.transmission[i]:.3g}); choose another home",
        )
    sv = _kin.scaled_singular_values(kin.S, m.characteristic_length())
    if not sv[-1] > sv[0] / SINGULAR_CONDITION:
        raise MechanismFileError(
            where,
            f"[mechanism].home = {home}: the platform is at a parallel singularity there "
            "(S has rank < 3: phi or the position is uncontrollable); move home or the "
            "attachments",
        )
    return m
