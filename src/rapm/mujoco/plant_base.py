"""The MuJoCo plant of a point machine, and the base of a platform's: the same
:class:`~rapm.simulation.base.Plant` protocol as
:class:`~rapm.simulation.rigid.RigidPlant`, simulated by MuJoCo on the MJCF of the
*true* mechanism (so parameter and calibration mismatch are in the plant's model,
while the controller keeps its nominal one).

Friction of the active joints (``friction=``):

* ``"applied"`` (default): the model's own law of :mod:`rapm.dynamics.friction`
  (Coulomb with tanh smoothing ``smoothing`` [rad/s], viscous, optional Stribeck) —
  the same law, at the same smoothing, as the rigid plant — evaluated every MuJoCo
  step and applied as a joint torque. It is linearised about the step's velocity:
  the slope ``f'(v) >= 0`` goes into the joint's ``damping`` (which MuJoCo's
  ``implicitfast``/``implicit``/``Euler`` integrators treat implicitly) and the rest
  into ``qfrc_applied``, so the stiff tanh near zero speed stays stable at any
  smoothing. This is the default because it is the rigid plant's friction exactly,
  so that the two plants differ only by what MuJoCo does differently.
* ``"native"``: MuJoCo's own joint ``damping`` (viscous) and ``frictionloss``
  (Coulomb, as a soft constraint); no Stribeck term (refused if the mechanism has
  one). Closer to what a user of the exported file sees in MuJoCo's viewer.
* ``"none"``.

``extra_torque(t, qa, dqa) -> (n,)`` [N m], if given, is added to the active joints
every MuJoCo step (e.g. an unmodelled disturbance or a friction law of your own).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..errors import ParameterError
from ..mechanism import Mechanism
from ..mechanism.kernels.actuators import friction as _friction
from ..model.derived import chain_inertia_constants
from ..model.layout import FC, FS, FV, L1, L2, OFF, VS
from ..simulation.base import PlantFailure
from .mjcf import MjcfOptions, compile_mechanism, require_mujoco, tip_separation

FRICTION_MODES = ("applied", "native", "none")

#: Tip separation [m] beyond which the plant reports that its loops came apart.
DEFAULT_MAX_CLOSURE_RESIDUAL = 0.01


def friction_slope(P: np.ndarray, dqa: np.ndarray, smoothing: float) -> np.ndarray:
    """``d f_a / d dqa`` (n,) [N m s/rad] of the smoothed friction law at ``dqa``."""
    v = np.asarray(dqa, dtype=float)
    fc, fv, fs, vs = P[:, FC], P[:, FV], P[:, FS], P[:, VS]
    if smoothing > 0:
        sg = np.tanh(v / smoothing)
        dsg = (1.0 - sg * sg) / smoothing
    else:
        sg, dsg = np.sign(v), np.zeros_like(v)
    g = fc.copy()
    dg = np.zeros_like(v)
    st = vs > 0
    if np.any(st):
        r = v[st] / vs[st]
        e = np.exp(-r * r)
        g[st] += (fs[st] - fc[st]) * e
        dg[st] = (fs[st] - fc[st]) * e * (-2.0 * r / vs[st])
    return dg * sg + g * dsg + fv


#: Largest ``timestep * slope / inertia`` of the friction's stiff part under the
#: explicit RK4 integrator (its stability limit on the negative real axis is 2.785).
RK4_FRICTION_LIMIT = 2.5


def _check_explicit_friction(mechanism: Mechanism, timestep: float, smoothing: float) -> None:
    P = mechanism.P
    if smoothing <= 0:
        raise ParameterError(
            "smoothing",
            smoothing,
            "must be > 0 with friction='applied' (the sign function cannot be integrated by a "
            "fixed step); a typical value is 1e-3 rad/s",
        )
    for i in range(mechanism.n):
        J1, _, _ = chain_inertia_constants(P, i)
        slope = max(P[i, FS], P[i, FC]) / smoothing + P[i, FV]
        if timestep * slope / J1 > RK4_FRICTION_LIMIT:
            raise ParameterError(
                "smoothing",
                smoothing,
                f"is too small for the explicit RK4 integrator at timestep {timestep:g} s "
                f"(chain {i + 1}: timestep * friction slope / inertia = "
                f"{timestep * slope / J1:.3g} > {RK4_FRICTION_LIMIT}); use "
                "MjcfOptions(integrator='implicitfast'), a smaller timestep or a larger smoothing",
            )


class MujocoPlantBase:
    """The mechanism ``mechanism`` (the *true* machine) simulated by MuJoCo: the point
    machine's MuJoCo plant, and what the platform's (:mod:`.plant_platform`) inherits.
    Construct it as :class:`~rapm.mujoco.plant.MujocoPlant`, which picks the class.

    ``options``: :class:`~rapm.mujoco.mjcf.MjcfOptions` (time step, integrator, closure
    stiffness). ``friction``/``smoothing``: see the module docstring.
    ``max_closure_residual`` [m]: :meth:`advance` raises :class:`PlantFailure` when the
    chains' tips separate by more (the loop came apart, or the simulation diverged).

    Beyond the protocol: ``model``/``data`` (MuJoCo's), ``xml`` (the MJCF),
    ``time`` [s] since :meth:`reset`, ``peak_closure_residual`` [m] (the largest tip
    separation over every MuJoCo step since :meth:`reset`, the run's closure metric),
    :meth:`joint_state`.
    """

    def __init__(
        self,
        mechanism: Mechanism,
        options: MjcfOptions | None = None,
        friction: str = "applied",
        smoothing: float = 1e-3,
        extra_torque: Callable[[float, np.ndarray, np.ndarray], np.ndarray] | None = None,
        max_closure_residual: float = DEFAULT_MAX_CLOSURE_RESIDUAL,
    ):
        mujoco = self._setup(
            mechanism, options, friction, smoothing, extra_torque, max_closure_residual,
            mechanism.P, compile_mechanism, "rad/s",
        )  # fmt: skip
        if friction == "applied" and self.options.integrator == "RK4":
            _check_explicit_friction(mechanism, self.options.timestep, self.smoothing)
        obj = mujoco.mjtObj
        name2id = mujoco.mj_name2id
        m = self.model
        ja = [name2id(m, obj.mjOBJ_JOINT, f"chain{i}_active") for i in range(1, self.n + 1)]
        jb = [name2id(m, obj.mjOBJ_JOINT, f"chain{i}_passive") for i in range(1, self.n + 1)]
        self._qa_adr = m.jnt_qposadr[ja].copy()
        self._qb_adr = m.jnt_qposadr[jb].copy()
        self._va_adr = m.jnt_dofadr[ja].copy()
        self._vb_adr = m.jnt_dofadr[jb].copy()
        self._tips = np.array(
            [name2id(m, obj.mjOBJ_SITE, f"chain{i}_tip") for i in range(1, self.n + 1)]
        )
        self._effector = name2id(m, obj.mjOBJ_SITE, "effector")
        self._damping0 = m.dof_damping.copy()
        self._jacp = np.zeros((3, m.nv))
        self.time = 0.0
        self.peak_closure_residual = 0.0
        self.reset(mechanism.home, np.zeros(2))

    def _setup(
        self, mechanism, options, friction, smoothing, extra_torque, max_closure_residual,
        friction_P, compile_model, rate_units,
    ):  # fmt: skip
        """The part of the constructor every MuJoCo plant shares: validate ``friction``
        and ``smoothing`` (``friction_P`` the machine's friction columns FC, FV, FS, VS;
        ``rate_units`` the actuated rates' units, for the message), keep the settings,
        and compile the model with ``compile_model(mechanism, options, joint_friction=)``.
        Returns the ``mujoco`` module."""
        mujoco = require_mujoco()
        if friction not in FRICTION_MODES:
            raise ParameterError("friction", friction, f"must be one of {FRICTION_MODES}")
        if not (math.isfinite(smoothing) and smoothing >= 0):
            raise ParameterError(
                "smoothing", smoothing, f"must be a finite number >= 0 [{rate_units}]"
            )
        if friction == "native" and np.any(friction_P[:, VS] > 0):
            raise ParameterError(
                "friction",
                friction,
                "MuJoCo's native joint friction has no Stribeck term, and the mechanism has "
                "one (stribeck_velocity > 0); use friction='applied'",
            )
        self.options = MjcfOptions() if options is None else options
        self._mj = mujoco
        self.mechanism = mechanism
        self.n = mechanism.n
        self.friction = friction
        self.smoothing = float(smoothing)
        self.extra_torque = extra_torque
        self.max_closure_residual = float(max_closure_residual)
        self.model, self.xml = compile_model(
            mechanism, self.options, joint_friction="native" if friction == "native" else "none"
        )
        self.data = mujoco.MjData(self.model)
        return mujoco

    # ---------------------------------------------------------------- protocol
    def reset(self, qe, dqe) -> None:
        """Assemble the true mechanism at ``qe`` moving at ``dqe`` (exactly closed, with
        consistent joint velocities). Raises :class:`~rapm.WorkspaceError` if the true
        mechanism cannot reach ``qe``."""
        mj, m, d = self._mj, self.model, self.data
        qe = np.asarray(qe, dtype=float)
        dqe = np.asarray(dqe, dtype=float)
        qa, phi = self.mechanism._ik(qe)
        P = self.mechanism.P
        qa = qa - P[:, OFF]  # the hinges hold link angles; the encoders add the offset
        mj.mj_resetData(m, d)
        for i in range(self.n):
            l1, l2 = P[i, L1], P[i, L2]
            # O' = l1 qa' n(qa) + l2 phi' n(phi), n(a) = (-sin a, cos a)
            A = np.array(
                [
                    [-l1 * math.sin(qa[i]), -l2 * math.sin(phi[i])],
                    [l1 * math.cos(qa[i]), l2 * math.cos(phi[i])],
                ]
            )
            dqa_i, dphi_i = np.linalg.solve(A, dqe)
            d.qpos[self._qa_adr[i]] = qa[i]
            d.qpos[self._qb_adr[i]] = math.atan2(math.sin(phi[i] - qa[i]), math.cos(phi[i] - qa[i]))
            d.qvel[self._va_adr[i]] = dqa_i
            d.qvel[self._vb_adr[i]] = dphi_i - dqa_i
        m.dof_damping[:] = self._damping0
        mj.mj_forward(m, d)
        self.time = 0.0
        self.peak_closure_residual = tip_separation(d.site_xpos, self._tips)

    def advance(self, tau, duration: float) -> None:
        """Hold ``tau`` (n,) [N m] on the motors for ``duration`` [s]: ``round(duration /
        timestep)`` MuJoCo steps (at least one), the step length adjusted to fit."""
        mj, m, d = self._mj, self.model, self.data
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.n,) or not np.all(np.isfinite(tau)):
            raise PlantFailure(f"torques must be {self.n} finite numbers, got {tau!r}")
        duration = float(duration)
        if not (duration > 0 and math.isfinite(duration)):
            raise ValueError(f"duration = {duration!r}: must be a finite number > 0 [s]")
        steps = max(1, round(duration / self.options.timestep))
        m.opt.timestep = duration / steps
        d.ctrl[:] = tau
        peak = self.peak_closure_residual
        for _ in range(steps):
            self._apply_joint_forces()
            mj.mj_step(m, d)
            # site_xpos is of the state at the start of this step
            peak = max(peak, self._separation())
        self.time += duration
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            raise PlantFailure(f"the MuJoCo state became non-finite at t = {self.time:.6g} s")
        mj.mj_kinematics(m, d)
        peak = max(peak, self._separation())
        self.peak_closure_residual = peak
        self._check_reach()
        r = self.closure_residual()
        if r > self.max_closure_residual:
            raise PlantFailure(
                f"the loops came apart at t = {self.time:.6g} s: chain tips {r:.3g} m apart "
                f"(> max_closure_residual = {self.max_closure_residual:g} m)"
            )

    def measure(self) -> np.ndarray:
        """Encoder readings ``qa`` (n,) [rad]: the active-hinge angles plus the chains'
        ``encoder_offset``, wrapped to (-pi, pi] like the rigid plant's."""
        return self._encoders()

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity (2,) of the end-effector O (the ``effector`` site, at
        chain 1's tip)."""
        mj, m, d = self._mj, self.model, self.data
        mj.mj_kinematics(m, d)
        mj.mj_comPos(m, d)
        mj.mj_jacSite(m, d, self._jacp, None, self._effector)
        return d.site_xpos[self._effector, :2].copy(), (self._jacp @ d.qvel)[:2]

    def closure_residual(self) -> float:
        """Largest separation [m] between the chains' tips now."""
        self._mj.mj_kinematics(self.model, self.data)
        return self._separation()

    def _separation(self) -> float:
        """The loops' gap [m] in the current ``site_xpos`` (no kinematics run)."""
        return tip_separation(self.data.site_xpos, self._tips)

    def _check_reach(self) -> None:
        """Raise :class:`PlantFailure` if the state left what the machine can reach
        (nothing to check here: a closed RR loop cannot leave its reach)."""

    # ------------------------------------------------------------------ extras
    def _apply_joint_forces(self) -> None:
        """Friction (``"applied"``) and ``extra_torque`` at the current velocity."""
        if self.friction != "applied" and self.extra_torque is None:
            return
        m, d, va = self.model, self.data, self._va_adr
        dqa = d.qvel[va].copy()
        q = np.zeros(self.n)
        if self.friction == "applied":
            P = self.mechanism.P
            f = _friction(P, dqa, self.smoothing)
            slope = np.maximum(friction_slope(P, dqa, self.smoothing), 0.0)
            m.dof_damping[va] = slope  # the part MuJoCo integrates: -slope * v
            q += slope * dqa - f  # so that the total at v = dqa is -f(dqa)
        if self.extra_torque is not None:
            q += np.asarray(self.extra_torque(d.time, self._encoders(), dqa), dtype=float)
        d.qfrc_applied[va] = q

    def _encoders(self) -> np.ndarray:
        q = self.data.qpos[self._qa_adr] + self.mechanism.P[:, OFF]
        return np.arctan2(np.sin(q), np.cos(q))

    def task_acceleration(self, tau) -> np.ndarray:
        """MuJoCo's end-effector acceleration ``ddqe`` (2,) [m/s^2] at the current state
        under ``tau`` (n,) [N m] (with this plant's friction), without stepping."""
        mj, m, d = self._mj, self.model, self.data
        d.ctrl[:] = np.asarray(tau, dtype=float)
        self._apply_joint_forces()
        mj.mj_forward(m, d)
        jd = np.zeros((3, m.nv))
        mj.mj_jacSite(m, d, self._jacp, None, self._effector)
        mj.mj_jacDot(m, d, jd, None, d.site_xpos[self._effector], m.site_bodyid[self._effector])
        return (self._jacp @ d.qacc + jd @ d.qvel)[:2]

    def joint_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(qa, qb, dqa, dqb)`` (n,) each: active (absolute, unwrapped) and passive
        (relative) hinge angles [rad] and rates [rad/s]."""
        d = self.data
        return (
            d.qpos[self._qa_adr].copy(),
            d.qpos[self._qb_adr].copy(),
            d.qvel[self._va_adr].copy(),
            d.qvel[self._vb_adr].copy(),
        )
