"""The 4-RRR platform study's table (docs/platform_study.md): every law tuned by
``rapm tune`` (one folder per case and law, made by ``run.sh``) run again on its tuning's
held-out plant draws, beside the same law at the paper's gains on the same draws.

Usage: ``python docs/platform_study/summarise.py docs/platform_study`` (after ``run.sh``);
writes ``summary.md`` and ``summary.json`` into that folder.

Every figure is measured over t >= 0.3 s (past the start-up transient of the printed
velocity step), the peak torque over the whole run (the tuning's budget window). The
internal torque (the run metrics carry it for point machines only) is
:func:`rapm.studies.internal_torque.rms_internal_torque`: the RMS over samples of
``|N tau|``, ``N = I - S (S^T S)^-1 S^T`` the projector onto the null space of ``S^T`` of
the nominal 4-RRR at the controller's estimate ``qe_hat`` -- the torques' part that
moves nothing and only loads the chains against each other.
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

import rapm
from rapm.experiments.batch import run_batch
from rapm.experiments.run import load_experiment
from rapm.simulation.result import metrics
from rapm.studies.internal_torque import rms_internal_torque

AFTER = 0.3
CASES = (
    ("ideal", "circle"),
    ("ideal", "swing"),
    ("realistic", "circle"),
    ("realistic", "swing"),
)
LAWS = ("apd", "coordination_pinv", "coordination_transpose")
LABEL = {
    "apd": "APD",
    "coordination_pinv": "coordination (S⁺)",
    "coordination_transpose": "coordination (Sᵀ, eq. 8)",
}
PAPER = {
    "apd": {"Kp": 35000.0, "Kv": 300.0},
    "coordination_pinv": {"R": 30.0, "P": 100.0, "Kd": 210.0, "map": "pinv"},
    "coordination_transpose": {"R": 30.0, "P": 100.0, "Kd": 210.0, "map": "transpose"},
}


def evaluate(exp, seeds, model) -> list[dict]:
    """Per held-out draw: the figures of the table."""
    rows = run_batch([replace(exp, seed=s) for s in seeds], after=AFTER, keep_series=True)
    out = []
    for seed, m in zip(seeds, rows, strict=True):
        r = m.pop("result")
        whole = metrics(r, after=0.0)
        out.append(
            {
                "seed": int(seed),
                "verdict": m["verdict"],
                "ok": bool(m["ok"]),
                "rms_position_error_m": m["rms_task_error_m"],
                "max_position_error_m": m["max_task_error_m"],
                "rms_orientation_error_rad": m.get("rms_orientation_error_rad"),
                "max_orientation_error_rad": m.get("max_orientation_error_rad"),
                "rms_e_a_rad": float(np.mean(m["rms_tracking_error_rad"]))
                if m["rms_tracking_error_rad"] is not None
                else None,
                "rms_eps_a_rad": float(np.mean(m["rms_coordination_error_rad"]))
                if m["rms_coordination_error_rad"] is not None
                else None,
                "rms_torque_Nm": float(np.sqrt(np.mean(np.square(m["rms_torque_Nm"]))))
                if m["rms_torque_Nm"] is not None
                else None,
                "peak_torque_whole_run_Nm": max(whole["peak_torque_Nm"])
                if whole["peak_torque_Nm"] is not None
                else None,
                "control_energy": m["control_energy"],
                "rms_internal_torque_Nm": rms_internal_torque(model, r, AFTER)
                if r.stable
                else None,
            }
        )
    return out


KEYS = (
    ("rms_position_error_m", 1e3, "RMS position (mm)"),
    ("max_position_error_m", 1e3, "max position (mm)"),
    ("rms_orientation_error_rad", 1e3, "RMS orientation (mrad)"),
    ("max_orientation_error_rad", 1e3, "max orientation (mrad)"),
    ("rms_e_a_rad", 1e3, "RMS e_a (mrad)"),
    ("rms_eps_a_rad", 1e3, "RMS ε_a (mrad)"),
    ("rms_torque_Nm", 1.0, "RMS τ (N·m)"),
    ("peak_torque_whole_run_Nm", 1.0, "peak τ, whole run (N·m)"),
    ("control_energy", 1.0, "∫τᵀτ dt (N²m²s)"),
    ("rms_internal_torque_Nm", 1.0, "RMS internal τ (N·m)"),
)


def cell(rows, key, scale) -> str:
    ok = [r for r in rows if r["ok"] and r[key] is not None]
    if len(ok) < len(rows):
        return f"{len(rows) - len(ok)}/{len(rows)} not ok"
    v = scale * np.array([r[key] for r in ok])
    if key == "rms_internal_torque_Nm" and np.all(np.abs(v) < 1e-12):
        return "< 1e-12"  # none: the law's torques lie in the range of S (rounding only)
    return f"{v.mean():.3g}" if len(v) == 1 else f"{v.mean():.3g} ± {v.std(ddof=1):.2g}"


def main(folder: str) -> int:
    root = Path(folder)
    model = rapm.load_mechanism("4rrr", task="any")
    summary = {"after_s": AFTER, "cases": {}}
    md = []
    for scenario, traj in CASES:
        case = f"{scenario}_{traj}"
        evaluated = {}
        seeds = None
        for law in LAWS:
            if not (root / case / law / "tune.json").exists():  # no feasible candidate
                evaluated[law] = None
                continue
            d = json.loads((root / case / law / "tune.json").read_text())
            s = d["settings"]["heldout_seed_values"]
            assert seeds is None or s == seeds, "the laws' held-out draws differ"
            seeds = s
            tuned = load_experiment(root / case / law / "tuned.toml")
            paper = replace(tuned, controller_options=PAPER[law])
            evaluated[law] = {
                "tuned_options": d["tuned_options"],
                "tuned": evaluate(tuned, seeds, model),
                "paper": evaluate(paper, seeds, model),
                "tuning": {
                    "budget_limit_training": d["budget_limit"],
                    "heldout_budget_limit": d["heldout_budget_limit"],
                    "heldout_budget_holds": d["heldout_budget_holds"],
                    "n_trials": d["n_trials"],
                    "n_feasible": d["n_feasible"],
                },
            }
        summary["cases"][case] = {"heldout_seeds": seeds, "laws": evaluated}
        phi = "φ held at 0" if traj == "circle" else "φ swinging ±0.2 rad"
        md += [
            f"### {scenario} plant, {phi}",
            "",
            f"{len(seeds)} held-out draw(s); mean ± std over draws; t ≥ {AFTER} s except the peak.",
            "",
            "| law | gains | verdicts | " + " | ".join(label for _, _, label in KEYS) + " |",
            "|---|---|---|" + "---|" * len(KEYS),
        ]
        for law in LAWS:
            e = evaluated[law]
            if e is None:
                md.append(
                    f"| {LABEL[law]} | no feasible candidate in the tuning | "
                    + "— | " * len(KEYS)
                    + " |"
                )
                continue
            for which in ("paper", "tuned"):
                rows = e[which]
                opts = PAPER[law] if which == "paper" else e["tuned_options"]
                gains = ", ".join(
                    f"{k} = {v:.4g}" for k, v in opts.items() if isinstance(v, (int, float))
                )
                verdicts = ", ".join(sorted({r["verdict"] for r in rows}))
                cells = " | ".join(cell(rows, k, sc) for k, sc, _ in KEYS)
                md.append(f"| {LABEL[law]}, {which} | {gains} | {verdicts} | {cells} |")
        base = evaluated["apd"]["tuned"] if evaluated["apd"] else None
        for law in LAWS[1:]:
            if evaluated[law] is None or evaluated["apd"] is None:
                continue
            rows = evaluated[law]["tuned"]
            pairs = [(a, b) for a, b in zip(rows, base, strict=True) if a["ok"] and b["ok"]]
            for key, label in (
                ("rms_position_error_m", "RMS position"),
                ("rms_orientation_error_rad", "RMS orientation"),
            ):
                wins = sum(a[key] < b[key] for a, b in pairs)
                md.append(
                    f"- tuned {LABEL[law]} vs tuned APD, {label}: lower on {wins} of "
                    f"{len(pairs)} paired draw(s)"
                    + (
                        f" ({len(rows) - len(pairs)} draw(s) not ok)"
                        if len(pairs) < len(rows)
                        else ""
                    )
                )
        md.append("")
    (root / "summary.json").write_text(json.dumps(summary, indent=1, allow_nan=True) + "\n")
    (root / "summary.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "docs/platform_study"))
