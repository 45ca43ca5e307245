"""The mechanism interface: what every machine class (point, platform) provides.

A consumer (controller, plant, study, command) talks to a machine through this
interface only; the task dimension ``m = task_dim`` comes from the machine (2 for the
point machine, ``qe = [x, y]``; 3 for a platform, ``qe = [px, py, phi]``), the chain
count ``n`` from its file. The kernels behind each class are its own business: the
point machine keeps its compiled kernels on the packed array ``m.P``
(:mod:`rapm.mechanism.point`), a platform its own on the table ``m.T``
(:mod:`rapm.mechanism.platform`); a compiled consumer reaches them through the kernel
contract :mod:`rapm.mechanism.kernels` (``m.kernels`` is its class's set), never
through :mod:`rapm.kinematics` or :mod:`rapm.dynamics`.

Vocabulary and units (SI, radians): ``qe, dqe, ddqe`` task position, velocity and
acceleration (m, and rad for a platform's angle ``phi``); ``qa, dqa`` the actuated
coordinates (rad for a revolute actuator, m for a prismatic one) and their rates;
``tau`` actuator efforts (N m, or N); ``S`` (n, m) with ``dqa = S dqe``; ``Me, Ce``
(m, m) with

    Me ddqe + Ce dqe + g(qe) + S^T f_a = S^T tau

(``g`` is zero on a horizontal machine, and always for the point machine).
"""

from __future__ import annotations

import abc
from typing import NamedTuple

import numpy as np

from ..errors import ParameterError, RapmError, TrajectoryError
from .kernels import kernel_set

#: A chain whose transmission (``|sin(phi - qa)|`` for an RR/RRR chain) falls below this
#: is reported as singular.
DEFAULT_MIN_TRANSMISSION = 1e-6


class ForwardKinematicsSolution(NamedTuple):
    """Result of :meth:`BaseMechanism.forward_kinematics_lsq`.

    ``qe`` (m,) the task position (m, and rad for a platform's angle); ``inconsistency``
    (n,) = ``qa - IK(qe)`` in the actuated coordinates' units, the encoder readings the
    best-fitting pose cannot explain (zero for consistent encoders, and always zero
    for n = m); ``iterations`` of Gauss-Newton.
    """

    qe: np.ndarray
    inconsistency: np.ndarray
    iterations: int


def _vec(name: str, value, size: int) -> np.ndarray:
    """``value`` as a float array of shape ``(size,)``, or a :class:`ParameterError` for
    strings, mappings, ragged or nested sequences, complex, boolean or non-finite
    entries."""
    return _array(name, value, (size,))


def _array(name: str, value, shape: tuple) -> np.ndarray:
    want = f"must be {len(shape)}-D real numbers of shape {shape}"
    if isinstance(value, (str, bytes, dict, set)) or value is None:
        raise ParameterError(name, value, want)
    try:
        a = np.asarray(value)
    except (ValueError, TypeError):
        raise ParameterError(name, value, want + " (a ragged sequence?)") from None
    if a.dtype.kind in "c":
        raise ParameterError(name, value, want + ", not complex")
    if a.dtype.kind not in "iuf":
        raise ParameterError(name, value, want + f", not {a.dtype.kind!r}-type values")
    if a.shape != shape:
        raise ParameterError(name, value, f"{want}, got shape {a.shape}")
    a = a.astype(float)
    if not np.all(np.isfinite(a)):
        raise ParameterError(name, value, "must be finite")
    return a


def _transmission_floor(value) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float, np.integer, np.floating))
        or not (0.0 <= float(value) <= 1.0)
    ):
        raise ParameterError(
            "min_transmission", value, "must be a number in [0, 1] (a floor on |sin(phi - qa)|)"
        )
    return float(value)


def _max_condition(value) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float, np.integer, np.floating))
        or not value >= 1
    ):
        raise ParameterError("max_condition", value, "must be a number >= 1")
    return float(value)


def _smoothing(value) -> float:
    """The friction's ``smoothing`` [rad/s or m/s]: a finite number >= 0, else a
    :class:`ParameterError` naming it."""
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float, np.integer, np.floating))
        or not np.isfinite(value)
        or value < 0
    ):
        raise ParameterError("smoothing", value, "must be a finite number >= 0")
    return float(value)


def _chain_index(i, n: int) -> int:
    """A 0-based chain index in ``0..n-1``, else a :class:`ParameterError` naming ``i``."""
    if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < n:
        raise ParameterError("i", i, f"chain index must be in 0..{n - 1}")
    return int(i)


class BaseMechanism(abc.ABC):
    """The interface of a planar parallel machine (see the module docstring).

    Implementations are immutable (frozen dataclasses over validated parameters).
    ``task`` names the class (``"point"`` or ``"platform"``), ``task_dim`` is m,
    ``angular`` (m,) marks the task coordinates that are angles (wrapped by
    :meth:`task_difference`).
    """

    #: ``"point"`` or ``"platform"``.
    task: str
    #: Task dimension m.
    task_dim: int

    # ------------------------------------------------------------------ basics
    #: The validated parameters (a frozen dataclass with ``n``, ``name`` and ``home``).
    params: object

    @property
    def n(self) -> int:
        """Number of chains = number of actuators."""
        return self.params.n

    @property
    def name(self) -> str:
        """The machine's name (its file's ``[mechanism].name``)."""
        return self.params.name

    @property
    def home(self) -> np.ndarray:
        """An assembled configuration (m,) of the file (m, and rad for a platform's
        angle), a fresh copy."""
        return np.array(self.params.home)

    def with_params(self, params):
        """The same machine class on other parameters (e.g. estimated ones)."""
        return type(self)(params)

    @property
    def kernels(self):
        """The kernel set of this machine's class: :mod:`rapm.mechanism.kernels.point`
        (on ``self.P``, ``self.me``) or :mod:`rapm.mechanism.kernels.platform` (on
        ``self.T``, ``self.pl``), the compiled kernels behind these methods and their
        contract (the module docstrings), for code that must choose by class."""
        return kernel_set(self.task)

    @property
    def angular(self) -> np.ndarray:
        """(m,) bool: which task coordinates are angles [rad] (none for a point)."""
        return np.zeros(self.task_dim, dtype=bool)

    @property
    def redundancy(self) -> int:
        """Degrees of actuation redundancy ``n - m`` (the null space of ``S^T``)."""
        return self.n - self.task_dim

    def task_difference(self, a, b) -> np.ndarray:
        """``a - b`` (m,) for two task positions, angular entries wrapped to (-pi, pi]
        (an orientation error of 2 pi - 0.1 rad is -0.1 rad)."""
        d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
        ang = self.angular
        if np.any(ang):
            d = d.copy()
            d[ang] = np.arctan2(np.sin(d[ang]), np.cos(d[ang]))
        return d

    def characteristic_length(self) -> float:
        """The length L [m] that scales a rotation into a distance in
        :meth:`scaled_condition_number` (1 for a point machine: no rotation)."""
        return 1.0

    # -------------------------------------------------------------- kinematics
    @abc.abstractmethod
    def inverse_kinematics(self, qe) -> np.ndarray:
        """Actuated coordinates ``qa`` (n,) of the task position ``qe`` (m,)."""

    @abc.abstractmethod
    def forward_kinematics_lsq(self, qa, guess=None, tol: float = 1e-14, max_iter: int = 50):
        """:class:`ForwardKinematicsSolution` from all ``n`` encoders (least squares)."""

    def forward_kinematics(self, qa, guess=None) -> np.ndarray:
        """Task position ``qe`` (m,) from all actuated coordinates ``qa`` (n,): the
        solution of :meth:`forward_kinematics_lsq`."""
        return self.forward_kinematics_lsq(qa, guess).qe

    @abc.abstractmethod
    def jacobian(self, qe, min_transmission: float = DEFAULT_MIN_TRANSMISSION) -> np.ndarray:
        """``S`` (n, m) at ``qe``: ``dqa = S dqe``."""

    @abc.abstractmethod
    def jacobian_rate(self, qe, dqe) -> np.ndarray:
        """``S'(qe, dqe) dqe`` (n,), so that ``ddqa = S ddqe + S' dqe``."""

    @abc.abstractmethod
    def transmission(self, qe) -> np.ndarray:
        """Per chain transmission quality in [0, 1] (n,): 1 best, 0 at the chain's
        own (serial) singularity."""

    @abc.abstractmethod
    def condition_number(self, qe) -> float:
        """Raw ``cond(S)`` at ``qe``."""

    def scaled_condition_number(self, qe) -> float:
        """``cond(S diag(1, .., 1, 1/L))``: the rotation's column scaled by the
        :meth:`characteristic_length` L, so that every column maps a velocity in m/s
        (``L phi'`` is the speed of a point at distance L from the origin). Equal to
        :meth:`condition_number` for a point machine."""
        return self.condition_number(qe)

    @abc.abstractmethod
    def in_workspace(self, qe, min_transmission: float = 0.05, max_condition: float = 100.0):
        """Whether every chain reaches ``qe`` with transmission >= ``min_transmission``
        and the (scale-aware) condition number <= ``max_condition``."""

    def check_path(self, t, qe, min_transmission: float = 0.2, max_condition: float = 20.0) -> None:
        """Refuse a sampled path: raise :class:`TrajectoryError` at the first instant
        ``t[k]`` [s] whose position ``qe[k]`` (m,) some chain cannot reach (or reaches
        beyond a stroke), or where a chain's transmission is below ``min_transmission``
        or the scale-aware condition number above ``max_condition``; the message names
        the instant, the position and the chain.

        A plain loop over the interface (the point machine's trajectory check keeps
        its compiled kernel, :func:`rapm.trajectories.check_trajectory`)."""
        min_transmission = _transmission_floor(min_transmission)
        max_condition = _max_condition(max_condition)
        t = np.asarray(t, dtype=float).reshape(-1)
        qe = _array("qe", qe, (t.size, self.task_dim))
        for k in range(t.size):
            where = f"at t = {t[k]:.4f} s the desired position {np.round(qe[k], 6).tolist()}"
            try:
                tr = self.transmission(qe[k])
            except RapmError as exc:
                raise TrajectoryError(
                    f"{where} is outside the workspace: {exc}",
                    time=float(t[k]),
                    chain=getattr(exc, "chain", None),
                ) from None
            i = int(np.argmin(tr))
            if tr[i] < min_transmission:
                raise TrajectoryError(
                    f"{where} brings chain {i + 1} near its singularity (transmission "
                    f"{tr[i]:.3g} < {min_transmission:g})",
                    time=float(t[k]),
                    chain=i,
                )
            try:
                c = self.scaled_condition_number(qe[k])
            except RapmError:
                c = float("inf")
            if not c <= max_condition:
                raise TrajectoryError(
                    f"{where} is near a parallel singularity (scale-aware cond(S) = {c:.4g} > "
                    f"{max_condition:g})",
                    time=float(t[k]),
                )

    def active_velocity(self, qe, dqe) -> np.ndarray:
        """``dqa = S dqe`` (n,)."""
        return self.jacobian(qe) @ _vec("dqe", dqe, self.task_dim)

    def active_acceleration(self, qe, dqe, ddqe) -> np.ndarray:
        """``ddqa = S ddqe + S' dqe`` (n,)."""
        return self.jacobian(qe) @ _vec("ddqe", ddqe, self.task_dim) + self.jacobian_rate(qe, dqe)

    # ---------------------------------------------------------------- dynamics
    @abc.abstractmethod
    def task_dynamics(self, qe, dqe) -> tuple[np.ndarray, np.ndarray]:
        """``(Me, Ce)`` (m, m) at ``(qe, dqe)``."""

    def task_gravity(self, qe) -> np.ndarray:
        """``g(qe)`` (m,): the generalised gravity force (zero on a horizontal machine)."""
        return np.zeros(self.task_dim)

    @abc.abstractmethod
    def friction(self, dqa, smoothing: float = 0.0) -> np.ndarray:
        """Actuator friction ``f_a`` (n,) at the rates ``dqa`` (n,)."""

    @abc.abstractmethod
    def forward_dynamics(self, qe, dqe, tau, friction: bool = True, smoothing: float = 0.0):
        """Task acceleration ``ddqe`` (m,) under the actuator efforts ``tau`` (n,)."""

    @abc.abstractmethod
    def _inverse_terms(self, qe, dqe, ddqe) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(S, tau_e, dqa)`` at ``(qe, dqe, ddqe)``: the Jacobian (n, m), the task force
        ``tau_e = Me ddqe + Ce dqe + g`` (m,) and the actuated rates (n,); raises naming
        the chain when ``qe`` is out of reach or singular."""

    def inverse_dynamics(
        self,
        qe,
        dqe,
        ddqe,
        friction: bool = True,
        weights=None,
        preload=None,
        smoothing: float = 0.0,
    ) -> np.ndarray:
        """Actuator efforts ``tau`` (n,) [N m, or N] that produce ``ddqe`` at ``(qe, dqe)``.

        ``S^T (tau - f_a) = Me ddqe + Ce dqe + g``; among its solutions, ``tau - f_a`` is
        the one of minimum norm, or of minimum ``sum w_i tau_i^2`` with ``weights`` (n,),
        plus the null-space part of ``preload`` (n,), the internal (antagonistic) load
        (:meth:`distribute`); ``f_a`` the friction at the actuated rates.
        """
        S, tau_e, dqa = self._inverse_terms(qe, dqe, ddqe)
        tau = self.distribute(S, tau_e, weights=weights, preload=preload)
        if friction:
            tau = tau + self.friction(dqa, smoothing)
        return tau

    @abc.abstractmethod
    def _distribute(self, S, tau_e, w, preload) -> np.ndarray:
        """:meth:`distribute` on checked inputs (``w`` (n,) > 0 or None, ``preload`` (n,)
        or None)."""

    def distribute(self, S, tau_e, weights=None, preload=None) -> np.ndarray:
        """``tau`` (n,) with ``S^T tau = tau_e`` (m,): minimum norm ``S (S^T S)^-1 tau_e``,
        or minimum ``sum w_i tau_i^2`` with ``weights`` (n,) > 0, plus the null-space part
        ``(I - S (S^T S)^-1 S^T) preload`` of ``preload`` (n,) (the internal load; zero
        when n = m)."""
        m = self.task_dim
        S = _array("S", S, (self.n, m))
        if np.linalg.matrix_rank(S) < m:
            raise ParameterError(
                "S", S.tolist(), f"must have rank {m} (the mechanism is singular there)"
            )
        tau_e = _vec("tau_e", tau_e, m)
        w = None
        if weights is not None:
            w = _vec("weights", weights, self.n)
            if np.any(w <= 0):
                raise ParameterError("weights", weights, "must all be > 0")
        t0 = None if preload is None else _vec("preload", preload, self.n)
        return self._distribute(S, tau_e, w, t0)

    def kinetic_energy(self, qe, dqe) -> float:
        """``1/2 dqe^T Me dqe`` [J]."""
        Me, _ = self.task_dynamics(qe, dqe)
        dqe = np.asarray(dqe, dtype=float)
        return float(0.5 * dqe @ Me @ dqe)

    def potential_energy(self, qe) -> float:
        """Gravitational potential energy [J] (0 on a horizontal machine)."""
        return 0.0

    def actuator_power(self, qe, dqe, tau) -> float:
        """Mechanical power delivered by the actuators, ``tau^T dqa`` [W]."""
        return float(_vec("tau", tau, self.n) @ self.active_velocity(qe, dqe))

    def friction_power(self, qe, dqe, smoothing: float = 0.0) -> float:
        """``f_a^T dqa`` [W] (>= 0)."""
        dqa = self.active_velocity(qe, dqe)
        return float(self.friction(dqa, smoothing) @ dqa)

    @abc.abstractmethod
    def summary(self) -> str:
        """One line describing the machine."""
