"""A plain MuJoCo closed loop: the baseline of ``rapm bench``'s MuJoCo comparison.

What a careful MuJoCo user would write for the paper's experiment: the exported MJCF of
the true mechanism (:func:`rapm.mujoco.mjcf.compile_mechanism`, through
:class:`~rapm.mujoco.plant.MujocoPlant` for the model, the assembled initial state and
the joint addresses), then per 2 ms sample one Python call of the controller and one
``mujoco.mj_step(m, d, nstep)`` -- no Python per MuJoCo step.

Friction is rapm's law (:func:`rapm.dynamics.friction.friction_core_slope`: tanh
Coulomb, viscous, Stribeck; the rigid plant's, at the same smoothing), evaluated by
MuJoCo itself at every force evaluation (every RK4 stage) through the ``mjcb_passive``
callback, installed as a compiled ``numba.cfunc`` (MuJoCo calls the native pointer: no
Python). The callback adds ``-f(dqa)`` to ``qfrc_passive`` of each active hinge. For
the integrators that treat joint damping implicitly (``Euler``, ``implicitfast``,
``implicit``) it also sets that hinge's ``dof_damping`` to the slope ``f'(dqa)`` and
adds back the ``damping * dqa`` MuJoCo has just subtracted, so the total force is
``-f(dqa)`` and the implicit part is the linearised friction (as
:class:`~rapm.mujoco.plant.MujocoPlant` does); for ``RK4`` the damping stays 0 and the
law is exact at each stage.

The callback is global in MuJoCo; :func:`friction_callback` installs it for one
``(model, data)`` at a time (its parameters live in module buffers) and returns a
context manager that removes it.
"""

from __future__ import annotations

import contextlib
import math
import time

import numpy as np

from ..model.derived import KDFS, KFC, KFV, KIVS, chain_constants
from ..mujoco.mjcf import MjcfOptions, require_mujoco

#: Most actuated hinges the callback's buffers hold.
MAX_ACTIVE = 16

# the callback's parameters: addresses (qvel, qfrc_passive, dof_damping, n, implicit),
# the active dofs, and per active joint (F_c, F_v, F_s - F_c, 1/v_s, smoothing)
_ADDR = np.zeros(5, dtype=np.int64)
_DOF = np.zeros(MAX_ACTIVE, dtype=np.int64)
_PAR = np.zeros((MAX_ACTIVE, 5))
_CALLBACK = None


def _compile_callback():
    """The ``mjcb_passive`` callback as a numba ``cfunc`` (compiled once per process:
    it reads its buffers at addresses fixed in the code). Its imports are here: numba's
    cfunc machinery is needed only when the baseline loop is built."""
    from .._jit import JIT_ENABLED
    from ..errors import RapmError

    if not JIT_ENABLED:
        raise RapmError(
            "the plain MuJoCo loop compiles its friction callback: unset RAPM_DISABLE_JIT"
        )
    import numba
    from numba import types
    from numba.extending import intrinsic

    from ..mechanism.kernels.actuators import friction_core_slope

    def pointer(ty):
        """An intrinsic reading an int64 address as a pointer to ``ty``."""

        @intrinsic
        def ptr(typingctx, addr):
            sig = types.CPointer(ty)(types.int64)

            def codegen(context, builder, signature, args):
                return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

            return sig, codegen

        return ptr

    _ptr = pointer(types.float64)
    _iptr = pointer(types.int64)
    addr_p = _ADDR.ctypes.data
    dof_p = _DOF.ctypes.data
    par_p = _PAR.ctypes.data

    @numba.cfunc(types.void(types.voidptr, types.voidptr), nopython=True)
    def passive(m, d):
        addr = numba.carray(_iptr(addr_p), (5,))
        dof = numba.carray(_iptr(dof_p), (MAX_ACTIVE,))
        par = numba.carray(_ptr(par_p), (MAX_ACTIVE, 5))
        n = addr[3]
        top = 0
        for i in range(n):
            if dof[i] > top:
                top = dof[i]
        qvel = numba.carray(_ptr(addr[0]), (top + 1,))
        qfrc = numba.carray(_ptr(addr[1]), (top + 1,))
        damp = numba.carray(_ptr(addr[2]), (top + 1,))
        implicit = addr[4] != 0
        for i in range(n):
            j = dof[i]
            v = qvel[j]
            f, s = friction_core_slope(par[i, 0], par[i, 1], par[i, 2], par[i, 3], v, par[i, 4])
            if implicit:
                qfrc[j] += damp[j] * v - f
                damp[j] = s if s > 0.0 else 0.0
            else:
                qfrc[j] -= f

    return passive


@contextlib.contextmanager
def friction_callback(plant, smoothing: float = 1e-3):
    """Install rapm's friction law as MuJoCo's passive-force callback for the
    :class:`~rapm.mujoco.plant.MujocoPlant` ``plant`` (built with ``friction="none"``)
    while the context is open."""
    global _CALLBACK
    mujoco = require_mujoco()
    if _CALLBACK is None:
        _CALLBACK = _compile_callback()
    m, d = plant.model, plant.data
    n = plant.n
    if n > MAX_ACTIVE:
        raise ValueError(f"{n} active joints: at most {MAX_ACTIVE}")
    K = chain_constants(plant.mechanism.P)
    _ADDR[0] = d.qvel.ctypes.data
    _ADDR[1] = d.qfrc_passive.ctypes.data
    _ADDR[2] = m.dof_damping.ctypes.data
    _ADDR[3] = n
    _ADDR[4] = 0 if plant.options.integrator == "RK4" else 1
    _DOF[:n] = plant._va_adr
    for i in range(n):
        _PAR[i] = (K[i, KFC], K[i, KFV], K[i, KDFS], K[i, KIVS], smoothing)
    mujoco.set_mjcb_passive(_CALLBACK.ctypes)
    try:
        yield
    finally:
        mujoco.set_mjcb_passive(None)
        m.dof_damping[plant._va_adr] = 0.0


def make_plant(mechanism, timestep: float, integrator: str):
    """The MuJoCo model of ``mechanism`` (MJCF export, no friction in the file: the
    callback supplies it) as a :class:`~rapm.mujoco.plant.MujocoPlant`."""
    from ..mujoco.plant import MujocoPlant

    return MujocoPlant(
        mechanism, MjcfOptions(timestep=timestep, integrator=integrator), friction="none"
    )


def _angles(plant) -> np.ndarray:
    """The encoder readings (hinge angles plus the chains' encoder offsets), as
    :meth:`MujocoPlant.measure` reads them."""
    return plant.measure()


def sample_steps(plant, nstep: int, near_zero: float | None, fine: int) -> int:
    """MuJoCo steps for the next sample: ``nstep``, or with a step choice per sample
    (``near_zero`` [rad/s] given) ``fine`` if any active joint rate is below
    ``near_zero`` in magnitude at the sample's start (the friction's zero-speed layer
    ahead, where one large step misses the switch) and 1 otherwise."""
    if near_zero is None:
        return nstep
    v = plant.data.qvel[plant._va_adr]
    return fine if float(np.min(np.abs(v))) < near_zero else 1


def closed_loop(
    exp,
    timestep: float,
    integrator: str,
    plant=None,
    near_zero: float | None = None,
    fine: int = 8,
) -> dict:
    """The experiment ``exp`` (rigid-plant :class:`~rapm.experiments.run.Experiment`)
    run by the plain loop on MuJoCo at ``timestep``/``integrator``: the controller (with
    the scenario's delay and saturation, encoders quantized as the scenario says) from
    Python every sample, ``mj_step(m, d, nstep)`` between.

    With ``near_zero`` [rad/s] the steps are chosen per sample (:func:`sample_steps`:
    ``fine`` steps of ``T_s / fine`` near a joint's zero rate, else one step of ``T_s``;
    ``timestep`` is then unused).

    Returns ``{"qa": true active angles (N+1, n), "seconds": wall time of the loop,
    "stable": bool, "nstep": steps per sample (their mean with a step choice)}`` (the
    setup -- model compilation, controller -- is not timed).
    """
    from ..experiments.run import build
    from ..mechanism import load_mechanism

    mujoco = require_mujoco()
    _, _, ctl = build(exp)
    true = exp.scenario.true_mechanism(load_mechanism(exp.mechanism), exp.seed)
    if plant is None:
        plant = make_plant(true, timestep, integrator)
    Ts = exp.sample_time
    N = round((exp.duration or exp.trajectory.duration) / Ts)
    nstep = max(1, round(Ts / timestep))
    m, d = plant.model, plant.data
    qe0 = exp.trajectory.evaluate(0.0)[0]
    res = exp.scenario.encoder_resolution
    qa_true = np.full((N + 1, plant.n), np.nan)
    stable = True
    total = stepped = 0
    with friction_callback(plant):
        plant.reset(qe0, np.zeros(2))
        m.opt.timestep = Ts / nstep
        t0 = time.perf_counter()
        qa = _angles(plant)
        qa_true[0] = qa
        ctl.reset(np.round(qa / res) * res if res > 0 else qa)
        for k in range(N + 1):
            if k > 0:
                qa = _angles(plant)
                qa_true[k] = qa
            enc = np.round(qa / res) * res if res > 0 else qa
            tau = ctl.step(k, k * Ts, enc)
            if k == N:
                break
            d.ctrl[:] = tau
            ns = sample_steps(plant, nstep, near_zero, fine)
            if near_zero is not None:
                m.opt.timestep = Ts / ns
            total += ns
            stepped += 1
            mujoco.mj_step(m, d, ns)
            if not math.isfinite(d.qvel[0]):
                stable = False
                break
        seconds = time.perf_counter() - t0
    mean = total / max(stepped, 1) if near_zero is not None else nstep
    return {"qa": qa_true, "seconds": seconds, "stable": stable, "nstep": mean}


def one_sample_errors(
    ref,
    timestep: float,
    integrator: str,
    plant=None,
    near_zero: float | None = None,
    fine: int = 8,
    steps_out: list | None = None,
) -> np.ndarray:
    """As :func:`rapm.studies.accuracy.one_sample_errors`, for MuJoCo: from each
    reference state (assembled exactly, :meth:`MujocoPlant.reset`), one sample of
    ``mj_step`` under the reference's held torques, the true active angles against the
    reference's (rad, per sample). ``near_zero``, ``fine``: the per-sample step choice
    of :func:`closed_loop`; ``steps_out`` (a list), if given, receives each sample's
    number of steps."""
    mujoco = require_mujoco()
    if plant is None:
        plant = make_plant(ref.mechanism, timestep, integrator)
    Ts = ref.experiment.sample_time
    nstep = max(1, round(Ts / timestep))
    m, d = plant.model, plant.data
    N = len(ref.x) - 1
    out = np.empty(N)
    with friction_callback(plant):
        for k in range(N):
            plant.reset(ref.x[k, :2], ref.x[k, 2:])
            ns = sample_steps(plant, nstep, near_zero, fine)
            m.opt.timestep = Ts / ns
            d.ctrl[:] = ref.tau[k]
            mujoco.mj_step(m, d, ns)
            if steps_out is not None:
                steps_out.append(ns)
            qa = _angles(plant)
            dq = np.abs(np.arctan2(np.sin(qa - ref.qa[k + 1]), np.cos(qa - ref.qa[k + 1])))
            out[k] = np.max(dq)
    return out
