"""``rapm faults``: actuator and encoder faults on the paper's circle, detection,
reconfiguration, and where the machine stays controllable with an actuator lost."""

from __future__ import annotations

import math

from ._light import command_parser


def register(sub) -> None:
    p = command_parser(
        sub,
        "faults",
        description="Measures the detectors' thresholds on fault-free realistic runs (SEEDS "
        "seeds; threshold = MARGIN x the largest peak), their false alarms on SEEDS held-out "
        "seeds and detection delays over them; then, on the circle, each actuator lost at "
        "0.5 s without and with reconfiguration, each encoder frozen, each joint seized; "
        "writes one figure per case, faults.md, faults.json and workspace_map.png into DIR.",
    )
    p.add_argument("--mechanism", default="shang2009", help="preset or mechanism TOML")
    p.add_argument("--out", default="results/faults", help="output folder")
    p.add_argument("--seeds", default="20", help="calibration (and held-out) seeds (20)")
    p.add_argument("--margin", default="1.5", help="threshold = MARGIN x largest peak (1.5)")
    p.add_argument("--scenario", default="realistic", help="plant scenario (realistic)")
    from ._figargs import add_style_arg

    add_style_arg(p)
    p.set_defaults(func=run)


def _number(name, text, lo, integer=False):
    from ..errors import ParameterError

    try:
        v = int(text) if integer else float(text)
    except ValueError:
        raise ParameterError(name, text, "must be a number") from None
    if not (math.isfinite(v) and v >= lo):
        raise ParameterError(name, text, f"must be >= {lo}")
    return v


def _fmt(v, scale=1.0, f="{:.3f}"):
    return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else f.format(v * scale)


def run(args) -> int:
    from pathlib import Path

    from ..results.output import ResultDir

    seeds = _number("--seeds", args.seeds, 2, integer=True)
    margin = _number("--margin", args.margin, 1.0)
    rd = ResultDir(Path(args.out))  # checked and locked before the first run
    try:
        return _study(args, rd, seeds, margin)
    finally:
        rd.close()


def _study(args, rd, seeds, margin) -> int:
    import sys

    import numpy as np
    from tqdm import tqdm

    from ..mechanism import load_mechanism
    from ..plots.faults import fig_case, fig_map
    from ..results.output import provenance, write_json
    from ..simulation.scenario import from_spec
    from ..studies import faults as F

    model = load_mechanism(args.mechanism, task="any")
    platform = getattr(model, "task", "point") == "platform"
    study = F.FaultStudy(
        mechanism=args.mechanism, scenario=from_spec(args.scenario), seeds=seeds, margin=margin
    )
    traj = F.study_trajectory(model)
    from ..trajectories import check_trajectory

    n_cases = 5 * model.n
    total = 2 * seeds + 3 * model.n * seeds + n_cases
    from ..experiments.budget import check, runs_estimate, samples

    check(  # the fault plants run on the Python loop
        "--seeds",
        seeds,
        runs_estimate(
            total, samples(traj.duration, study.sample_time), model.n, engine="python", kept=1
        ),
    )
    check_trajectory(model, traj, study.sample_time)
    with tqdm(total=total, unit="run", desc="faults", disable=None, file=sys.stderr) as bar:
        cal = F.calibrate(study, model, progress=bar.update)
        th = cal["thresholds"]
        delays = F.delay_study(study, th, model, progress=bar.update)
        cases = F.campaign(study, th, model, progress=bar.update)
    rows = [F.case_row(c, study) for c in cases]
    cmap = F.controllability_map(model)
    circ = F.circle_conditioning(model, traj)
    measure = circ.get("measure", "cond")
    pts = traj.evaluate(np.linspace(0, traj.duration, 300))[0]
    sing = F.singular_distance(cmap, pts, study.max_condition)
    head = (
        f"{model.name}, {study.controller} {study.controller_options}, "
        f"scenario {study.scenario.name}"
    )
    cap = F.reconfiguration_capacity(model)
    unit = "rad" if not platform or "RRR" in model.kinds else "m"
    lines = [
        f"# Fault study: {head}",
        "",
        "## Thresholds (measured)",
        "",
        f"Rule: {cal['rule']}.",
        "",
        "| statistic | largest fault-free peak (calibration) | median peak | threshold | "
        "largest peak on held-out seeds |",
        "|---|---|---|---|---|",
    ]
    for key, name, thr, field in (
        ("encoder_rad", f"FK inconsistency change ({unit})", th.encoder, "encoder"),
        (
            "encoder_rate_rad_s",
            f"encoder rate inconsistency ({unit}/s)",
            th.encoder_rate,
            "encoder_rate",
        ),
        ("momentum_N", "momentum residual (N)", th.momentum, "momentum"),
    ):
        p, h = cal["peaks"][key], cal["held_out_peaks"][key]
        shown = "disarmed" if field in cal["unmeasurable"] else f"{thr:.3g}"
        lines.append(f"| {name} | {max(p):.3g} | {np.median(p):.3g} | {shown} | {max(h):.3g} |")
    fa = cal["false_alarms"]
    if cal["unmeasurable"]:
        lines += [
            "",
            f"Disarmed: {', '.join(cal['unmeasurable'])} -- identically zero on every "
            f"fault-free run: with n = {model.n} encoders and m = {cap['m']} task coordinates "
            "the encoders cannot disagree, so an encoder fault is not detectable from their "
            "consistency (only through the dynamics residual).",
        ]
    if platform:
        lines += [
            "",
            f"Platform (m = 3): the momentum residual's size is |(Fx, Fy, M / L)| [N] with "
            f"L = {model.characteristic_length():.4g} m (a moment counted as the force at the "
            "characteristic distance); the encoder statistics are in the chains' units "
            f"({unit}); the RMS errors below are the platform's position [mm], its "
            "orientation error is in faults.json (rms_orientation_after_rad).",
        ]
    lines += [
        "",
        f"False alarms on {fa['runs']} held-out fault-free runs: {fa['runs_with_alarm']} runs "
        f"with an alarm, {fa['alarms_per_s']:.3g} alarms/s over {fa['armed_samples']} armed "
        f"samples; samples above threshold: {fa['samples_above']}.",
        "",
        f"## Detection over the {seeds} held-out seeds (fault at {study.fault_time} s, "
        "reconfiguration on)",
        "",
        "| fault | chain | detected | right chain isolated (first / after revision) | "
        "delay median / max (ms) | "
        "RMS task err after, median / max (mm) | ok | stopped safely | share a, min–max |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for d in delays.values():
        lines.append(
            f"| {d['kind']} | {d['chain']} | {d['detected']}/{d['runs']} | "
            f"{d['isolated_right']} / {d['final_right'] if d['kind'] != 'actuator_seized' else '—'}"
            f" | {_fmt(d['delay_s']['median'], 1e3, '{:.0f}')}"
            f" / {_fmt(d['delay_s']['max'], 1e3, '{:.0f}')} | "
            f"{_fmt(d['rms_after_m']['median'], 1e3)} / {_fmt(d['rms_after_m']['max'], 1e3)} | "
            f"{d['ok']}/{d['runs']} | {d['stopped_safely']}/{d['runs']} | "
            + (f"{min(d['share']):.2f}–{max(d['share']):.2f}" if d["share"] else "—")
            + " |"
        )
    lines += [
        "",
        f"## Cases (seed 0; fault at {study.fault_time} s; 'monitor' = detected, not acted "
        "on: the law runs on)",
        "",
        "| case | RMS err 0.3 s–fault (mm) | RMS err after (mm) | max err after (mm) | "
        "detected (ms after fault) | isolated | peak τ after (N·m) | verdict |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['case']} | {_fmt(r['rms_before_m'], 1e3)} | {_fmt(r['rms_after_m'], 1e3)} | "
            f"{_fmt(r['max_after_m'], 1e3)} | {_fmt(r['detection_delay_s'], 1e3, '{:.0f}')} | "
            f"{r['isolated_chain'] or '—'} | {_fmt(r['peak_torque_after_Nm'], 1, '{:.2f}')} | "
            f"{r['verdict']}{' — ' + r['failure'] if r['failure'] else ''} |"
        )
    lines += [
        "",
        "## Reduced machine along the path",
        "",
        f"What the reconfiguration can still do with one actuator lost "
        f"({cap['verdict']}): {cap['text']}.",
        "",
        f"{measure}(S) of the full machine: at most {circ['full_max']:.3g} (the "
        f"reconfiguration stops safely above {study.max_condition:g}).",
        "",
        f"| actuator lost | min {measure}(S_H) | max {measure}(S_H) |",
        "|---|---|---|",
    ]
    for i, c in circ["lost"].items():
        lines.append(f"| {i} | {c['min']:.3g} | {c['max']:.3g} |")

    def _mm(v):
        return "none in reach" if v is None else f"{v * 1e3:.0f} mm"

    lines += [
        "",
        f"Closest approach of the path to where {measure} > {study.max_condition:g} (the "
        f"map's grid, {sing['grid_m'] * 1e3:.0f} mm): full machine {_mm(sing['full'])}; "
        + "; ".join(f"actuator {i} lost {_mm(v)}" for i, v in sing["lost"].items())
        + ".",
    ]
    lines.append("")
    text = "\n".join(lines)
    for c in cases:
        fig_case(c, f"{model.name}: {c.name}", study.fault_time, th, rd.path(f"{c.name}.png"))
    fig_map(
        cmap,
        pts,
        study.max_condition,
        f"{model.name}: reduced machine"
        + (f" ({measure}, phi = {cmap['phi']:.3g} rad)" if platform else ""),
        rd.path("workspace_map.png"),
    )
    rd.path("faults.md").write_text(text)
    write_json(
        rd.path("faults.json"),
        {
            "study": study.settings(),
            "thresholds": th.settings(),
            "calibration": {k: v for k, v in cal.items() if k != "thresholds"},
            "detection": delays,
            "cases": rows,
            "path_conditioning": circ,
            "singular_distance": sing,
            "reconfiguration": cap,
            "provenance": provenance(),
        },
    )
    files = rd.commit()
    print(text)
    print(f"wrote {len(files)} files to {args.out}/")
    return 0
