"""The MuJoCo plant of a platform machine: the :class:`~rapm.simulation.base.Plant`
protocol on the exported platform MJCF (:mod:`rapm.mujoco.mjcf_platform`) of the *true*
mechanism, stepped by MuJoCo.

``MujocoPlant(mechanism)`` of a :class:`~rapm.mechanism.PlatformMechanism` is this class
(as ``RigidPlant`` of one is the rigid platform plant), so an experiment's
``plant = "mujoco"`` selects it with no other change.

* state: the pose ``qe = [px, py, phi]`` (m, m, rad) and ``dqe`` are the platform's own
  three joints (``qpos[:3]``, ``qvel[:3]`` of the export);
* encoders: the actuated joint of each chain (the motors' joints, in chain order): an
  RRR chain's active hinge plus its ``encoder_offset``, wrapped to (-pi, pi] [rad], a
  PRR slider's position ``s`` along its guide [m], an RPR leg's length ``rho`` [m] --
  what the rigid platform plant's inverse kinematics reads;
* efforts ``tau`` (n,): N m on a hinge, N on a slider or leg (the motors have gear 1);
* friction on the actuated joints (``friction=``), the point machine's plant's three
  modes (:mod:`rapm.mujoco.plant`):

  - ``"applied"`` (default): the model's own law (:mod:`rapm.dynamics.friction`:
    tanh-smoothed Coulomb, viscous, Stribeck; the rigid platform plant's at the same
    smoothing, in rad/s or m/s). Under ``RK4`` it is evaluated by MuJoCo at every force
    evaluation (each RK4 stage, as the rigid plant's RK4 does) through MuJoCo's
    ``mjcb_passive`` callback (:func:`_passive`, a Python function installed only while
    this plant steps); under ``Euler``/``implicit``/``implicitfast`` once per MuJoCo
    step, linearised about the step's velocity (slope into the joint ``damping``, which
    those integrators treat implicitly, the rest into ``qfrc_applied``), as the point
    plant does under every integrator;
  - ``"native"``: MuJoCo's ``damping`` (viscous) and ``frictionloss`` (Coulomb as a soft
    constraint, no tanh, no Stribeck term) written into the file;
  - ``"none"``;
* a slider or leg beyond its ``stroke`` raises :class:`PlantFailure` naming the chain,
  as the rigid platform plant does (the file has no joint limits: the machine would run
  through them silently).
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np

from ..errors import ParameterError, RapmError
from ..mechanism.kernels.actuators import friction as _friction
from ..mechanism.kernels.platform import friction_table
from ..model.layout import FC, FS, FV
from ..simulation.base import PlantFailure
from .mjcf_base import CALLBACK_LOCK, MjcfOptions
from .mjcf_platform import compile_platform, joint_values
from .plant_base import (
    DEFAULT_MAX_CLOSURE_RESIDUAL,
    RK4_FRICTION_LIMIT,
    MujocoPlantBase,
    friction_slope,
)

# ------------------------------------------------- the per-stage friction callback
# MuJoCo has one passive-force callback per process. The plants that need it register
# their model here while they step (a count per model, under a lock, so that plants
# stepping in several threads share the one dispatcher); it is installed while any is
# registered and removed after the last, restoring nothing else: a callback of someone
# else's that is installed when a plant starts is refused, and one that replaces this
# while a plant steps is detected after the step (the plant then fails rather than
# having run without friction).
_LOCK = threading.Lock()
_STEPPING: dict[int, tuple] = {}  # id(model) -> (plant, count)


def _passive(model, data) -> None:
    """MuJoCo's ``mjcb_passive``: rapm's friction law on the actuated joints of the
    stepping platform plant whose model this is (other models are left alone)."""
    entry = _STEPPING.get(id(model))
    if entry is None:
        return
    plant = entry[0]
    va = plant._va_adr
    data.qfrc_passive[va] -= _friction(plant._P, data.qvel[va], plant.smoothing)


class _StageFriction:
    """Context: ``plant``'s model registered with :func:`_passive`, installed."""

    def __init__(self, plant):
        self.plant = plant

    def __enter__(self):
        CALLBACK_LOCK.acquire()  # no model compiles while the callback is installed
        try:
            self._register()
        except BaseException:
            CALLBACK_LOCK.release()
            raise
        return self

    def _register(self) -> None:
        mj = self.plant._mj
        key = id(self.plant.model)
        with _LOCK:
            if not _STEPPING:
                current = mj.get_mjcb_passive()
                if current is not None and current is not _passive:
                    raise RapmError(
                        "another MuJoCo passive-force callback (mjcb_passive) is installed "
                        "in this process; the platform MuJoCo plant's friction needs it: "
                        "remove it, or use MjcfOptions(integrator='implicitfast')"
                    )
                mj.set_mjcb_passive(_passive)
            count = _STEPPING.get(key, (self.plant, 0))[1]
            _STEPPING[key] = (self.plant, count + 1)

    def __exit__(self, *exc):
        try:
            return self._unregister(exc)
        finally:
            CALLBACK_LOCK.release()

    def _unregister(self, exc) -> bool:
        mj = self.plant._mj
        key = id(self.plant.model)
        with _LOCK:
            replaced = mj.get_mjcb_passive() is not _passive
            plant, count = _STEPPING[key]
            if count > 1:
                _STEPPING[key] = (plant, count - 1)
            else:
                del _STEPPING[key]
            if not _STEPPING and not replaced:
                mj.set_mjcb_passive(None)
        if replaced and exc[0] is None:
            raise PlantFailure(
                "MuJoCo's passive-force callback was replaced while the plant stepped: "
                "its friction was not applied"
            )
        return False


class PlatformMujocoPlant(MujocoPlantBase):
    """The platform machine ``mechanism`` (the *true* machine) simulated by MuJoCo.

    Arguments as :class:`~rapm.mujoco.plant.MujocoPlant`'s; the rates of ``smoothing``
    are rad/s on a hinge and m/s on a slider or leg. ``max_closure_residual`` [m]: the
    largest accepted gap between a chain's tip and its platform attachment.

    Beyond the protocol: ``model``, ``data``, ``xml``, ``time``,
    ``peak_closure_residual``, :meth:`task_acceleration`, :meth:`joint_state`.
    """

    def __init__(
        self,
        mechanism,
        options: MjcfOptions | None = None,
        friction: str = "applied",
        smoothing: float = 1e-3,
        extra_torque: Callable[[float, np.ndarray, np.ndarray], np.ndarray] | None = None,
        max_closure_residual: float = DEFAULT_MAX_CLOSURE_RESIDUAL,
    ):
        self._P = friction_table(mechanism.params)  # FC, FV, FS, VS columns
        mujoco = self._setup(
            mechanism, options, friction, smoothing, extra_torque, max_closure_residual,
            self._P, compile_platform, "rad/s or m/s",
        )  # fmt: skip
        self.task_dim = 3
        m = self.model
        obj = mujoco.mjtObj
        name2id = mujoco.mj_name2id
        pose = [name2id(m, obj.mjOBJ_JOINT, f"platform_{j}") for j in ("x", "y", "phi")]
        self._pose_q = m.jnt_qposadr[pose].copy()
        self._pose_v = m.jnt_dofadr[pose].copy()
        ja = m.actuator_trnid[:, 0]  # motor{i} drives chain i's actuated joint
        self._qa_adr = m.jnt_qposadr[ja].copy()
        self._va_adr = m.jnt_dofadr[ja].copy()
        chains = mechanism.params.chains
        self._angular = np.array([c.kind == "RRR" for c in chains])
        self._offset = np.array([c.encoder_offset if c.kind == "RRR" else 0.0 for c in chains])
        self._stroke = np.array(
            [c.stroke if c.kind != "RRR" else (-np.inf, np.inf) for c in chains], dtype=float
        )
        self._tips = np.array(
            [name2id(m, obj.mjOBJ_SITE, f"chain{i}_tip") for i in range(1, self.n + 1)]
        )
        self._atts = np.array(
            [name2id(m, obj.mjOBJ_SITE, f"platform_att{i}") for i in range(1, self.n + 1)]
        )
        self._damping0 = m.dof_damping.copy()
        #: friction "applied" at every RK4 stage (the callback), else once per step
        self.stage_friction = friction == "applied" and self.options.integrator == "RK4"
        self.time = 0.0
        self.peak_closure_residual = 0.0
        self.reset(mechanism.home, np.zeros(3))
        if friction == "applied" and self.options.integrator == "RK4":
            self._check_explicit_friction()

    # ---------------------------------------------------------------- protocol
    def reset(self, qe, dqe) -> None:
        """Assemble the true machine at the pose ``qe`` (3,) moving at ``dqe`` (3,)
        (exactly closed, joint rates from the chains' Jacobians). Raises
        :class:`~rapm.WorkspaceError` naming the chain if ``qe`` is out of its reach."""
        mj, m, d = self._mj, self.model, self.data
        qpos, qvel = joint_values(self.mechanism, qe, dqe)
        mj.mj_resetData(m, d)
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        m.dof_damping[:] = self._damping0
        mj.mj_forward(m, d)
        self.time = 0.0
        self.peak_closure_residual = self._separation()

    def advance(self, tau, duration: float) -> None:
        """Hold ``tau`` (n,) [N m or N] on the motors for ``duration`` [s] (the point
        plant's stepping; friction per stage under RK4, see the module docstring)."""
        if not self.stage_friction:
            return super().advance(tau, duration)
        with _StageFriction(self):
            super().advance(tau, duration)

    def measure(self) -> np.ndarray:
        """Encoder readings ``qa`` (n,): rad (RRR, wrapped, with the offset) or m (PRR
        slider, RPR leg)."""
        return self._encoders()

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """The true pose ``qe`` (3,) [m, m, rad] and its rate ``dqe`` (3,)."""
        d = self.data
        return d.qpos[self._pose_q].copy(), d.qvel[self._pose_v].copy()

    # ------------------------------------------------------------------ extras
    def _separation(self) -> float:
        x = self.data.site_xpos
        g = x[self._tips] - x[self._atts]
        return float(np.sqrt(np.max(np.sum(g * g, axis=1))))

    def _check_reach(self) -> None:
        q = self.data.qpos[self._qa_adr]
        out = np.nonzero((q < self._stroke[:, 0]) | (q > self._stroke[:, 1]))[0]
        if out.size:
            i = int(out[0])
            lo, hi = self._stroke[i]
            raise PlantFailure(
                f"the plant left the reach of chain {i + 1} at t = {self.time:.6g} s "
                f"(actuated coordinate {q[i]:.6g} m beyond its stroke [{lo:g}, {hi:g}] m)"
            )

    def _encoders(self) -> np.ndarray:
        q = self.data.qpos[self._qa_adr] + self._offset
        return np.where(self._angular, np.arctan2(np.sin(q), np.cos(q)), q)

    def _apply_joint_forces(self) -> None:
        """Friction (``"applied"`` once per step, when not per stage) and
        ``extra_torque`` at the current velocity."""
        per_step = self.friction == "applied" and not self.stage_friction
        if not per_step and self.extra_torque is None:
            return
        m, d, va = self.model, self.data, self._va_adr
        dqa = d.qvel[va].copy()
        q = np.zeros(self.n)
        if per_step:
            f = _friction(self._P, dqa, self.smoothing)
            slope = np.maximum(friction_slope(self._P, dqa, self.smoothing), 0.0)
            m.dof_damping[va] = slope  # the part MuJoCo integrates: -slope * v
            q += slope * dqa - f  # so that the total at v = dqa is -f(dqa)
        if self.extra_torque is not None:
            q += np.asarray(self.extra_torque(d.time, self._encoders(), dqa), dtype=float)
        d.qfrc_applied[va] = q

    def _check_explicit_friction(self) -> None:
        """Refuse a smoothing too small for the explicit RK4 at this step: the stiff
        part of the friction, slopes ``s_i = max(F_s, F_c) / smoothing + F_v``, has the
        rate ``lambda_max(D^1/2 W_aa D^1/2)`` [1/s] (``D = diag(s)``, ``W_aa`` the
        actuated block of the closed machine's mobility ``W = M^-1 - M^-1 J^T (J M^-1
        J^T)^-1 J M^-1`` at home, ``M`` MuJoCo's tree mass matrix, ``J`` the closures'
        Jacobian: the rigid loop's inverse inertia as the friction sees it)."""
        if self.smoothing <= 0:
            raise ParameterError(
                "smoothing",
                self.smoothing,
                "must be > 0 with friction='applied' (the sign function cannot be integrated "
                "by a fixed step); a typical value is 1e-3 rad/s or m/s",
            )
        mj, m, d = self._mj, self.model, self.data
        M = np.zeros((m.nv, m.nv))
        mj.mj_fullM(m, d, M)
        Minv = np.linalg.inv(M)
        J = d.efc_J.reshape(d.nefc, m.nv)
        J = J[np.abs(J).sum(axis=1) > 0]  # the planar connects' z rows are empty
        W = Minv - Minv @ J.T @ np.linalg.solve(J @ Minv @ J.T, J @ Minv)
        Waa = W[np.ix_(self._va_adr, self._va_adr)]
        P = self._P
        s = np.sqrt(np.maximum(P[:, FS], P[:, FC]) / self.smoothing + P[:, FV])
        rate = float(np.max(np.linalg.eigvalsh(s[:, None] * Waa * s[None, :])))
        h = self.options.timestep
        if h * rate > RK4_FRICTION_LIMIT:
            raise ParameterError(
                "smoothing",
                self.smoothing,
                f"is too small for the explicit RK4 integrator at timestep {h:g} s "
                f"(timestep * friction slope / inertia = {h * rate:.3g} > "
                f"{RK4_FRICTION_LIMIT}); use MjcfOptions(integrator='implicitfast'), a "
                "smaller timestep or a larger smoothing",
            )

    def task_acceleration(self, tau) -> np.ndarray:
        """MuJoCo's pose acceleration ``ddqe`` (3,) [m/s^2, m/s^2, rad/s^2] at the
        current state under ``tau`` (n,) (with this plant's friction), without stepping."""
        mj, m, d = self._mj, self.model, self.data
        d.ctrl[:] = np.asarray(tau, dtype=float)
        self._apply_joint_forces()
        if self.stage_friction:
            with _StageFriction(self):
                mj.mj_forward(m, d)
        else:
            mj.mj_forward(m, d)
        return d.qacc[self._pose_v].copy()

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """``(qpos, qvel)`` of every joint of the export (its module docstring's order)."""
        return self.data.qpos.copy(), self.data.qvel.copy()
