"""The fault study behind ``rapm faults``: thresholds from fault-free runs, detection
delays and false alarms over seeds, the fault campaign on the paper's circle, and the
map of where the machine stays controllable with one actuator lost.

All functions are pure (no printing, no files); each run is the Python loop
(:func:`rapm.simulation.loop.simulate`) with the law wrapped in
:class:`rapm.faults.FaultTolerant` inside the scenario's delay and saturation.

How thresholds are chosen (:func:`calibrate`): ``seeds`` fault-free realistic runs with
the detectors disarmed give, per run, the peak of each detection statistic after the
arming time; each threshold is ``margin`` x the largest of those peaks (the 100 %
quantile of the per-run peaks, times 1.5 by default). The false-alarm rate is then
measured on ``seeds`` *other* seeds (held out), with those thresholds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from ..control.registry import make_controller
from ..experiments.run import Experiment
from ..faults import Fault, FaultTolerant, Thresholds
from ..faults.tolerant import DEFAULT_MAX_CONDITION
from ..mechanism import Mechanism, load_mechanism
from ..simulation.loop import simulate
from ..simulation.result import RunResult, metrics
from ..simulation.rigid import RigidPlant
from ..simulation.scenario import REALISTIC, Scenario
from ..trajectories import Circle, Trajectory, check_trajectory, paper_circle, workspace_circle

#: Disarmed detectors (calibration runs): thresholds no statistic reaches.
_DISARMED = dict(encoder=1e9, encoder_rate=1e9, momentum=1e9)


def _platform(model) -> bool:
    return getattr(model, "task", "point") == "platform"


def _model_P(model):
    """The point machine's packed ``P`` for the metrics (None on a platform)."""
    return None if _platform(model) else model.P


def study_trajectory(model: Mechanism) -> Trajectory:
    """The paper's circle for shang2009; elsewhere the same circle (r = 0.04 m, 0.2 m/s)
    about the mechanism's home point; on a platform the circle of
    :func:`rapm.trajectories.workspace_circle` (about ``home``, ``phi`` held at
    ``home[2]``, the radius halved until the path passes the workspace check)."""
    if model.name == "shang2009":
        return paper_circle()
    if _platform(model):
        return workspace_circle(model)
    return Circle(center=tuple(float(v) for v in model.home))


def reconfiguration_capacity(model) -> dict:
    """What the reconfiguration can still do after one actuator is lost, from n and m
    alone (the measured side, the conditioning along the path, is
    :func:`circle_conditioning`): ``redundancy_left = n - 1 - m`` and a ``verdict`` --

    * ``"redundant"`` (``n - 1 > m``): the healthy drives still outnumber the task
      coordinates; the task force is distributed by minimum norm and a preload (an
      internal force) is still possible;
    * ``"square"`` (``n - 1 = m``, e.g. a 4-RRR platform or shang2009): ``S_H`` is square,
      so the distribution ``tau_H = S_H^-T F`` is unique -- no freedom left for a preload
      or for minimising torques -- and the reduced machine is singular where ``S_H`` is,
      closer to the path than the full machine's singular set;
    * ``"under-actuated"`` (``n - 1 < m``, e.g. a 3-RRR platform): the remaining drives
      cannot hold every task coordinate: the fault-tolerant controller stops safely.
    """
    n, m = model.n, getattr(model, "task_dim", 2)
    left = n - 1 - m
    if left > 0:
        verdict, text = (
            "redundant",
            (
                f"n - 1 = {n - 1} > m = {m}: {left} degree(s) of redundancy left; the task force "
                "is redistributed by minimum norm and a preload is still possible"
            ),
        )
    elif left == 0:
        verdict, text = (
            "square",
            (
                f"n - 1 = m = {m}: no redundancy left. S_H is square, so the distribution "
                "tau_H = S_H^-T F is unique (no preload, no torque minimisation), and the reduced "
                "machine's singular set (where S_H is singular) lies closer to the path than "
                "the full machine's"
            ),
        )
    else:
        verdict, text = (
            "under-actuated",
            (
                f"n - 1 = {n - 1} < m = {m}: the remaining drives cannot hold every task "
                "coordinate; the fault-tolerant controller stops safely on a lost actuator"
            ),
        )
    return {"n": n, "m": m, "redundancy_left": left, "verdict": verdict, "text": text}


@dataclass(frozen=True)
class FaultStudy:
    """The settings of one fault study."""

    mechanism: str = "shang2009"
    controller: str = "coordination"
    controller_options: dict = field(default_factory=lambda: {"map": "pinv"})
    scenario: Scenario = REALISTIC
    seeds: int = 20
    root_seed: int = 0
    margin: float = 1.5
    fault_time: float = 0.5
    sample_time: float = 0.002
    max_condition: float = DEFAULT_MAX_CONDITION

    def settings(self) -> dict:
        return {
            "mechanism": self.mechanism,
            "controller": self.controller,
            "controller_options": dict(self.controller_options),
            "scenario": self.scenario.settings(),
            "seeds": self.seeds,
            "root_seed": self.root_seed,
            "margin": self.margin,
            "fault_time": self.fault_time,
            "sample_time": self.sample_time,
            "max_condition": self.max_condition,
        }

    def seed_values(self) -> tuple[list[int], list[int]]:
        """``(calibration seeds, held-out seeds)``, ``seeds`` each, from
        ``SeedSequence(root_seed)``."""
        ch = np.random.SeedSequence(self.root_seed).spawn(2 * self.seeds)
        s = [int(c.generate_state(1, np.uint64)[0] >> 1) for c in ch]
        return s[: self.seeds], s[self.seeds :]


@dataclass
class Case:
    """One run of the study: its result, the wrapper (events, residual log) and metrics."""

    name: str
    faults: tuple
    mode: str
    seed: int
    result: RunResult
    tolerant: FaultTolerant
    metrics: dict


def run_case(
    study: FaultStudy,
    faults: tuple,
    mode: str,
    seed: int,
    thresholds: Thresholds,
    model: Mechanism | None = None,
    name: str = "",
) -> Case:
    """One run: the study's law in :class:`FaultTolerant` (``mode``, ``thresholds``),
    then the scenario's delay and saturation, on the true plant of ``seed`` with
    ``faults`` injected."""
    nominal = model if model is not None else load_mechanism(study.mechanism, task="any")
    traj = study_trajectory(nominal)
    sc = replace(study.scenario, faults=tuple(faults), fault_tolerance=mode)
    exp = Experiment(
        mechanism=study.mechanism,
        trajectory=traj,
        controller=study.controller,
        controller_options=dict(study.controller_options),
        scenario=sc,
        seed=seed,
        sample_time=study.sample_time,
        engine="python",
    )
    check_trajectory(nominal, traj, study.sample_time)
    plant = sc.wrap_plant(RigidPlant(sc.true_mechanism(nominal, seed)))
    law = make_controller(
        study.controller, nominal, traj, study.sample_time, **study.controller_options
    )
    ft = FaultTolerant(
        law,
        mode=mode,
        thresholds=thresholds,
        delay_samples=sc.delay_samples,
        torque_limit=sc.torque_limit,
        max_condition=study.max_condition,
    )
    ctl = replace(sc, fault_tolerance="off").wrap_controller(ft)
    r = simulate(plant, ctl, traj, nominal, study.sample_time)
    r.settings = {"experiment": exp.settings(), "controller": r.settings}
    return Case(name, tuple(faults), mode, seed, r, ft, metrics(r, _model_P(nominal)))


def _peaks(case: Case, arm_time: float) -> tuple[float, float, float]:
    L = np.array(case.tolerant.log)
    sel = L[:, 0] >= arm_time - 1e-12
    return tuple(float(np.max(L[sel, j])) for j in (1, 2, 3))


def calibrate(
    study: FaultStudy, model: Mechanism | None = None, progress: Callable | None = None
) -> dict:
    """Thresholds from the fault-free runs of the calibration seeds, then false alarms
    on the held-out seeds (see the module). Returns a dict with ``thresholds``
    (:class:`Thresholds`), the per-run ``peaks`` and the held-out ``false_alarms``."""
    model = model if model is not None else load_mechanism(study.mechanism, task="any")
    cal, held = study.seed_values()
    base = Thresholds()
    off = replace(base, **_DISARMED)
    peaks = []
    for s in cal:
        c = run_case(study, (), "monitor", s, off, model)
        peaks.append(_peaks(c, base.arm_time))
        if progress:
            progress(1)
    P = np.array(peaks)
    # a statistic that is identically zero cannot be thresholded: with n <= m encoders
    # (a 3-RRR platform, a five-bar) they cannot disagree, so the encoder detectors stay
    # disarmed and say so (``unmeasurable``)
    names = ("encoder", "encoder_rate", "momentum")
    unmeasurable = [f for j, f in enumerate(names) if not float(P[:, j].max()) > 0]
    th = replace(
        base,
        **{
            f: (study.margin * float(P[:, j].max()) if f not in unmeasurable else _DISARMED[f])
            for j, f in enumerate(names)
        },
    )
    alarms, exceed, samples, held_peaks = [], np.zeros(3), 0, []
    for s in held:
        c = run_case(study, (), "monitor", s, th, model)
        alarms.append([e for e in c.tolerant.events if e["event"] == "detected"])
        L = np.array(c.tolerant.log)
        L = L[L[:, 0] >= th.arm_time - 1e-12]
        exceed += np.sum(L[:, 1:4] > [th.encoder, th.encoder_rate, th.momentum], axis=0)
        samples += len(L)
        held_peaks.append(tuple(float(v) for v in L[:, 1:4].max(axis=0)))
        if progress:
            progress(1)
    n_alarm = sum(1 for a in alarms if a)
    duration = samples * study.sample_time
    return {
        "thresholds": th,
        "rule": f"threshold = {study.margin:g} x the largest per-run peak over "
        f"{len(cal)} fault-free seeds (t >= {th.arm_time:g} s)",
        "unmeasurable": unmeasurable,
        "calibration_seeds": cal,
        "held_out_seeds": held,
        "peaks": {
            "encoder_rad": P[:, 0].tolist(),
            "encoder_rate_rad_s": P[:, 1].tolist(),
            "momentum_N": P[:, 2].tolist(),
        },
        "held_out_peaks": {
            "encoder_rad": [p[0] for p in held_peaks],
            "encoder_rate_rad_s": [p[1] for p in held_peaks],
            "momentum_N": [p[2] for p in held_peaks],
        },
        "false_alarms": {
            "runs_with_alarm": n_alarm,
            "runs": len(held),
            "alarms": alarms,
            "alarms_per_s": sum(len(a) for a in alarms) / duration if duration else math.nan,
            "samples_above": dict(
                zip(
                    ("encoder", "encoder_rate", "momentum"),
                    exceed.astype(int).tolist(),
                    strict=True,
                )
            ),
            "armed_samples": samples,
        },
    }


def _window_rms(r: RunResult, lo: float, hi: float, cols=slice(0, 2)) -> float:
    """RMS over ``lo <= t < hi`` of the task error's columns ``cols``: the position [m]
    by default (a platform's orientation, column 2 [rad], apart)."""
    sel = (r.t >= lo - 1e-12) & (r.t < hi - 1e-12)
    if not np.any(sel):
        return math.nan
    return float(np.sqrt(np.mean(np.sum(r.e_task[sel][:, cols] ** 2, axis=1))))


def case_row(case: Case, study: FaultStudy) -> dict:
    """The table row of one case: errors before / after the fault, detection, torque,
    verdict."""
    r, tf = case.result, study.fault_time
    after = r.t >= tf - 1e-12
    et = np.linalg.norm(r.e_task[:, :2], axis=1)  # the position error [m]
    det = [e for e in case.tolerant.events if e["event"] == "detected"]
    rec = [e for e in case.tolerant.events if e["event"] == "reconfigured"]
    f = case.faults[0] if case.faults else None
    t_end = float(r.t[-1]) + study.sample_time if len(r.t) else tf
    row = {
        "case": case.name,
        "fault": f.kind if f else "none",
        "chain": f.chain if f else None,
        "mode": case.mode,
        "seed": case.seed,
        "rms_before_m": _window_rms(r, 0.3, tf),
        "rms_after_m": _window_rms(r, tf, t_end),
        "max_after_m": float(et[after].max()) if np.any(after) else math.nan,
        "detected_at_s": det[0]["t"] if det else None,
        "detection_delay_s": (det[0]["t"] - f.start) if (det and f) else None,
        "isolated_chain": det[0]["chain"] if det else None,
        "final_chain": rec[-1]["chain"] if rec else None,
        "share": det[0].get("share") if det else None,
        "reconfigured_at_s": rec[0]["t"] if rec else None,
        "peak_torque_after_Nm": float(np.abs(r.tau[after]).max()) if np.any(after) else math.nan,
        "run_end_s": float(r.t[-1]) if len(r.t) else 0.0,
        "verdict": case.metrics["verdict"],
        "ok": case.metrics["ok"],
        "failure": r.failure,
    }
    if r.e_task.shape[1] == 3:  # a platform: the orientation error apart [rad]
        row["rms_orientation_after_rad"] = _window_rms(r, tf, t_end, slice(2, 3))
    return row


def campaign(
    study: FaultStudy,
    thresholds: Thresholds,
    model: Mechanism | None = None,
    seed: int = 0,
    progress: Callable | None = None,
) -> list[Case]:
    """Each actuator lost at ``fault_time`` without (``monitor``: detected, not acted on)
    and with reconfiguration, each encoder frozen (both modes), each joint seized."""
    model = model if model is not None else load_mechanism(study.mechanism, task="any")
    cases = []
    plan = []
    for kind, modes in (
        ("actuator_lost", ("monitor", "reconfigure")),
        ("encoder_frozen", ("monitor", "reconfigure")),
        ("actuator_seized", ("reconfigure",)),
    ):
        for i in range(1, model.n + 1):
            for mode in modes:
                plan.append((kind, i, mode))
    for kind, i, mode in plan:
        f = Fault(kind, chain=i, start=study.fault_time)
        cases.append(run_case(study, (f,), mode, seed, thresholds, model, f"{kind}_{i}_{mode}"))
        if progress:
            progress(1)
    return cases


def delay_study(
    study: FaultStudy,
    thresholds: Thresholds,
    model: Mechanism | None = None,
    kinds: tuple = ("actuator_lost", "encoder_frozen", "actuator_seized"),
    progress: Callable | None = None,
) -> dict:
    """Per fault kind and chain, over the held-out seeds with reconfiguration:
    detection delays [s], how often the right chain is isolated, the RMS task error
    after the fault [m] and the verdicts."""
    model = model if model is not None else load_mechanism(study.mechanism, task="any")
    _, held = study.seed_values()
    out = {}
    for kind in kinds:
        for i in range(1, model.n + 1):
            rows = []
            for s in held:
                c = run_case(
                    study, (Fault(kind, i, study.fault_time),), "reconfigure", s, thresholds, model
                )
                rows.append(case_row(c, study))
                if progress:
                    progress(1)
            d = [r["detection_delay_s"] for r in rows if r["detection_delay_s"] is not None]
            out[f"{kind}_{i}"] = {
                "kind": kind,
                "chain": i,
                "runs": len(rows),
                "detected": len(d),
                "isolated_right": sum(1 for r in rows if r["isolated_chain"] == i),
                "final_right": sum(1 for r in rows if r["final_chain"] == i),
                "delay_s": {
                    "median": float(np.median(d)) if d else None,
                    "max": float(np.max(d)) if d else None,
                    "min": float(np.min(d)) if d else None,
                },
                "rms_after_m": {
                    "median": float(np.nanmedian([r["rms_after_m"] for r in rows])),
                    "max": float(np.nanmax([r["rms_after_m"] for r in rows])),
                },
                **(
                    {
                        "rms_orientation_after_rad": {
                            "median": float(
                                np.nanmedian([r["rms_orientation_after_rad"] for r in rows])
                            ),
                            "max": float(np.nanmax([r["rms_orientation_after_rad"] for r in rows])),
                        }
                    }
                    if rows and "rms_orientation_after_rad" in rows[0]
                    else {}
                ),
                "ok": sum(1 for r in rows if r["ok"]),
                "stopped_safely": sum(1 for r in rows if r["failure"].startswith("stopped")),
                "share": [r["share"] for r in rows if r["share"] is not None],
                "verdicts": sorted({r["verdict"].split(",")[0] for r in rows}),
            }
    return out


def controllability_map(model: Mechanism, points: int = 81, margin: float = 0.02) -> dict:
    """``cond(S_H)`` of the reduced machine with each actuator lost, on a grid over the
    box of the chains' reach: ``{"x", "y", "full", "lost": [(points, points) per
    chain]}``; NaN where some chain cannot reach or the full machine is singular.

    On a platform the grid is the platform origin's ``(px, py)`` at the orientation
    ``phi = home[2]``, over the box of the bases, and the measure is the scale-aware
    ``cond(S diag(1, 1, 1/L))`` (``"phi"`` and ``"measure"`` say so); with n = m a
    lost actuator leaves ``S_H`` of rank < 3: ``inf`` (under-actuated)."""
    if _platform(model):
        return _platform_map(model, points, margin)
    P = model.P
    bases = np.array([c.base for c in model.params.chains])
    reach = max(c.active_length + c.passive_length for c in model.params.chains)
    lo = bases.min(axis=0) - reach * 0.2
    hi = bases.max(axis=0) + reach * 0.2
    x = np.linspace(lo[0] - margin, hi[0] + margin, points)
    y = np.linspace(lo[1] - margin, hi[1] + margin, points)
    full = np.full((points, points), np.nan)
    lost = np.full((model.n, points, points), np.nan)
    from ..mechanism.kernels.point import task_terms

    for a, yy in enumerate(y):
        for b, xx in enumerate(x):
            _, _, S, _, _, bad, sing = task_terms(P, model.me, np.array([xx, yy]), np.zeros(2))
            if bad >= 0 or sing >= 0 or not np.all(np.isfinite(S)):
                continue
            full[a, b] = np.linalg.cond(S)
            for i in range(model.n):
                lost[i, a, b] = np.linalg.cond(np.delete(S, i, axis=0))
    return {"x": x, "y": y, "full": full, "lost": lost}


def singular_distance(cmap: dict, path_xy, max_condition: float) -> dict:
    """How close the path comes to where each machine of the map is too ill-conditioned:
    per panel (``"full"``, then each lost chain 1..n), the smallest distance [m] from the
    path's points ``path_xy`` (k, 2) to a grid point of ``cmap``
    (:func:`controllability_map`) whose measure exceeds ``max_condition`` (where the
    fault-tolerant controller would stop), or None if no reachable grid point does.
    Resolved to the grid's spacing (``"grid_m"``)."""
    x, y = np.meshgrid(cmap["x"], cmap["y"])
    pts = np.asarray(path_xy, float)[:, :2]

    def dist(c):
        bad = np.isfinite(c) & (c > max_condition) | np.isposinf(c)
        if not np.any(bad):
            return None
        q = np.column_stack([x[bad], y[bad]])
        d = np.sqrt(((q[:, None, :] - pts[None, :, :]) ** 2).sum(axis=2))
        return float(d.min())

    out = {"full": dist(cmap["full"]), "lost": {}, "max_condition": float(max_condition)}
    for i, c in enumerate(cmap["lost"]):
        out["lost"][i + 1] = dist(c)
    out["grid_m"] = float(max(np.diff(cmap["x"]).max(), np.diff(cmap["y"]).max()))
    return out


def _reduced_condition(V, S, i) -> float:
    """The detectors' measure of ``S`` without row ``i`` (inf when fewer rows than m)."""
    SH = np.delete(S, i, axis=0)
    return V.condition(SH) if SH.shape[0] >= S.shape[1] else float("inf")


def _platform_map(model, points: int, margin: float) -> dict:
    from ..errors import RapmError
    from ..faults.views import view

    V = view(model)
    bases = np.array([c.base for c in model.params.chains])
    lo, hi = bases.min(axis=0), bases.max(axis=0)
    x = np.linspace(lo[0] - margin, hi[0] + margin, points)
    y = np.linspace(lo[1] - margin, hi[1] + margin, points)
    phi = float(model.home[2])
    full = np.full((points, points), np.nan)
    lost = np.full((model.n, points, points), np.nan)
    for a, yy in enumerate(y):
        for b, xx in enumerate(x):
            try:
                S = model.jacobian(np.array([xx, yy, phi]))
            except RapmError:
                continue
            full[a, b] = V.condition(S)
            for i in range(model.n):
                lost[i, a, b] = _reduced_condition(V, S, i)
    return {"x": x, "y": y, "full": full, "lost": lost, "phi": phi, "measure": V.cond_name}


def circle_conditioning(model: Mechanism, trajectory: Trajectory, samples: int = 400) -> dict:
    """Along ``trajectory``: max ``cond(S)`` and, per lost chain, min / max
    ``cond(S_H)`` (on a platform the scale-aware measure, ``inf`` when a lost actuator
    leaves fewer drives than task coordinates)."""
    t = np.linspace(0, trajectory.duration, samples)
    qe, _, _ = trajectory.evaluate(t)
    S = np.array([model.jacobian(p) for p in qe])
    if _platform(model):
        from ..faults.views import view

        V = view(model)
        out = {"full_max": float(max(V.condition(s) for s in S)), "lost": {}}
        out["measure"] = V.cond_name
        for i in range(model.n):
            c = [_reduced_condition(V, s, i) for s in S]
            out["lost"][i + 1] = {"min": float(min(c)), "max": float(max(c))}
        return out
    out = {"full_max": float(max(np.linalg.cond(s) for s in S)), "lost": {}}
    for i in range(model.n):
        c = [np.linalg.cond(np.delete(s, i, axis=0)) for s in S]
        out["lost"][i + 1] = {"min": float(min(c)), "max": float(max(c))}
    return out
