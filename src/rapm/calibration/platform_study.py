"""Platform calibration on a simulated machine: the scenario's true machine tracks a
pose excitation under APD, its readings calibrate the model (encoders alone and with
simulated pose measurements), and the result is compared with the truth
(docs/calibration.md, section 6.2)."""

from __future__ import annotations

import numpy as np

from .estimate import CalibrationError
from .platform import PosePoints, solve_poses
from .platform_log import calibrate_platform_log

#: The simulated instrument's angle uncertainty is ``point_sigma / PLATFORM_MARKER_SPAN
#: L`` [rad]: two markers on the platform ``L`` apart (the characteristic length), each
#: measured to ``point_sigma`` -- an estimate of a camera or tracker set-up.
PLATFORM_MARKER_SPAN = 1.0


def platform_calibration_excitation(mechanism, periods: int = 2):
    """A pose sum of sines about ``home`` (harmonics 1, 2, 3 of 0.4 Hz in x, y and phi,
    1 s fade-in, ``periods`` periods): position amplitudes ``1.25 L`` and angle amplitudes
    0.3 rad for the first harmonic (``L`` the characteristic length; 2.5 x the
    identification excitation's), halved until it stays inside the workspace margins.
    The platform must turn as well as move for every combination to be determined above
    the rank tolerance (docs/calibration.md, section 6)."""
    from ..errors import TrajectoryError
    from ..identify.platform_excitation import PoseSumOfSines, check_pose_excitation

    L = mechanism.characteristic_length()
    base = PoseSumOfSines(center=tuple(float(v) for v in mechanism.home))
    s = 1.25 * L / base.amplitude_x[0]
    for _ in range(6):
        traj = PoseSumOfSines(
            center=base.center,
            amplitude_x=tuple(a * s for a in base.amplitude_x),
            amplitude_y=tuple(a * s for a in base.amplitude_y),
            amplitude_phi=tuple(2.0 * a for a in base.amplitude_phi),
            duration=base.ramp + int(periods) / base.f0,
        )
        try:
            check_pose_excitation(mechanism, traj)
            return traj
        except TrajectoryError:
            s *= 0.5
    check_pose_excitation(mechanism, traj)
    return traj


def simulated_platform_study(
    nominal_name: str,
    scenario,
    seed: int,
    periods: int = 2,
    point_count: int = 10,
    point_sigma: float = 20e-6,
    validation: int = 20,
) -> dict:
    """One simulated platform machine: the scenario's true machine of ``seed`` tracks
    :func:`platform_calibration_excitation` under APD (nominal model, rigid plant); its
    logged readings calibrate the model, from the encoders alone and with
    ``point_count`` simulated pose measurements (positions to ``point_sigma`` [m], angles
    to ``point_sigma / L`` [rad], :data:`PLATFORM_MARKER_SPAN`) over the first period.
    Returns the two :class:`PlatformLogCalibration` and the truth report: the static
    pose error ``FK_model(IK_truth(q)) - q`` of the nominal and calibrated models at
    ``validation`` seeded held-out poses (with points; from the encoders alone the
    calibrated model is the truth up to the gauge, so only the inconsistency is
    comparable)."""
    from ..experiments.run import Experiment, run
    from ..mechanism import load_mechanism
    from ..studies.reproduce import PAPER_CONTROLLERS
    from .data import EncoderLog

    nominal = load_mechanism(nominal_name, task="any")
    traj = platform_calibration_excitation(nominal, periods)
    kind, opts = PAPER_CONTROLLERS["apd"]
    exp = Experiment(
        mechanism=nominal_name,
        trajectory=traj,
        controller=kind,
        controller_options=dict(opts),
        scenario=scenario,
        seed=int(seed),
        plant="rigid",
    )
    r = run(exp)
    if not r.stable:
        raise CalibrationError(f"the calibration excitation run failed: {r.failure}")
    truth = scenario.true_mechanism(nominal, int(seed))
    log = EncoderLog(r.t.copy(), r.qa.copy(), f"<simulated rigid, seed {seed}>")
    self_cal = calibrate_platform_log(nominal, log)
    out = {"self": self_cal, "points": None, "truth": truth, "excitation": traj}
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 15]))
    span = np.array([0.5 * traj.amplitude_x[0], 0.5 * traj.amplitude_x[0], traj.amplitude_phi[0]])
    H = []
    while len(H) < validation:
        q = nominal.home + rng.uniform(-1.0, 1.0, 3) * span
        if nominal.in_workspace(q, 0.2, 20.0) and truth.in_workspace(q, 0.2, 20.0):
            H.append(q)
    H = np.array(H)
    qaH = np.array([truth.inverse_kinematics(q) for q in H])

    def static(params):
        qe, _ = solve_poses(params, qaH, H)
        e = qe - H
        e[:, 2] = np.arctan2(np.sin(e[:, 2]), np.cos(e[:, 2]))
        return {
            "position_rms_m": float(np.sqrt(np.mean(np.sum(e[:, :2] ** 2, axis=1)))),
            "angle_rms_rad": float(np.sqrt(np.mean(e[:, 2] ** 2))),
        }

    report = {
        "held_out_poses": int(validation),
        "nominal": static(nominal.params),
        "self_inconsistency_rms": {
            "nominal": float(np.sqrt(np.mean(solve_poses(nominal.params, qaH, H)[1] ** 2))),
            "calibrated": float(
                np.sqrt(np.mean(solve_poses(self_cal.calibration.calibrated, qaH, H)[1] ** 2))
            ),
        },
    }
    if point_count:
        t0 = traj.ramp
        k = np.unique(
            np.linspace(
                int(np.searchsorted(r.t, t0)),
                int(np.searchsorted(r.t, t0 + traj.period)),
                int(point_count),
                endpoint=False,
            )
            .round()
            .astype(int)
        )
        sphi = point_sigma / (PLATFORM_MARKER_SPAN * nominal.characteristic_length())
        sig = np.tile([point_sigma, point_sigma, sphi], (k.size, 1))
        pose = r.qe[k] + rng.normal(size=(k.size, 3)) * sig
        pts = PosePoints(k, pose, sig)
        pc = calibrate_platform_log(nominal, log, points=pts)
        out["points"] = pc
        report["points_calibrated"] = static(pc.calibration.calibrated)
        report["point_sigma_m"] = float(point_sigma)
        report["point_sigma_rad"] = float(sphi)
        report["points"] = int(k.size)
    report["truth_model"] = static(truth.params)  # the measure's zero: ~1e-15
    out["report"] = report
    return out
