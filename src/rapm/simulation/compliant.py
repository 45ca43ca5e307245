"""The compliant-transmission plant: a point machine whose chains drive their active
links through compliant harmonic drives (stiffening spring, damping, backlash), each
motor with its own state.

The link side is the rigid task model of eq. (1) with the rotor inertia moved off the
compliant chains, driven by the transmitted torques ``tau_t``; the motor side of a
compliant chain is ``J_m ddtheta_m = tau - tau_t - f(dtheta_m)`` (rotor inertia and
friction on the motor side). :mod:`rapm.model.transmission` defines the transmission,
:mod:`.compliant_kernels` the equations and integrators. Chains without a transmission
are rigid as in :class:`~.rigid.RigidPlant` (their rotor and friction on the link side).

It is chosen for a mechanism with any ``gear_stiffness`` (:func:`plant_for`); without
one the rigid plant is used, unchanged.

What the encoders read (``measure``) is per chain: ``encoder = "link"`` the link's
angle (as the rigid plant), ``"motor"`` the motor angle referred to the link side
(gear ratio 1 in the link-referenced model), both with the chain's ``encoder_offset``.

Step size: a compliant joint is stiff (the shang2009 study machine: ``K = 1.3e4 N m/rad``
on ``J_m = 0.03 kg m^2`` against the link, about 120-140 Hz). The default integrator
is the rigid plant's, ``bs3`` with error control (tolerance
:data:`~.integrators.BS3_TOL` on positions), which picks its own steps inside each
sample; ``rk4`` takes :data:`COMPLIANT_RK4_SUBSTEPS` fixed steps per sample when not
told otherwise. docs/model.md ("Compliant transmissions") gives the measured accuracy.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import inline_kernel, kernel
from ..errors import ParameterError
from ..mechanism.kernels.point import chain_directions_k, encoder_reading, inverse_kinematics
from ..model.derived import chain_constants
from ..model.layout import JR, OFF
from ..model.transmission import GCOL, GENC, GON, rigid_row, spring_energy
from .base import PlantFailure, PlantKernels
from .compliant_kernels import compliant_advance, compliant_rhs, transmitted_torque, wrap_angle

#: The compliant plant's integrators (``method`` of :func:`compliant_advance`).
COMPLIANT_INTEGRATORS = {"rk4": 0, "bs3": 1}

#: RK4 steps per sample when not given (25 us at T_s = 2 ms; see docs/model.md).
COMPLIANT_RK4_SUBSTEPS = 80

PLANT_STATUS = {-2: "the plant state became non-finite"}


class CompliantData(NamedTuple):
    """The compliant plant as its kernels read it; ``x`` (4 + 2n,) is the plant's own
    state array, updated in place; ``out`` and ``work`` its integrator's scratch."""

    KL: np.ndarray  # (n, KCOL) derived constants of the link side
    G: np.ndarray  # (n, GCOL) transmissions
    P: np.ndarray  # (n, NCOL) the true machine's parameters (encoder offsets)
    me: float
    x: np.ndarray
    substeps: int
    friction: bool
    smoothing: float
    method: int
    out: np.ndarray
    work: np.ndarray


@inline_kernel
def compliant_measure(plant, qa):
    """Encoder readings into ``qa`` (n,): per chain the link's angle, or the motor's
    (``encoder = "motor"``), with the encoder offset; returns -1 or the chain out of
    reach."""
    x = plant.x
    G = plant.G
    n = qa.shape[0]
    for i in range(n):
        ok, ca, sa, _, _, _, _ = chain_directions_k(plant.KL, i, x[0], x[1])
        if not ok:
            return i
        th = math.atan2(sa, ca)
        if G[i, GON] > 0.0 and G[i, GENC] > 0.0:
            th = th + wrap_angle(x[4 + i] - th)
        qa[i] = encoder_reading(plant.P, i, th)
    return -1


@kernel
def compliant_step(plant, tau, dt):
    """Advance the plant's state by ``dt`` under ``tau``; returns -1, the chain that left
    its reach, or -2 (non-finite; the state is then left as it was)."""
    st = compliant_advance(
        plant.KL,
        plant.G,
        plant.me,
        plant.x,
        tau,
        dt,
        plant.substeps,
        plant.friction,
        plant.smoothing,
        plant.method,
        plant.out,
        plant.work,
    )
    if st == -1:
        for j in range(plant.x.shape[0]):
            plant.x[j] = plant.out[j]
    return st


@inline_kernel
def compliant_truth(plant, qe, dqe):
    """The true task position and velocity into ``qe``, ``dqe`` (2,)."""
    for j in range(2):
        qe[j] = plant.x[j]
        dqe[j] = plant.x[2 + j]


@inline_kernel
def compliant_closure(plant):
    """Loop-closure residual [m]: 0, the link side is closed by construction."""
    return 0.0


def is_compliant(mechanism) -> bool:
    """Whether ``mechanism`` (a point machine) has any compliant transmission."""
    return bool(getattr(getattr(mechanism, "params", None), "compliant", False))


def gear_table(mechanism) -> np.ndarray:
    """The packed transmission rows ``G`` (n, GCOL) of ``mechanism`` (zeros: rigid)."""
    rows = [
        c.transmission.packed(c.rotor_inertia) if c.transmission is not None else rigid_row()
        for c in mechanism.params.chains
    ]
    G = np.array(rows, dtype=float).reshape(len(rows), GCOL)
    G.setflags(write=False)
    return G


def link_side_parameters(mechanism) -> np.ndarray:
    """The link side's packed parameters: ``P`` with the rotor inertia (column ``JR``)
    removed from the compliant chains (it belongs to their motor side)."""
    P = np.array(mechanism.P, dtype=float)
    for i, c in enumerate(mechanism.params.chains):
        if c.transmission is not None:
            P[i, JR] = 0.0
    P.setflags(write=False)
    return P


class CompliantPlant:
    """The plant protocol (:class:`~.base.Plant`) for a point machine with compliant
    transmissions; state ``[qe, dqe, theta_m, dtheta_m]`` (see the module docstring).

    ``integrator`` ``"bs3"`` (default: error control, first trial step ``duration /
    substeps``, ``substeps`` default 1) or ``"rk4"`` (``substeps`` fixed steps, default
    :data:`COMPLIANT_RK4_SUBSTEPS`). ``friction`` and ``smoothing`` [rad/s] as in the
    rigid plant, applied on the motor side of compliant chains.
    """

    def __init__(
        self,
        mechanism,
        substeps: int | None = None,
        friction: bool = True,
        smoothing: float = 1e-3,
        integrator: str = "bs3",
    ):
        if getattr(mechanism, "task", "point") != "point":
            raise ParameterError(
                "mechanism", mechanism.name, "compliant transmissions: point machines only"
            )
        if not isinstance(integrator, str) or integrator not in COMPLIANT_INTEGRATORS:
            raise ParameterError(
                "integrator",
                integrator,
                f"the compliant plant integrates with one of {tuple(COMPLIANT_INTEGRATORS)}",
            )
        if substeps is None:
            substeps = COMPLIANT_RK4_SUBSTEPS if integrator == "rk4" else 1
        if isinstance(substeps, bool) or int(substeps) != substeps or int(substeps) < 1:
            raise ValueError(f"substeps = {substeps!r}: must be an integer >= 1")
        if not smoothing >= 0:
            raise ValueError(f"smoothing = {smoothing!r}: must be >= 0 [rad/s]")
        self.mechanism = mechanism
        self.integrator = integrator
        self.n = mechanism.n
        self.substeps = int(substeps)
        self.friction = bool(friction)
        self.smoothing = float(smoothing)
        self.G = gear_table(mechanism)
        self.P_link = link_side_parameters(mechanism)
        self.KL = chain_constants(self.P_link)
        n = self.n
        self._x = np.zeros(4 + 2 * n)
        self._data = CompliantData(
            self.KL,
            self.G,
            mechanism.P,
            float(mechanism.me),
            self._x,
            self.substeps,
            self.friction,
            self.smoothing,
            COMPLIANT_INTEGRATORS[self.integrator],
            np.zeros(4 + 2 * n),
            np.zeros((6, 4 + 2 * n)),
        )
        self.reset(mechanism.home, np.zeros(2))

    def kernels(self) -> PlantKernels:
        """The compiled kernels of this plant and their record (sharing its state): the
        closed loop then runs compiled end to end on it, with the same numbers as
        through the methods below (which call the same kernels)."""
        return PlantKernels(
            compliant_measure,
            compliant_step,
            compliant_truth,
            compliant_closure,
            self._data,
            PLANT_STATUS,
        )

    @property
    def description(self) -> str:
        return f"the compliant plant ({self.integrator})"

    # ---------------------------------------------------------------- protocol
    def reset(self, qe, dqe) -> None:
        """Place the machine at ``qe`` moving at ``dqe`` with every transmission
        untwisted: ``theta_m = theta``, ``dtheta_m = dqa`` of the link."""
        qe = np.asarray(qe, float)
        dqe = np.asarray(dqe, float)
        self.mechanism.inverse_kinematics(qe)  # raises if unreachable
        theta = self.link_angles(qe)
        dqa = self.mechanism.active_velocity(qe, dqe)
        n = self.n
        self._x[:2] = qe
        self._x[2:4] = dqe
        on = self.G[:, GON] > 0
        self._x[4 : 4 + n] = np.where(on, theta, 0.0)
        self._x[4 + n :] = np.where(on, dqa, 0.0)

    def set_state(self, x) -> None:
        """Set the full state ``[qe, dqe, theta_m, dtheta_m]`` (4 + 2n,) (tests, studies)."""
        x = np.asarray(x, float)
        if x.shape != self._x.shape or not np.all(np.isfinite(x)):
            raise ParameterError("x", x, f"must be {self._x.shape[0]} finite numbers")
        self.mechanism.inverse_kinematics(x[:2])
        self._x[:] = x

    @property
    def x(self) -> np.ndarray:
        """A copy of the full state (4 + 2n,)."""
        return self._x.copy()

    def advance(self, tau, duration: float) -> None:
        st = compliant_step(self._data, np.asarray(tau, dtype=float), float(duration))
        if st >= 0:
            raise PlantFailure(f"the plant left the reach of chain {st + 1}")
        if st == -2:
            raise PlantFailure(PLANT_STATUS[-2])

    def measure(self) -> np.ndarray:
        """Encoder readings ``qa`` (n,) [rad]: the link's or the motor's angle per chain."""
        qa = np.empty(self.n)
        bad = compliant_measure(self._data, qa)
        if bad >= 0:
            raise PlantFailure(f"the plant left the reach of chain {bad + 1}")
        return qa

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return self._x[:2].copy(), self._x[2:4].copy()

    def closure_residual(self) -> float:
        return 0.0

    # ------------------------------------------------------------ diagnostics
    def link_angles(self, qe) -> np.ndarray:
        """The active links' absolute angles ``theta`` (n,) [rad] at ``qe``."""
        qa, _, bad = inverse_kinematics(self.P_link, np.asarray(qe, float))
        if bad >= 0:
            raise PlantFailure(f"the plant left the reach of chain {bad + 1}")
        return qa - self.P_link[:, OFF]

    def twist(self) -> np.ndarray:
        """The transmissions' twists ``delta = theta_m - theta`` (n,) [rad] (0: rigid)."""
        theta = self.link_angles(self._x[:2])
        n = self.n
        on = self.G[:, GON] > 0
        d = np.array([wrap_angle(self._x[4 + i] - theta[i]) for i in range(n)])
        return np.where(on, d, 0.0)

    def transmitted(self) -> np.ndarray:
        """The transmitted torques ``tau_t`` (n,) [N m] now (rigid chains: NaN, the
        torque goes straight through)."""
        d = self.twist()
        dqa = self.link_rates()
        n = self.n
        out = np.full(n, np.nan)
        for i in range(n):
            if self.G[i, GON] > 0:
                out[i] = transmitted_torque(self.G, i, d[i], self._x[4 + n + i] - dqa[i])
        return out

    def link_rates(self) -> np.ndarray:
        """The active links' rates ``dqa = S dqe`` (n,) [rad/s]."""
        return self.mechanism.active_velocity(self._x[:2], self._x[2:4])

    def energy(self) -> float:
        """Kinetic energy of links and motors plus the springs' potential [J]."""
        from ..mechanism.kernels.point import kinetic_energy

        n = self.n
        e = float(kinetic_energy(self.P_link, self.mechanism.me, self._x[:2], self._x[2:4]))
        d = self.twist()
        for i, c in enumerate(self.mechanism.params.chains):
            if c.transmission is not None:
                wm = self._x[4 + n + i]
                e += 0.5 * c.rotor_inertia * wm * wm + spring_energy(c.transmission, d[i])
        return e

    def rhs(self, tau) -> np.ndarray:
        """``dx/dt`` at the current state under ``tau`` (n,) (for tests: an independent
        integrator can run the same equations)."""
        dx = np.zeros_like(self._x)
        st = compliant_rhs(
            self.KL,
            self.G,
            self.mechanism.me,
            self._x,
            np.asarray(tau, float),
            self.friction,
            self.smoothing,
            dx,
        )
        if st >= 0:
            raise PlantFailure(f"the plant left the reach of chain {st + 1}")
        return dx


def plant_for(mechanism, **options):
    """The simulated plant of ``mechanism``: :class:`CompliantPlant` when any chain has
    a compliant transmission, else :class:`~.rigid.RigidPlant` (today's, unchanged)."""
    if is_compliant(mechanism):
        return CompliantPlant(mechanism, **options)
    from .rigid import RigidPlant

    return RigidPlant(mechanism, **options)
