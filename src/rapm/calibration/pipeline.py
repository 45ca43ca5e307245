"""From a log (and points) to a calibrated mechanism; and the same on a simulated
machine whose truth is known.

:func:`calibrate_log` selects the poses (:func:`.data.select_poses`), checks them,
fits (:func:`.estimate.calibrate`) and evaluates the inconsistency along the whole
log before and after. :func:`simulated_log` runs the calibration excitation
(:func:`.design.calibration_excitation`) under APD on the nominal model on the
scenario's true machine (rigid or MuJoCo plant) and returns what a real machine's
log would hold, with the truth beside it; :func:`simulated_points` adds an external
instrument's measurements of the true end-effector position with Gaussian noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..mechanism import Mechanism
from . import geometry as geo
from .data import (
    DEFAULT_MIN_STEP,
    CalibrationDataError,
    EncoderLog,
    check_point_frame,
    check_poses,
    select_poses,
)
from .estimate import Calibration, Points, calibrate, combination_errors
from .residuals import block_diagonal, derivatives, point_jacobian, solve_poses

#: Standard uncertainty of the simulated external instrument per coordinate [m]
#: (an estimate: a laser tracker at 1-2 m, or a good camera system).
DEFAULT_POINT_SIGMA = 20e-6
DEFAULT_POINTS = 10


@dataclass
class LogCalibration:
    """A :class:`Calibration` with the log it came from and the per-sample
    inconsistency norms [rad] before and after along the whole log."""

    calibration: Calibration
    log: EncoderLog
    poses: np.ndarray  # indices of the log samples used as poses
    inconsistency_before: np.ndarray  # (N,)
    inconsistency_after: np.ndarray  # (N,)

    def to_dict(self) -> dict:
        d = self.calibration.to_dict()
        d["log"] = self.log.source
        d["log_samples"] = int(self.log.t.size)
        d["rms_inconsistency_along_log_rad"] = {
            "before": float(np.sqrt(np.mean(self.inconsistency_before**2))),
            "after": float(np.sqrt(np.mean(self.inconsistency_after**2))),
        }
        return d


def min_poses(n: int, points: int = 0) -> int:
    """The fewest poses accepted: three residuals per identifiable combination."""
    p = 5 * n - (4 if points < 2 else 0)
    return max(10, int(np.ceil(3 * p / max(n - 2, 1))))


def inconsistency_norms(mechanism: Mechanism, qa: np.ndarray) -> np.ndarray:
    """``|qa_k - IK(FK(qa_k))|`` (N,) [rad] along a log (NaN where the FK fails)."""
    _, r, status = solve_poses(np.asarray(mechanism.P), qa)
    out = np.linalg.norm(r, axis=1)
    out[status != 0] = np.nan
    return out


def calibrate_log(
    mechanism: Mechanism,
    log: EncoderLog,
    points: Points | None = None,
    min_step: float = DEFAULT_MIN_STEP,
    encoder_sigma: float | None = None,
) -> LogCalibration:
    """Calibrate ``mechanism`` from ``log`` (and ``points``, indexed by log row)."""
    if log.n != mechanism.n:
        raise CalibrationDataError(
            f"{log.source}: {log.n} encoder columns, the mechanism '{mechanism.name}' has "
            f"{mechanism.n} chains"
        )
    if mechanism.n < 3 and points is None:
        raise CalibrationDataError(
            f"{log.source}: '{mechanism.name}' has n = {mechanism.n} encoders for 2 degrees "
            "of freedom, so its readings carry no inconsistency: give --points"
        )
    keep = () if points is None else points.index
    idx = select_poses(log.qa, min_step, keep)
    npts = 0 if points is None else len(points)
    check_poses(mechanism, log, idx, min_poses(mechanism.n, npts))
    if points is not None:  # a frame or unit mistake, before it is "explained" by the fit
        check_point_frame(mechanism, log, points)
    pts = None
    if points is not None:
        pts = Points(np.searchsorted(idx, points.index), points.xy, points.sigma)
    cal = calibrate(mechanism.params, log.qa[idx], pts, encoder_sigma)
    return LogCalibration(
        calibration=cal,
        log=log,
        poses=idx,
        inconsistency_before=inconsistency_norms(mechanism, log.qa),
        inconsistency_after=inconsistency_norms(Mechanism(cal.calibrated), log.qa),
    )


# ------------------------------------------------------------------ simulated machine
@dataclass
class SimulatedLog:
    log: EncoderLog
    tau: np.ndarray
    qe_true: np.ndarray  # (N, 2) true end-effector positions [m]
    truth: Mechanism
    excitation: object
    stable: bool


def simulated_log(
    nominal_name: str, scenario, seed: int, plant: str = "rigid", excitation=None
) -> SimulatedLog:
    """Run the calibration excitation under APD (the paper's gains) on the scenario's
    true machine of ``seed``; the log holds the (scenario-quantized) encoder readings."""
    from ..experiments.run import Experiment, run
    from ..mechanism import load_mechanism
    from ..studies.reproduce import PAPER_CONTROLLERS
    from .design import calibration_excitation

    nominal = load_mechanism(nominal_name)
    traj = calibration_excitation(nominal) if excitation is None else excitation
    kind, opts = PAPER_CONTROLLERS["apd"]
    exp = Experiment(
        mechanism=nominal_name,
        trajectory=traj,
        controller=kind,
        controller_options=dict(opts),
        scenario=scenario,
        seed=int(seed),
        plant=plant,
    )
    r = run(exp)
    truth = scenario.true_mechanism(nominal, int(seed))
    return SimulatedLog(
        log=EncoderLog(r.t.copy(), r.qa.copy(), f"<simulated {plant}, seed {seed}>"),
        tau=r.tau.copy(),
        qe_true=r.qe.copy(),
        truth=truth,
        excitation=traj,
        stable=bool(r.stable),
    )


def simulated_points(
    sim: SimulatedLog, count: int = DEFAULT_POINTS, sigma: float = DEFAULT_POINT_SIGMA, seed=0
) -> Points:
    """``count`` measurements of the true end-effector position, evenly spread in time
    over the excitation's first period after its ramp (a periodic motion repeats its
    poses: points a period apart would coincide), with N(0, sigma) noise per
    coordinate."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 15]))
    t = sim.log.t
    t0 = getattr(sim.excitation, "ramp", 0.0)
    span = getattr(sim.excitation, "period", t[-1] - t0)
    start = int(np.searchsorted(t, t0))
    stop = min(int(np.searchsorted(t, t0 + span)), t.size)
    grid = np.linspace(start, stop, int(count), endpoint=False)
    idx = np.unique(grid.round().astype(int).clip(0, t.size - 1))
    xy = sim.qe_true[idx] + rng.normal(0.0, sigma, (idx.size, 2))
    return Points(idx, xy, np.full(idx.size, float(sigma)))


def static_task_error(model: Mechanism, truth: Mechanism, qe: np.ndarray) -> np.ndarray:
    """``|FK_model(IK_truth(qe_k)) - qe_k|`` (N,) [m]: where the model puts the end
    effector from exact encoder readings of the true machine at ``qe``."""
    qa = np.array([truth.inverse_kinematics(q) for q in qe])
    est, _, status = solve_poses(np.asarray(model.P), qa)
    e = np.linalg.norm(est - qe, axis=1)
    e[status != 0] = np.nan
    return e


def truth_report(lc: LogCalibration, truth: Mechanism, validation_qe: np.ndarray) -> dict:
    """The calibration against the known truth: combination errors and z-scores,
    parameter errors (after the gauge alignment when there are no points) and the
    static task error of the nominal and calibrated model on ``validation_qe``."""
    cal = lc.calibration
    ce = combination_errors(cal, truth.params)
    nominal = Mechanism(cal.nominal)
    calibrated = Mechanism(cal.calibrated)
    e0 = static_task_error(nominal, truth, validation_qe)
    e1 = static_task_error(calibrated, truth, validation_qe)
    # what the standard errors predict for it (the gauge part excluded: it has none)
    S, d = derivatives(np.asarray(calibrated.P), validation_qe)
    G = point_jacobian(S, block_diagonal(d))
    pred = float(np.sqrt(np.mean(np.einsum("kap,pq,kaq->k", G, cal.cov, G))))
    nm = geo.names(cal.nominal.n)
    return {
        **ce,
        "names": nm,
        "true_parameters": geo.vector(truth.params).tolist(),
        "coverage_95": float(np.mean(np.abs(ce["z"]) < 1.959964)),
        "static_task_error_m": {
            "nominal_rms": float(np.sqrt(np.nanmean(e0**2))),
            "calibrated_rms": float(np.sqrt(np.nanmean(e1**2))),
            "nominal_max": float(np.nanmax(e0)),
            "calibrated_max": float(np.nanmax(e1)),
            "calibrated_rms_predicted_by_stderr": pred,
        },
    }
