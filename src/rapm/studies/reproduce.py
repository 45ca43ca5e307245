"""The paper's experiment (Section IV, Figs. 3-5), reproduced in simulation.

APD (eq. 24, paper gains), the coordination controller with the literal map
``eps_e = S^T eps_a`` (eq. 8) and with ``eps_e = S^+ eps_a``, on the paper's circle
at T_s = 2 ms, on one plant drawn from a scenario and a seed. With ``ablation`` the
APD and coordination runs are repeated on the ideal plant with one realistic effect at
a time, to say which mismatch any difference comes from.

On a platform machine (task ``[px, py, phi]``, m = 3) the protocol is the same on the
machine's own circle (:func:`study_circle`: centre = the home pose, the paper's radius
0.04 m and 0.2 m/s where the workspace check accepts them, else halved), with the
orientation held at the home pose's or, with ``phi_amplitude`` [rad] > 0, swung once
per revolution; the paper's gains given as one number act as ``diag(k, k, s k)``
(:mod:`rapm.control.platform_laws`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from ..errors import ParameterError
from ..experiments.run import Experiment, run
from ..mechanism import load_mechanism
from ..simulation.result import RunResult, metrics
from ..simulation.scenario import PARTS, Scenario, only
from ..trajectories import check_trajectory, paper_circle, workspace_circle
from .fair import match_peak_torque
from .internal_torque import rms_internal_torque

#: The three controllers of the reproduction: name -> (kind, options).
PAPER_CONTROLLERS = {
    "apd": ("apd", {"Kp": 35000.0, "Kv": 300.0}),
    "coordination_transpose": (
        "coordination",
        {"R": 30.0, "P": 100.0, "Kd": 210.0, "map": "transpose"},
    ),
    "coordination_pinv": ("coordination", {"R": 30.0, "P": 100.0, "Kd": 210.0, "map": "pinv"}),
}

#: Metrics are also reported after the start-up transient of the velocity step [s].
STEADY_AFTER = 0.3


def _metrics(r, model, P, after: float = 0.0) -> dict:
    """The run's metrics; on a platform (whose metrics carry no internal torque) with
    ``rms_internal_torque_Nm`` from the mechanism interface (:mod:`.internal_torque`)."""
    m = metrics(r, P, after=after)
    if model.task_dim == 3 and m.get("rms_internal_torque_Nm") is None and r.stable:
        m["rms_internal_torque_Nm"] = rms_internal_torque(model, r, after)
    return m


def nominal_table(model):
    """The packed point-machine parameters the metrics' internal torque reads
    (``model.P``), or None on a platform (whose internal torque is not wired)."""
    return model.P if model.task_dim == 2 else None


def study_circle(model, sample_time: float = 0.002, ramp: float = 0.0, phi_amplitude=0.0):
    """The circle of the reproduction on ``model``: the paper's circle (:func:`paper_circle`,
    whatever the point machine, as always) or, on a platform, the machine's own
    (:func:`rapm.trajectories.workspace_circle`: centre = home [px, py, phi], r = 0.04 m
    at 0.2 m/s, halved until the workspace check passes), starting with the speed
    ``ramp`` [s] (0: the printed velocity step), its angle swinging by
    ``phi_amplitude`` [rad] once per revolution (0: held). A swing on a point machine
    is refused naming ``phi_amplitude``; a swing the workspace check refuses raises
    its :class:`~rapm.errors.TrajectoryError`."""
    a = phi_amplitude
    if isinstance(a, bool) or not isinstance(a, (int, float)) or not 0 <= a < math.pi:
        raise ParameterError("phi_amplitude", a, "must be a number in [0, pi) [rad]")
    if model.task_dim == 2:
        if a:
            raise ParameterError(
                "phi_amplitude",
                a,
                f"is a platform's orientation swing; mechanism '{model.name}' is a point "
                "machine (no orientation): leave it at 0",
            )
        return paper_circle(ramp=ramp)
    c = workspace_circle(model, sample_time)
    if ramp or a:
        c = replace(c, ramp=float(ramp), phi_amplitude=float(a))
        check_trajectory(model, c, sample_time)
    return c


@dataclass
class Reproduction:
    experiment: dict
    runs: dict[str, RunResult]
    metrics: dict[str, dict]
    steady: dict[str, dict]
    ablation: dict[str, dict[str, dict]] = field(default_factory=dict)


def reproduce(
    scenario: Scenario,
    plant: str = "rigid",
    seed: int = 0,
    sample_time: float = 0.002,
    mechanism: str = "shang2009",
    ablation: bool = True,
    substeps: int | None = None,
    progress=None,
    ramp: float = 0.0,
    fair: bool = False,
    phi_amplitude: float = 0.0,
) -> Reproduction:
    """``ramp`` [s] > 0 starts the circle smoothly instead of with the printed velocity
    step (see :class:`rapm.trajectories.Circle`). With ``fair``, a fourth run,
    ``coordination_pinv_fair``, applies the paper's fairness rule (see :func:`fair_scale`).
    ``mechanism`` may be a platform (the circle: :func:`study_circle`, its angle swung
    by ``phi_amplitude`` [rad])."""
    model = load_mechanism(mechanism, task="any")
    traj = study_circle(model, sample_time, ramp, phi_amplitude)
    P = nominal_table(model)
    base = Experiment(
        mechanism=mechanism,
        trajectory=traj,
        scenario=scenario,
        seed=seed,
        sample_time=sample_time,
        plant=plant,
        substeps=substeps,
    )
    runs, mets, steady = {}, {}, {}
    for name, (kind, opts) in PAPER_CONTROLLERS.items():
        exp = replace(base, controller=kind, controller_options=dict(opts))
        r = run(exp, model, progress=progress)
        r.controller = name
        runs[name] = r
        mets[name] = _metrics(r, model, P)
        steady[name] = _metrics(r, model, P, after=STEADY_AFTER)
    controllers = {k: {"kind": v[0], **v[1]} for k, v in PAPER_CONTROLLERS.items()}
    if fair:
        peak = max(mets["apd"]["peak_torque_Nm"])
        scale, opts = fair_scale(base, model, peak)
        exp = replace(base, controller="coordination", controller_options=opts)
        r = run(exp, model, progress=progress)
        r.controller = "coordination_pinv_fair"
        runs[r.controller] = r
        mets[r.controller] = _metrics(r, model, P)
        steady[r.controller] = _metrics(r, model, P, after=STEADY_AFTER)
        controllers[r.controller] = {
            "kind": "coordination",
            **opts,
            "gain_scale": scale,
            "rule": "peak torque <= APD's peak torque",
        }
    settings = base.settings()
    settings.pop("controller")
    settings.pop("controller_options")
    settings["controllers"] = controllers
    settings["steady_state_after_s"] = STEADY_AFTER
    out = Reproduction(settings, runs, mets, steady)
    if ablation:
        for part in ("ideal", *PARTS):
            sc = Scenario() if part == "ideal" else only(part)
            out.ablation[part] = {}
            for name, (kind, opts) in PAPER_CONTROLLERS.items():
                exp = replace(base, controller=kind, controller_options=dict(opts), scenario=sc)
                out.ablation[part][name] = metrics(run(exp, model, progress=progress), P)
    return out


def fair_scale(base: Experiment, model, peak_limit: float, iterations: int = 14):
    """The paper's fairness rule, made explicit: the largest ``s`` in (0, 1] such that the
    coordination controller (``S^+`` map, R = 30) with gains ``P s`` and ``Kd s`` stays
    stable with a whole-run peak torque no larger than ``peak_limit`` [N m] (APD's), found
    by bisection on the same plant draw (:func:`.fair.match_peak_torque`). Returns
    ``(s, options)``."""
    kind, opts = PAPER_CONTROLLERS["coordination_pinv"]
    exp = replace(base, controller=kind, controller_options=dict(opts))
    return match_peak_torque(exp, ("P", "Kd"), peak_limit, model, iterations)


#: The figures of merit summarised over seeds (mean over joints where per joint).
SEED_METRICS = (
    ("rms_tracking_error_rad", 1e3, "RMS e_a (10⁻³ rad)"),
    ("rms_coordination_error_rad", 1e3, "RMS ε_a (10⁻³ rad)"),
    ("rms_task_error_m", 1e3, "RMS task error (mm)"),
    ("max_task_error_m", 1e3, "max task error (mm)"),
    ("peak_torque_Nm", 1.0, "peak τ (N·m)"),
    ("control_energy", 1.0, "∫τᵀτ dt"),
)
#: A platform's too: the orientation error [rad] (the task errors are the position's).
PLATFORM_SEED_METRICS = (
    ("rms_orientation_error_rad", 1e3, "RMS orientation error (10⁻³ rad)"),
    ("max_orientation_error_rad", 1e3, "max orientation error (10⁻³ rad)"),
)


def seed_metrics(platform: bool) -> tuple:
    return SEED_METRICS + (PLATFORM_SEED_METRICS if platform else ())


def _scalar(m, key):
    v = m[key]
    if v is None:
        return float("nan")
    return (
        float(max(v))
        if key == "peak_torque_Nm"
        else float(sum(v) / len(v))
        if isinstance(v, list)
        else float(v)
    )


def seed_study(
    scenario: Scenario,
    seeds: int,
    plant: str = "rigid",
    sample_time: float = 0.002,
    mechanism: str = "shang2009",
    after: float = STEADY_AFTER,
    progress=None,
    ramp: float = 0.0,
    phi_amplitude: float = 0.0,
) -> dict:
    """The three paper controllers on ``seeds`` plant draws (seeds 0..seeds-1): per
    controller and figure of merit, the mean, standard deviation, and how often each
    coordination variant beats APD on the same draw (over ``t >= after``); on a
    platform on :func:`study_circle`, with the orientation errors too."""
    model = load_mechanism(mechanism, task="any")
    P = nominal_table(model)
    base = Experiment(
        mechanism=mechanism,
        trajectory=study_circle(model, sample_time, ramp, phi_amplitude),
        scenario=scenario,
        sample_time=sample_time,
        plant=plant,
    )
    per = {name: [] for name in PAPER_CONTROLLERS}
    for seed in range(seeds):
        for name, (kind, opts) in PAPER_CONTROLLERS.items():
            exp = replace(base, controller=kind, controller_options=dict(opts), seed=seed)
            per[name].append(metrics(run(exp, model), P, after=after))
            if progress is not None:
                progress(1)
    out = {"seeds": seeds, "window_start_s": after, "controllers": {}}
    for name, ms in per.items():
        stable = [m["stable"] for m in ms]
        row = {"stable_fraction": sum(stable) / len(ms)}
        for key, _, _ in seed_metrics(model.task_dim == 3):
            vals = [_scalar(m, key) for m, s in zip(ms, stable, strict=True) if s]
            row[key] = {
                "mean": sum(vals) / len(vals) if vals else None,
                "std": (sum((v - sum(vals) / len(vals)) ** 2 for v in vals) / max(len(vals) - 1, 1))
                ** 0.5
                if vals
                else None,
            }
            if name != "apd":
                wins = [
                    _scalar(m, key) < _scalar(a, key)
                    for m, a in zip(ms, per["apd"], strict=True)
                    if m["stable"] and a["stable"]
                ]
                row[key]["better_than_apd_fraction"] = (sum(wins) / len(wins)) if wins else None
        out["controllers"][name] = row
    return out


def seed_table(study: dict) -> str:
    names = list(study["controllers"])
    rows = [
        f"Over {study['seeds']} seeds (t ≥ {study['window_start_s']} s): mean ± std over "
        "stable runs; in brackets, the fraction of seeds where the controller beats APD on "
        "the same plant draw.",
        "",
        "| figure | " + " | ".join(names) + " |",
        "|---|" + "---|" * len(names),
        "| stable runs | "
        + " | ".join(f"{100 * study['controllers'][n]['stable_fraction']:.0f} %" for n in names)
        + " |",
    ]
    first = next(iter(study["controllers"].values()), {})
    for key, scale, label in seed_metrics("rms_orientation_error_rad" in first):
        cells = []
        for n in names:
            c = study["controllers"][n][key]
            if c["mean"] is None:
                cells.append("—")
                continue
            cell = f"{scale * c['mean']:.3f} ± {scale * c['std']:.3f}"
            if c.get("better_than_apd_fraction") is not None:
                cell += f" [{100 * c['better_than_apd_fraction']:.0f} %]"
            cells.append(cell)
        rows.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(rows)
