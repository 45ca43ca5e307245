"""Identification experiments on a simulated plant: excite under closed-loop control,
identify, compare with the truth, and check the identified model in tracking.

The plant (rigid or MuJoCo) is the scenario's *true* mechanism (its friction drawn
around the nominal one, :mod:`rapm.simulation.scenario`); the excitation runs under
the APD controller built on the *nominal* model; the log holds what a real machine
would give: the encoder readings (quantized if the scenario says so), the applied
torques (plus optional Gaussian torque-sensor noise), at the sample time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control.registry import make_controller
from ..mechanism import Mechanism
from ..model.layout import FC, FV
from ..simulation.loop import simulate
from ..simulation.result import metrics
from ..simulation.rigid import RigidPlant
from ..simulation.scenario import Scenario, from_spec
from ..trajectories import workspace_circle
from .differentiate import Differentiator
from .excitation import SumOfSines, default_excitation, identification_settings, named_excitation
from .friction import DEFAULT_DEADBAND, Identification
from .from_log import identify_log
from .inertial import IdentificationError, nominal_inertial
from .logs import Log, validate_log
from .results import apply_friction

PLANTS = ("rigid", "mujoco")
#: Tracking is compared after the start transient (the paper's circle starts with a
#: velocity step, whose transient friction cannot change) [s].
STEADY_AFTER = 0.3


def make_plant(kind: str, true: Mechanism):
    """A fresh plant of ``kind`` simulating the mechanism ``true``."""
    if kind == "rigid":
        return RigidPlant(true)
    if kind == "mujoco":
        from ..mujoco.plant import MujocoPlant

        return MujocoPlant(true)
    raise IdentificationError(f"unknown plant '{kind}': use one of {', '.join(PLANTS)}")


@dataclass(frozen=True)
class PlantExperiment:
    """Everything one ``rapm identify --plant`` run produced."""

    log: Log
    truth_coulomb: np.ndarray
    truth_viscous: np.ndarray
    result: Identification
    identified: Mechanism
    tracking: dict
    excitation: SumOfSines
    truth_inertial: np.ndarray | None = None
    tracking_trajectory: dict | None = None  # the circle of the tracking comparison

    def inertial_comparison(self) -> dict | None:
        """The identified inertial base parameters against the true plant's (``None``
        without ``inertial``): values, standard errors, relative errors [%] and the
        errors in standard errors (``z``)."""
        r = self.result
        if r.base is None or self.truth_inertial is None:
            return None
        truth = r.base.values(self.truth_inertial)
        err = r.inertial - truth
        return {
            "names": list(r.base.base_names),
            "truth": truth.tolist(),
            "values": r.inertial.tolist(),
            "stderr": r.inertial_stderr.tolist(),
            "error_percent": (100 * err / truth).tolist(),
            "z": (err / r.inertial_stderr).tolist(),
            "max_abs_error_percent": float(np.max(np.abs(err / truth)) * 100),
        }

    def comparison(self) -> dict:
        r = self.result
        ci_lo, ci_hi = r.interval(0.95)
        n = r.n
        err_c = r.coulomb - self.truth_coulomb
        err_v = r.viscous - self.truth_viscous
        lo_c, hi_c = ci_lo[-2 * n : -n], ci_hi[-2 * n : -n]
        lo_v, hi_v = ci_lo[-n:], ci_hi[-n:]
        inside = np.concatenate(
            [
                (lo_c <= self.truth_coulomb) & (self.truth_coulomb <= hi_c),
                (lo_v <= self.truth_viscous) & (self.truth_viscous <= hi_v),
            ]
        )
        out = {
            "truth_coulomb": self.truth_coulomb.tolist(),
            "truth_viscous": self.truth_viscous.tolist(),
            "coulomb": r.coulomb.tolist(),
            "viscous": r.viscous.tolist(),
            "coulomb_error_percent": (100 * err_c / self.truth_coulomb).tolist(),
            "viscous_error_percent": (100 * err_v / self.truth_viscous).tolist(),
            "max_abs_error_percent": float(
                np.max(
                    np.abs(np.concatenate([err_c / self.truth_coulomb, err_v / self.truth_viscous]))
                )
                * 100
            ),
            "truth_inside_95ci": inside.tolist(),
        }
        inertial = self.inertial_comparison()
        if inertial is not None:
            out["inertial_base"] = inertial
        return out


def run_plant_experiment(
    nominal: Mechanism,
    plant: str = "rigid",
    scenario: Scenario | None = None,
    seed: int = 0,
    *,
    excitation: SumOfSines | str | None = None,
    torque_noise: float = 0.0,
    inertial: bool = False,
    differentiator: Differentiator | None = None,
    compare_tracking: bool = True,
    sample_time: float = 0.002,
    deadband: float | None = None,
    torque_timing: str = "zoh",
) -> PlantExperiment:
    """Excite the true plant under APD (nominal model) along ``excitation`` (a
    :class:`SumOfSines`, or a name of :func:`named_excitation`: ``"default"`` (the
    default), ``"rich"`` to identify the inertia too; a name also sets the
    ``differentiator`` and ``deadband`` not given to :func:`identification_settings`),
    identify from the log, and (if
    ``compare_tracking``) run the coordination controller (``map="pinv"``) round the
    mechanism's own circle (:func:`rapm.trajectories.workspace_circle`: the paper's
    circle for shang2009, the same circle about ``home`` otherwise) on a fresh true
    plant with the nominal and with the identified model, returning both runs' metrics
    for ``t >= STEADY_AFTER`` (and, under
    ``whole_run``, for the whole run). A platform machine (``task = "platform"``) is
    excited along :func:`rapm.identify.platform.pose_excitation` (the only excitation
    it has so far)."""
    sc = from_spec("friction") if scenario is None else scenario
    true = sc.true_mechanism(nominal, seed)
    platform = getattr(nominal, "task", "point") == "platform"
    if platform and isinstance(excitation, str) and excitation != "default":
        from ..errors import ParameterError

        raise ParameterError(
            "excitation",
            excitation,
            "a platform machine has the default excitation only so far "
            "(rapm.identify.platform.pose_excitation)",
        )
    if platform and (excitation is None or isinstance(excitation, str)):
        from .platform_excitation import pose_excitation

        traj = pose_excitation(nominal)
        excitation = traj
    if excitation is None:
        traj = default_excitation(nominal)
    elif isinstance(excitation, str):
        traj = named_excitation(nominal, excitation)
        settings = identification_settings(excitation)
        if differentiator is None:
            differentiator = Differentiator(cutoff_hz=settings["cutoff_hz"])
        if deadband is None:
            deadband = settings["deadband"]
    else:
        traj = excitation
    if deadband is None:
        deadband = DEFAULT_DEADBAND
    ctrl = sc.wrap_controller(make_controller("apd", nominal, traj, sample_time))
    run = simulate(sc.wrap_plant(make_plant(plant, true)), ctrl, traj, nominal, sample_time)
    if not run.stable:
        raise IdentificationError(f"the excitation run failed: {run.failure}")
    tau = run.tau.copy()
    if torque_noise > 0:
        rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(4)[3])
        tau += rng.normal(scale=torque_noise, size=tau.shape)
    log = validate_log(run.t, run.qa, tau, source=f"{plant} plant excitation run")
    # the loop holds each commanded torque for one sample: zero-order-hold timing
    result = identify_log(
        nominal,
        log,
        differentiator=differentiator,
        inertial=inertial,
        deadband=deadband,
        torque_timing=torque_timing,
    )
    try:
        params = apply_friction(nominal.params, result)
    except IdentificationError:
        # inertia not realisable physically: keep the nominal inertia, use the friction
        params = apply_friction(nominal.params, result, inertia=False)
    identified = nominal.with_params(params.replace(name=f"{nominal.name}-identified"))
    tracking = {}
    if compare_tracking:
        circle = workspace_circle(nominal, sample_time)
        for label, model in (("nominal", nominal), ("identified", identified)):
            c = sc.wrap_controller(
                make_controller("coordination", model, circle, sample_time, map="pinv")
            )
            rr = simulate(sc.wrap_plant(make_plant(plant, true)), c, circle, model, sample_time)
            keys = (
                "stable",
                "rms_task_error_m",
                "max_task_error_m",
                "rms_tracking_error_rad",
                "rms_coordination_error_rad",
                "rms_torque_Nm",
            )
            model_P = None if platform else model.P  # a platform's own model (r.model_P)
            whole = metrics(rr, model_P)
            steady = metrics(rr, model_P, after=STEADY_AFTER)
            tracking[label] = {k: steady[k] for k in keys}
            tracking[label]["window_start_s"] = STEADY_AFTER
            tracking[label]["whole_run"] = {k: whole[k] for k in keys}
    if platform:
        from .platform import nominal_platform_inertial

        truth_c = np.array([c.coulomb_friction for c in true.params.chains])
        truth_v = np.array([c.viscous_friction for c in true.params.chains])
        truth_pi = nominal_platform_inertial(true)
    else:
        truth_c, truth_v = true.P[:, FC].copy(), true.P[:, FV].copy()
        truth_pi = nominal_inertial(true)
    return PlantExperiment(
        log=log,
        truth_coulomb=truth_c,
        truth_viscous=truth_v,
        result=result,
        identified=identified,
        tracking=tracking,
        excitation=traj,
        truth_inertial=truth_pi,
        tracking_trajectory=circle.settings() if compare_tracking else None,
    )
