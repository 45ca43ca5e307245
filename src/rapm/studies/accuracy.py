"""The plant integrators' accuracy contract: errors against a converged reference.

A closed-loop run feeds the plant's state back through the encoders, so an integrator
error is measured two ways along the same experiment:

* **one-sample (open-loop) error** (what the contract uses): the reference run (RK4
  with :data:`REFERENCE_SUBSTEPS` substeps per sample) gives the true states ``x_k`` and
  the torques ``tau_k`` actually held over each sample; the integrator under test
  advances ``x_k`` under ``tau_k`` for one sample, and its active angles ``qa`` (by
  inverse kinematics of the true mechanism, not the quantized reading) are compared
  with the reference's ``qa`` at ``k + 1``. This is the integrator's own error per
  sample, independent of what the controller does with it.
* **closed-loop error**: the whole experiment re-run with the integrator under test,
  and its true ``qa`` series compared with the reference run's, sample by sample. With
  quantized encoders any state difference can flip an encoder count and the runs then
  follow slightly different, equally valid paths (a count is 4.8e-5 rad at 17 bits), so
  this measures the feedback as much as the integrator; it is reported with the
  scenario's encoders and with exact ones.

Angles in rad, the maximum over samples and joints.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..experiments.run import Experiment, build
from ..mechanism import load_mechanism
from ..mechanism.kernels.point import inverse_kinematics
from ..simulation.loop import simulate
from ..simulation.rigid import RigidPlant

#: RK4 substeps per sample of the converged reference (10 us at T_s = 2 ms).
REFERENCE_SUBSTEPS = 200

#: The contract: the default integrator's one-sample error bound [rad] (a 17-bit
#: encoder's step is 4.8e-5 rad).
CONTRACT_RAD = 1e-6

#: What each integrator states, at its default substeps
#: (:data:`rapm.simulation.rigid.INTEGRATOR_SUBSTEPS`) on the paper run (realistic
#: scenario, seed 0, APD and coordination "pinv", friction on): upper bounds [rad] of the
#: max |delta qa| against the reference, ``(one-sample, closed loop with exact
#: encoders)``. Measured values (docs/performance.md) are about half of these or less;
#: tests/test_integrators.py checks them. ``semi_implicit`` is first order: its bound
#: says why it is not a default.
CONTRACT = {
    "rk4": (1e-6, 3e-6),
    "dopri5": (1e-7, 5e-7),  # closed loop 2.3e-7 measured with encoder offsets drawn
    "bs3": (5e-8, 1e-7),
    "semi_implicit": (1e-4, 1e-3),
}


@dataclass
class Reference:
    """A reference run: the true mechanism, its states ``x`` (N+1, 4), the held torques
    ``tau`` (N+1, n) and the true active angles ``qa`` (N+1, n)."""

    experiment: Experiment
    mechanism: object
    x: np.ndarray
    tau: np.ndarray
    qa: np.ndarray


def true_angles(P, qe) -> np.ndarray:
    """``qa`` (N, n) [rad] of the states' positions ``qe`` (N, 2) [m] (inverse kinematics)."""
    return np.array([inverse_kinematics(P, np.ascontiguousarray(p))[0] for p in qe])


def _run(exp: Experiment, integrator: str, substeps: int, encoders: bool = True, kernel=None):
    """``exp`` on the rigid plant with ``integrator``/``substeps`` (the Python loop, which
    runs every integrator; ``kernel`` replaces the plant's integrator kernel, same
    signature): ``(true mechanism, RunResult)``."""
    if not encoders:
        exp = replace(exp, scenario=replace(exp.scenario, encoder_resolution=0.0))
    nominal, _, ctl = build(exp)
    true = exp.scenario.true_mechanism(load_mechanism(exp.mechanism), exp.seed)
    rigid = RigidPlant(true, substeps=substeps, integrator=integrator)
    if kernel is not None:
        rigid.kernel = kernel
    plant = exp.scenario.wrap_plant(rigid)
    r = simulate(
        plant,
        ctl,
        exp.trajectory,
        nominal,
        exp.sample_time,
        exp.duration,
        exp.max_task_error,
    )
    return true, r


def reference(exp: Experiment, substeps: int = REFERENCE_SUBSTEPS, encoders=True) -> Reference:
    """The converged reference run of ``exp`` (RK4, ``substeps`` per sample)."""
    true, r = _run(exp, "rk4", substeps, encoders)
    if not r.stable:
        raise RuntimeError(f"the reference run is not stable: {r.failure}")
    x = np.hstack([r.qe, r.dqe])
    return Reference(exp, true, x, r.tau, true_angles(true.P, r.qe))


def one_sample_errors(ref: Reference, integrator: str, substeps: int, kernel=None) -> np.ndarray:
    """Per sample ``k`` (N,): max over joints of ``|qa(step(x_k, tau_k)) - qa_ref(k+1)|``
    [rad], ``step`` one sample of the plant with ``integrator`` and ``substeps``
    (``kernel``: another kernel of that signature)."""
    plant = RigidPlant(ref.mechanism, substeps=substeps, integrator=integrator)
    if kernel is not None:
        plant.kernel = kernel
    P, me = ref.mechanism.P, ref.mechanism.me
    Ts = ref.experiment.sample_time
    N = len(ref.x) - 1
    out = np.empty(N)
    for k in range(N):
        xn, st = plant.kernel(P, me, ref.x[k], ref.tau[k], Ts, substeps, True, plant.smoothing)
        qa = inverse_kinematics(P, xn[:2])[0] if st < 0 else np.full(ref.qa.shape[1], np.nan)
        out[k] = np.max(np.abs(qa - ref.qa[k + 1]))
    return out


def closed_loop_error(
    ref: Reference, integrator: str, substeps: int, encoders=True, kernel=None
) -> float:
    """Max over samples and joints of ``|qa - qa_ref|`` [rad] of the whole run with
    ``integrator``/``substeps`` against the reference run ``ref`` (which must have been
    made with the same ``encoders`` setting); ``inf`` if the run failed."""
    true, r = _run(ref.experiment, integrator, substeps, encoders, kernel)
    if not r.stable or len(r.qe) != len(ref.x):
        return float("inf")
    return float(np.max(np.abs(true_angles(true.P, r.qe) - ref.qa)))
