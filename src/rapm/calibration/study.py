"""Calibration on simulated machines against their truth, over seeds, and the closed
loop: the paper's experiment with the calibrated model as the controllers' model.

:func:`calibrate_machine` does one seed: the excitation log of the scenario's true
machine (:func:`.pipeline.simulated_log`), encoder-only self-calibration, and
calibration with ``points`` external measurements; each against the truth.
:func:`coverage_summary` pools the z-scores of many seeds. :func:`closed_loop` runs
APD and the ``S^+`` coordination controller (the paper's gains,
:data:`rapm.studies.reproduce.PAPER_CONTROLLERS`) on the paper's circle on the
same machines with the nominal, self-calibrated and point-calibrated models, through
:func:`rapm.experiments.batch.run_batch`, metrics after the start-up transient.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..mechanism import Mechanism, load_mechanism
from .pipeline import (
    DEFAULT_POINT_SIGMA,
    DEFAULT_POINTS,
    calibrate_log,
    simulated_log,
    simulated_points,
    truth_report,
)

CLOSED_LOOP_CONTROLLERS = ("apd", "coordination_pinv")
MODELS = ("nominal", "self", "points")


def validation_poses(mechanism: Mechanism, count: int = 200, seed: int = 99) -> np.ndarray:
    from ..check import sample_configurations

    return sample_configurations(mechanism, count, np.random.default_rng(seed), 0.2, 20.0)


def plant_refusal(plant: str, nominal_name: str, scenario, seed: int) -> str | None:
    """Why the plant ``plant`` cannot simulate the scenario's machine of ``seed`` with
    its default options (``None`` if it can): MuJoCo's explicit RK4 refuses a friction
    slope too stiff for its step, which some realistic friction draws give."""
    if plant != "mujoco":
        return None
    from ..errors import RapmError
    from ..experiments.run import make_plant

    try:
        make_plant(plant, scenario.true_mechanism(load_mechanism(nominal_name), int(seed)))
    except RapmError as exc:
        return str(exc)
    return None


def calibrate_machine(
    nominal_name: str,
    scenario,
    seed: int,
    plant: str = "rigid",
    points: int = DEFAULT_POINTS,
    point_sigma: float = DEFAULT_POINT_SIGMA,
    excitation=None,
) -> dict:
    """One simulated machine: ``{"sim", "self", "points", "report"}`` (the last a
    JSON-ready dict of both calibrations against the truth)."""
    nominal = load_mechanism(nominal_name)
    sim = simulated_log(nominal_name, scenario, seed, plant, excitation)
    val = validation_poses(nominal)
    out = {"sim": sim}
    report = {"seed": int(seed), "plant": plant, "stable": sim.stable}
    lc = calibrate_log(nominal, sim.log)
    out["self"] = lc
    report["self"] = {**lc.to_dict(), "truth": truth_report(lc, sim.truth, val)}
    if points > 0:
        pts = simulated_points(sim, points, point_sigma, seed)
        # the encoder noise estimated by the self-calibration weighs the encoder rows
        lp = calibrate_log(nominal, sim.log, pts, encoder_sigma=lc.calibration.encoder_sigma)
        out["points"] = lp
        out["point_data"] = pts
        report["points"] = {
            **lp.to_dict(),
            "point_sigma_m": point_sigma,
            "truth": truth_report(lp, sim.truth, val),
        }
    out["report"] = report
    return out


def coverage_summary(reports: list[dict], key: str) -> dict:
    """Pooled over seeds for calibration ``key`` ("self" or "points"): the fraction of
    identified combinations within 1.96 standard errors of the truth (nominal 95 %),
    the fraction of seeds whose Mahalanobis ``d^2`` is below the chi-squared 95 %
    quantile, the inconsistency before/after and the static task error."""
    from scipy.stats import chi2

    rs = [r[key] for r in reports if key in r]
    if not rs:
        return {}
    z = np.concatenate([np.asarray(r["truth"]["z"]) for r in rs])
    k = rs[0]["truth"]["rank"]
    d2 = np.array([r["truth"]["mahalanobis2"] for r in rs])
    inc0 = np.array([r["rms_inconsistency_along_log_rad"]["before"] for r in rs])
    inc1 = np.array([r["rms_inconsistency_along_log_rad"]["after"] for r in rs])
    st0 = np.array([r["truth"]["static_task_error_m"]["nominal_rms"] for r in rs])
    st1 = np.array([r["truth"]["static_task_error_m"]["calibrated_rms"] for r in rs])
    stp = [r["truth"]["static_task_error_m"].get("calibrated_rms_predicted_by_stderr") for r in rs]
    return {
        "seeds": len(rs),
        "rank": int(k),
        "coverage_95": float(np.mean(np.abs(z) < 1.959964)),
        "combinations_pooled": int(z.size),
        "rms_z": float(np.sqrt(np.mean(z * z))),
        "chi2_95_pass_fraction": float(np.mean(d2 < chi2.ppf(0.95, k))),
        "median_mahalanobis2": float(np.median(d2)),
        "chi2_dof": int(k),
        "condition_number_median": float(np.median([r["condition_number"] for r in rs])),
        "variance_factor_median": float(np.median([r["variance_factor"] for r in rs])),
        "encoder_sigma_median_rad": float(np.median([r["encoder_sigma_rad"] for r in rs])),
        "inconsistency_rms_rad": {"before": _ms(inc0), "after": _ms(inc1)},
        "inconsistency_ratio_median": float(np.median(inc0 / inc1)),
        "inconsistency_ratio_min": float(np.min(inc0 / inc1)),
        "static_task_error_rms_m": {
            "nominal": _ms(st0),
            "calibrated": _ms(st1),
            **({"predicted_by_stderr": _ms(stp)} if None not in stp else {}),
        },
    }


def _ms(x) -> dict:
    x = np.asarray(x, dtype=float)
    return {"mean": float(np.mean(x)), "std": float(np.std(x)), "max": float(np.max(x))}


def closed_loop(
    nominal_name: str,
    scenario,
    plant: str,
    model_files: dict[int, dict[str, str | None]],
    workers: int | None = None,
    progress=None,
) -> dict:
    """The paper's experiment per seed and model (``model_files[seed][model]`` a TOML
    path, ``None`` for the nominal model); returns per model and controller the
    per-seed metrics and their summary."""
    from dataclasses import replace

    from ..experiments.batch import run_batch
    from ..experiments.run import Experiment
    from ..studies.reproduce import PAPER_CONTROLLERS, STEADY_AFTER

    base = Experiment(mechanism=nominal_name, scenario=scenario, plant=plant)
    exps, keys = [], []
    for seed, files in sorted(model_files.items()):
        for model, path in files.items():
            for ctl in CLOSED_LOOP_CONTROLLERS:
                kind, opts = PAPER_CONTROLLERS[ctl]
                exps.append(
                    replace(
                        base,
                        seed=int(seed),
                        model=None if path is None else str(path),
                        controller=kind,
                        controller_options=dict(opts),
                    )
                )
                keys.append((model, ctl, int(seed)))
    mets = run_batch(exps, workers=workers, after=STEADY_AFTER, progress=progress)
    out: dict = {"window_start_s": STEADY_AFTER, "runs": len(exps)}
    for (model, ctl, seed), m in zip(keys, mets, strict=True):
        cell = out.setdefault(model, {}).setdefault(ctl, {"per_seed": {}})
        cell["per_seed"][seed] = {
            "stable": m["stable"],
            "rms_joint_error_rad": _joint_norm(m["rms_tracking_error_rad"]),
            "rms_coordination_error_rad": _joint_norm(m["rms_coordination_error_rad"]),
            "rms_task_error_m": m["rms_task_error_m"],
            "rms_encoder_inconsistency_rad": m["rms_encoder_inconsistency_rad"],
        }
    return summarise_closed_loop(out)


def summarise_closed_loop(out: dict) -> dict:
    """Add ``summary`` (mean/std/max over seeds) to every model x controller cell."""
    for model in MODELS:
        for ctl in CLOSED_LOOP_CONTROLLERS:
            cell = out.get(model, {}).get(ctl)
            if cell is None:
                continue
            ps = cell["per_seed"].values()
            cell["summary"] = {
                k: _ms([p[k] for p in ps if p[k] is not None])
                for k in (
                    "rms_joint_error_rad",
                    "rms_coordination_error_rad",
                    "rms_task_error_m",
                    "rms_encoder_inconsistency_rad",
                )
            }
            cell["summary"]["stable_fraction"] = float(np.mean([p["stable"] for p in ps]))
            ref = out.get("nominal", {}).get(ctl)
            if model != "nominal" and ref is not None:
                for k in ("rms_joint_error_rad", "rms_task_error_m"):
                    q = [
                        ref["per_seed"][sd][k] / p[k]
                        for sd, p in cell["per_seed"].items()
                        if sd in ref["per_seed"] and p[k] and ref["per_seed"][sd][k]
                    ]
                    if q:
                        cell["summary"][f"{k}_ratio_nominal_over_this"] = {
                            "median": float(np.median(q)),
                            "min": float(np.min(q)),
                        }
    return out


def merge(calibrations: list[dict], closed_loops: list[dict] | None = None) -> dict:
    """Pool the ``calibration.json`` (and ``closed_loop.json``) documents of several
    ``rapm calibrate --plant`` runs over disjoint seeds into one summary."""
    reports = [r for doc in calibrations for r in doc["per_seed"]]
    out = {
        "seeds": [r["seed"] for r in reports],
        "self": coverage_summary(reports, "self"),
        "points": coverage_summary(reports, "points"),
    }
    if closed_loops:
        cl: dict = {"window_start_s": closed_loops[0]["window_start_s"]}
        for doc in closed_loops:
            for model in MODELS:
                for ctl, cell in doc.get(model, {}).items():
                    dst = cl.setdefault(model, {}).setdefault(ctl, {"per_seed": {}})
                    dst["per_seed"].update(cell["per_seed"])
        out["closed_loop"] = summarise_closed_loop(cl)
    return out


def _joint_norm(v):
    """RMS over joints of per-joint RMS values (the RMS of all joints' errors)."""
    if v is None:
        return None
    a = np.asarray(v, dtype=float)
    return float(math.sqrt(np.mean(a * a)))


def write_model(path: Path, lc, header: str) -> None:
    from ..model.loading import dumps
    from ..results.output import atomic_write_text

    atomic_write_text(path, dumps(lc.calibration.calibrated, header=header))
