"""What the redundant motor buys on a machine with harmonic-drive compliance and backlash
(issue 23 item 4): writes docs/redundancy/compliance.md and compliance.json.

    PYTHONPATH=src python scripts/compliance_study.py [--seeds 3] [--out docs/redundancy]
        [--trials 60] [--tune-seeds 3] [--heldout 3] [--work /tmp/rapm_compliance_tune]

Machines (all with the same link and motor parameters, estimates):

* ``3-chain compliant``: examples/shang2009_harmonic.toml (shang2009 with a three-slope
  harmonic-drive spring, damping and 1 arcmin of play in every joint);
* ``2-chain compliant``: the same file with chain 3 removed (the non-redundant five-bar
  of chains 1 and 2, examples/fivebar_harmonic.toml; the paper circle is inside its
  workspace, ``rapm model`` accepts it);
* the same two machines rigid (no gear keys), for reference.

Laws: APD and coordination control, each case's gains tuned by ``rapm tune`` under one
budget (:data:`TUNE`: the same objective, torque budget, search box relative to the
paper's gains, optimiser, trial count and training draws for every machine, law and
distribution; docs/tuning.md), on the ``realistic`` scenario (torque limit 60 N m,
quantised encoders, one sample of delay, parameter errors drawn per seed). The 3-chain
compliant machine runs ``distribution = min_norm | flank`` with ``preload = 0 | 1.5 N m``
(flank with ``torque_limit = 20 N m``, the preload example's), the others the law's own
distribution. Tasks: the paper circle
three times round (4.2 s; metrics after 0.3 s) and a 10 mm quintic move then a hold
(2 s; the limit cycle measured over the last second).

Metrics per run: RMS / max task error, the steady oscillation during the hold (RMS of
the task error about its mean over the last second, and its dominant frequency), RMS
internal torque (the ``rms_internal_torque_Nm`` metric), ``int tau^T tau dt`` and the
actuators' mechanical work ``int sum |tau_i dtheta_m,i| dt`` [J], and how often the
gears change flank (transmissions crossing their play, per second, all chains).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from rapm.control.registry import make_controller  # noqa: E402
from rapm.experiments.run import Experiment, make_plant, plant_options  # noqa: E402
from rapm.mechanism import load_mechanism  # noqa: E402
from rapm.simulation.compliant import CompliantPlant  # noqa: E402
from rapm.simulation.loop import simulate  # noqa: E402
from rapm.simulation.result import metrics  # noqa: E402
from rapm.trajectories import from_dict  # noqa: E402

MACHINES = {
    "3-chain compliant": "examples/shang2009_harmonic.toml",
    "2-chain compliant": "examples/fivebar_harmonic.toml",
    "3-chain rigid": "shang2009",
    "2-chain rigid": "examples/fivebar_shang2009.toml",
}

TASKS = {
    "circle": {
        "kind": "circle",
        "center": [0.29, 0.25],
        "radius": 0.04,
        "speed": 0.2,
        "duration": 4.2,
    },
    "hold": {
        "kind": "quintic",
        "start": [0.29, 0.25],
        "end": [0.30, 0.25],
        "move_time": 0.3,
        "duration": 2.0,
    },
}

#: The laws' paper gains: APD's defaults (eq. 24), coordination's those of
#: examples/paper_coordination_pinv.toml; the tuning box is relative to them (TUNE).
LAWS = {
    "apd": {"Kp": 35000.0, "Kv": 300.0},
    "coordination": {
        "R": 30.0,
        "P": 100.0,
        "Kd": 210.0,
        "map": "pinv",
        "eps_rate": "no_sdot",
        "friction": "task",
        "friction_velocity": "measured",
        "velocity": "backward_difference",
    },
}
GAINS = {"apd": ("Kp", "Kv"), "coordination": ("R", "P", "Kd")}

#: The one tuning budget (``rapm tune``) every case gets: minimise the mean RMS task error
#: (true end-effector, t >= 0.3 s) of the paper circle once round (1.4 s) over the same
#: training draws of the realistic scenario, subject to a mean peak torque (whole run)
#: <= 20 N m (the per-motor limit the ``flank`` runs respect); the search box is
#: x0.1 to x2 of the paper's gains for every law (log-uniform), Sobol points.
TUNE = {
    "objective": "rms_task_error",
    "budget": "peak_torque<=20",
    "optimiser": "sobol",
    "box": (0.1, 2.0),
    "tune_duration": 1.4,
}

OPTIONS = {
    "default": {},
    "min_norm": {"distribution": "min_norm"},
    "min_norm + preload 1.5": {"distribution": "min_norm", "preload": 1.5},
    "flank": {"distribution": "flank", "torque_limit": 20.0},
    "flank + preload 1.5": {"distribution": "flank", "torque_limit": 20.0, "preload": 1.5},
}
#: What the tuned study runs on the 3-chain compliant machine (issue 23 item 4: with and
#: without preload, each distribution); the law's own distribution, untuned, is in the
#: previous scan's JSON history (git log docs/redundancy/compliance.json).
TUNED_OPTIONS = ("min_norm", "min_norm + preload 1.5", "flank", "flank + preload 1.5")


class Recorder:
    """The plant protocol around a plant, recording after every sample the motor rates
    and the twists (compliant plant) or the joint rates (rigid plant)."""

    def __init__(self, plant):
        self.plant = plant
        self.n = plant.n
        self.rates, self.twists, self.taus = [], [], []

    def reset(self, qe, dqe):
        self.plant.reset(qe, dqe)

    def advance(self, tau, duration):
        self.taus.append(np.array(tau, float))
        self.plant.advance(tau, duration)
        p = self.plant
        if isinstance(p, CompliantPlant):
            x = p.x
            self.rates.append(x[4 + p.n :].copy())
            self.twists.append(p.twist())
        else:
            qe, dqe = p.state()
            self.rates.append(p.mechanism.active_velocity(qe, dqe))

    def measure(self):
        return self.plant.measure()

    def state(self):
        return self.plant.state()

    def closure_residual(self):
        return self.plant.closure_residual()


def flank_changes(twists, half_play):
    """Transitions of each transmission between its two flanks (the twist from beyond
    +b/2 to beyond -b/2 or back), all chains."""
    count = 0
    for j in range(twists.shape[1]):
        side = 0
        for d in twists[:, j]:
            s = 1 if d > half_play[j] else (-1 if d < -half_play[j] else 0)
            if s != 0:
                if side != 0 and s != side:
                    count += 1
                side = s
    return count


def one_run(machine, task, law, opts, seed):
    exp = Experiment(
        mechanism=str(ROOT / machine) if machine.endswith(".toml") else machine,
        trajectory=from_dict(dict(TASKS[task])),
        controller=law,
        controller_options=dict(opts),
        scenario=__import__("rapm.simulation.scenario", fromlist=["from_spec"]).from_spec(
            "realistic"
        ),
        seed=seed,
    )
    nominal = load_mechanism(exp.mechanism)
    true = exp.scenario.true_mechanism(load_mechanism(exp.mechanism), seed)
    rec = Recorder(make_plant(exp.plant, true, **plant_options(exp)))
    plant = exp.scenario.wrap_plant(rec)
    ctl = exp.scenario.wrap_controller(
        make_controller(law, nominal, exp.trajectory, exp.sample_time, **opts)
    )
    r = simulate(plant, ctl, exp.trajectory, nominal, exp.sample_time)
    after = 0.3 if task == "circle" else 1.0
    m = metrics(r, model_P=nominal.P, after=after)
    T = exp.sample_time
    taus = np.array(rec.taus)
    rates = np.array(rec.rates)

    def num(key, scale=1.0):
        v = m.get(key)
        return None if v is None else scale * float(np.max(v))

    out = {
        "ok": bool(m["ok"]) and not r.failure,
        "verdict": m["verdict"] + (f" ({r.failure})" if r.failure else ""),
        "rms_task_error_mm": num("rms_task_error_m", 1e3),
        "max_task_error_mm": num("max_task_error_m", 1e3),
        "rms_internal_torque_Nm": num("rms_internal_torque_Nm"),
        "control_energy": num("control_energy"),
        "work_J": float(np.sum(np.abs(taus * rates)) * T) if len(taus) else None,
        "peak_torque_Nm": num("peak_torque_Nm"),
    }
    if not out["ok"]:
        print(f"    not ok: {machine} {task} {law} {opts} seed {seed}: {out['verdict']}")
    if task == "hold" and r.stable and not r.failure:
        sel = r.t >= after - 1e-12
        e = (r.qe - r.qe_d)[sel]
        ac = e - e.mean(axis=0)
        out["oscillation_rms_um"] = 1e6 * float(np.sqrt(np.mean(np.sum(ac * ac, axis=1))))
        spec = np.abs(np.fft.rfft(ac, axis=0)) ** 2
        f = np.fft.rfftfreq(len(ac), T)
        power = spec.sum(axis=1)
        power[0] = 0.0
        out["oscillation_hz"] = float(f[int(np.argmax(power))])
    if rec.twists:
        tw = np.array(rec.twists)
        half = np.array([0.5 * c.transmission.backlash for c in true.params.chains])
        dur = len(tw) * T
        out["flank_changes_per_s"] = flank_changes(tw, half) / dur
    return out


def summarise(runs):
    keys = [
        "rms_task_error_mm",
        "max_task_error_mm",
        "rms_internal_torque_Nm",
        "control_energy",
        "work_J",
        "peak_torque_Nm",
        "oscillation_rms_um",
        "oscillation_hz",
        "flank_changes_per_s",
    ]
    s = {
        "ok": f"{sum(r['ok'] for r in runs)}/{len(runs)}",
        "verdicts": [r["verdict"] for r in runs],
    }
    for k in keys:
        v = np.array([r[k] for r in runs if r.get(k) is not None], float)
        v = v[np.isfinite(v)]
        s[k] = [float(np.mean(v)), float(np.min(v)), float(np.max(v))] if len(v) else None
    return s


def cases():
    for machine in MACHINES:
        compliant3 = machine == "3-chain compliant"
        for law in LAWS:
            for name in TUNED_OPTIONS if compliant3 else ("default",):
                # n = m: one distribution, no null space to preload; the rigid machines:
                # the law's own, for reference
                yield machine, law, name, OPTIONS[name]


def tune_file(machine, law, opts):
    """The experiment file ``rapm tune`` reads for one case (TOML text)."""
    mech = str(ROOT / MACHINES[machine]) if MACHINES[machine].endswith(".toml") else machine
    mech = MACHINES[machine] if not MACHINES[machine].endswith(".toml") else mech
    c = TASKS["circle"]
    T = TUNE["tune_duration"]
    lines = [
        "[experiment]",
        f'mechanism = "{mech}"',
        f"duration = {T}",
        'scenario = "realistic"',
        "seed = 0",
        "",
        "[trajectory]",
        'kind = "circle"',
        f"center = {c['center']}",
        f"radius = {c['radius']}",
        f"speed = {c['speed']}",
        f"duration = {T}",
        "",
        "[controller]",
        f'kind = "{law}"',
    ]
    for k, v in {**LAWS[law], **opts}.items():
        lines.append(f'{k} = "{v}"' if isinstance(v, str) else f"{k} = {float(v)!r}")
    return "\n".join(lines) + "\n"


def _mm(v):
    return None if v is None or not math.isfinite(v) else 1e3 * float(v)


def tune_case(machine, law, name, opts, a):
    """``rapm tune`` of one case under :data:`TUNE`; returns its tuned gains and summary."""
    import tomllib

    from rapm.cli.main import main as rapm

    slug = f"{machine}-{law}-{name}".replace(" ", "_").replace("+", "p").replace(".", "")
    work = Path(a.work) / slug
    work.mkdir(parents=True, exist_ok=True)
    exp = work / "experiment.toml"
    exp.write_text(tune_file(machine, law, opts))
    lo, hi = TUNE["box"]
    bounds = ",".join(f"{g}={lo * LAWS[law][g]:g}:{hi * LAWS[law][g]:g}" for g in GAINS[law])
    argv = ["tune", str(exp), "--params", ",".join(GAINS[law]), "--bounds", bounds]
    argv += ["--objective", TUNE["objective"], "--budget", TUNE["budget"]]
    argv += ["--optimiser", TUNE["optimiser"], "--trials", str(a.trials)]
    argv += ["--seeds", str(a.tune_seeds), "--heldout", str(a.heldout), "--workers", "1"]
    argv += ["--out", str(work / "out")]
    rc = rapm(argv)
    if rc != 0:
        raise SystemExit(f"rapm tune failed ({rc}) for {slug}")
    tuned = tomllib.loads((work / "out" / "tuned.toml").read_text())["controller"]
    t = json.loads((work / "out" / "tune.json").read_text())
    gains = {g: float(tuned[g]) for g in GAINS[law]}
    summary = {
        "command": "rapm " + " ".join(argv),
        "gains": gains,
        "train_rms_task_error_mm": _mm(t["best"]["objective"]),
        "train_peak_torque_Nm": t["best"]["budget"],
        # None when a held-out draw is not acceptable (rapm tune scores no objective then)
        "heldout_rms_task_error_mm": _mm(t["heldout"]["objective"]),
        "heldout_ok": f"{t['heldout']['n_ok']}/{t['heldout']['n']}",
        "heldout_peak_torque_Nm": t["heldout"]["budget"],
        "heldout_budget_holds": t["heldout_budget_holds"],
        "feasible": t["best"]["feasible"],
        "n_trials": t["n_trials"],
        "n_feasible": t["n_feasible"],
    }
    return gains, summary


def _num(v):
    return "–" if v is None else f"{v:.3g}"


def fmt(v, digits=3):
    if v is None:
        return "–"
    mean, lo, hi = v
    return f"{mean:.{digits}g} ({lo:.{digits}g}–{hi:.{digits}g})"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3, help="evaluation draws (seeds 0..N-1)")
    ap.add_argument("--trials", type=int, default=60, help="rapm tune candidates per case")
    ap.add_argument("--tune-seeds", type=int, default=3, help="rapm tune training draws")
    ap.add_argument("--heldout", type=int, default=3, help="rapm tune held-out draws")
    ap.add_argument("--work", default="/tmp/rapm_compliance_tune", help="rapm tune outputs")
    ap.add_argument("--out", default=str(ROOT / "docs" / "redundancy"))
    ap.add_argument(
        "--tables-only", action="store_true", help="rewrite the tables from OUT/compliance.json"
    )
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.tables_only:
        write_tables(json.loads((out / "compliance.json").read_text()), out, a.seeds)
        return
    seeds = range(a.seeds)
    results = []
    t0 = time.time()
    for machine, law, name, opts in cases():
        gains, summary = tune_case(machine, law, name, opts, a)
        print(f"{time.time() - t0:6.1f} s  tuned {machine} {law} {name}: {gains}", flush=True)
        row = {"machine": machine, "law": law, "options": name, "tune": summary}
        for task in TASKS:
            runs = [
                one_run(MACHINES[machine], task, law, {**LAWS[law], **gains, **opts}, s)
                for s in seeds
            ]
            row[task] = summarise(runs)
        results.append(row)
        print(f"{time.time() - t0:6.1f} s  {machine:18s} {law:12s} {name}", flush=True)
    (out / "compliance.json").write_text(json.dumps(results, indent=1) + "\n")
    write_tables(results, out, a.seeds)


def write_tables(results, out, seeds):
    """docs/redundancy/compliance_tables.md from the study's results."""
    lines = [
        "<!-- written by scripts/compliance_study.py; do not edit by hand -->",
        f"Seeds 0–{seeds - 1} of the realistic scenario; each cell: mean (min–max) over the seeds.",
        "",
        f"**Tuning** (`rapm tune`, the same budget for every row: {TUNE['objective']} of the "
        f"circle once round ({TUNE['tune_duration']} s) minimised subject to "
        f"`{TUNE['budget']}` [N·m], gains in ×{TUNE['box'][0]:g}–×{TUNE['box'][1]:g} of the "
        f"paper's, {TUNE['optimiser']}; training draws and held-out draws of the realistic "
        "scenario as `rapm tune` seeds them, disjoint from each other; the tables below "
        "re-run the tuned gains on seeds 0–N-1):",
        "",
        "| machine | law | distribution | tuned gains | feasible / trials | train RMS task "
        "err (mm) | held-out runs ok | held-out RMS task err (mm) | held-out peak τ (N·m) | "
        "budget holds held out |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        t = r["tune"]
        g = ", ".join(f"{k} = {v:.4g}" for k, v in t["gains"].items())
        lines.append(
            f"| {r['machine']} | {r['law']} | {r['options']} | {g} | "
            f"{t['n_feasible']}/{t['n_trials']} | {_num(t['train_rms_task_error_mm'])} | "
            f"{t['heldout_ok']} | {_num(t['heldout_rms_task_error_mm'])} | "
            f"{_num(t['heldout_peak_torque_Nm'])} | "
            f"{'yes' if t['heldout_budget_holds'] else 'NO'} |"
        )
    lines += [
        "",
        "**Circle** (the paper circle 3 times round, 4.2 s; after t = 0.3 s):",
        "",
        "| machine | law | distribution | ok | RMS task err (mm) | max task err (mm) | "
        "RMS internal τ (N·m) | ∫τᵀτ dt | work ∫Σ|τ θ̇m| dt (J) | flank changes /s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        c = r["circle"]
        lines.append(
            f"| {r['machine']} | {r['law']} | {r['options']} | {c['ok']} | "
            f"{fmt(c['rms_task_error_mm'])} | {fmt(c['max_task_error_mm'])} | "
            f"{fmt(c['rms_internal_torque_Nm'])} | {fmt(c['control_energy'])} | "
            f"{fmt(c['work_J'])} | {fmt(c.get('flank_changes_per_s'))} |"
        )
    lines += [
        "",
        "**Hold** (10 mm quintic move in 0.3 s, then held; the last second):",
        "",
        "| machine | law | distribution | ok | RMS task err (mm) | "
        "oscillation RMS (µm) | dominant f (Hz) | RMS internal τ (N·m) | peak τ (N·m) | "
        "∫τᵀτ dt | flank changes /s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        c = r["hold"]
        lines.append(
            f"| {r['machine']} | {r['law']} | {r['options']} | {c['ok']} | "
            f"{fmt(c['rms_task_error_mm'])} | {fmt(c.get('oscillation_rms_um'))} | "
            f"{fmt(c.get('oscillation_hz'))} | {fmt(c['rms_internal_torque_Nm'])} | "
            f"{fmt(c['peak_torque_Nm'])} | "
            f"{fmt(c['control_energy'])} | {fmt(c.get('flank_changes_per_s'))} |"
        )
    lines += ["", "Runs not ok (machine, law, distribution, task: verdicts per seed):", ""]
    for r in results:
        for task in TASKS:
            v = [x for x in r[task]["verdicts"] if x != "ok"]
            if v:
                lines.append(
                    f"- {r['machine']}, {r['law']}, {r['options']}, "
                    f"{task}: {'; '.join(sorted(set(v)))}"
                )
    (out / "compliance_tables.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {out / 'compliance.json'} and {out / 'compliance_tables.md'}")


if __name__ == "__main__":
    main()
