"""Markdown tables of run metrics (what ``rapm reproduce`` prints and writes)."""

from __future__ import annotations

import numpy as np


def _f(x, scale=1.0, fmt="{:.3f}"):
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "—"
    return fmt.format(x * scale)


def verdict_cell(m: dict) -> str:
    """The run's one verdict (:func:`rapm.simulation.verdicts.summary`: ``ok``, or what is
    wrong: diverged, chattering, saturated ...), the same word everywhere it is shown; a
    record without verdicts says only whether it stayed stable."""
    v = m.get("verdict")
    if isinstance(v, str) and v:
        return v
    return "stable" if m.get("stable") else "DIVERGED"


def metrics_table(mets: dict[str, dict], reference: str = "apd") -> str:
    """One row per controller: its verdict, errors (per joint max/RMS summarised),
    torques, energy."""
    head = (
        "| controller | verdict | RMS e_a (10⁻³ rad) | max abs e_a (10⁻³ rad) "
        "| RMS ε_a (10⁻³ rad) | max abs ε_a (10⁻³ rad) | RMS task err (mm) "
        "| max task err (mm) | RMS τ (N·m) | peak τ (N·m) | ∫τᵀτ dt | peak τ / APD |"
    )
    rows = [head, "|" + "---|" * 12]
    ref = mets.get(reference)
    for name, m in mets.items():
        if m.get("rms_tracking_error_rad") is None:
            rows.append(f"| {name} | {verdict_cell(m)} | " + "— | " * 10)
            continue
        ratio = "—"
        if ref and m["stable"] and ref["stable"]:
            ratio = f"{max(m['peak_torque_Nm']) / max(ref['peak_torque_Nm']):.2f}"
        rows.append(
            f"| {name} | {verdict_cell(m)} "
            f"| {' / '.join(_f(v, 1e3, '{:.2f}') for v in m['rms_tracking_error_rad'])} "
            f"| {' / '.join(_f(v, 1e3, '{:.2f}') for v in m['max_tracking_error_rad'])} "
            f"| {' / '.join(_f(v, 1e3, '{:.2f}') for v in m['rms_coordination_error_rad'])} "
            f"| {' / '.join(_f(v, 1e3, '{:.2f}') for v in m['max_coordination_error_rad'])} "
            f"| {_f(m['rms_task_error_m'], 1e3)} | {_f(m['max_task_error_m'], 1e3)} "
            f"| {' / '.join(_f(v, 1, '{:.2f}') for v in m['rms_torque_Nm'])} "
            f"| {' / '.join(_f(v, 1, '{:.2f}') for v in m['peak_torque_Nm'])} "
            f"| {_f(m['control_energy'], 1, '{:.3g}')} | {ratio} |"
        )
    return "\n".join(rows)


def fairness_notes(mets: dict[str, dict], reference: str = "apd") -> list[str]:
    """The paper's fairness rule: say when a controller uses more torque than APD."""
    ref = mets.get(reference)
    out = []
    if not ref or not ref["stable"]:
        return out
    for name, m in mets.items():
        if name == reference:
            continue
        if not m["stable"]:
            out.append(
                f"- {name} is UNSTABLE: {m['failure']}; its numbers cover only the "
                "partial run and are not a result."
            )
            continue
        pk = max(m["peak_torque_Nm"]) / max(ref["peak_torque_Nm"])
        rms = np.mean(m["rms_torque_Nm"]) / np.mean(ref["rms_torque_Nm"])
        en = m["control_energy"] / ref["control_energy"]
        more = [w for w, v in (("peak", pk), ("RMS", rms), ("energy", en)) if v > 1.0]
        verdict = (
            (
                "uses MORE torque than APD (" + ", ".join(more) + ") — the paper's "
                "fairness rule (input not larger than APD's) is violated"
            )
            if more
            else ("stays within APD's torque (the paper's fairness rule holds)")
        )
        out.append(
            f"- {name}: peak τ ×{pk:.2f}, mean RMS τ ×{rms:.2f}, energy ×{en:.2f} "
            f"of APD's: {verdict}."
        )
    return out


def ablation_table(ablation: dict[str, dict[str, dict]]) -> str:
    """Mean RMS joint tracking error (10⁻³ rad) per scenario part and controller."""
    names = list(next(iter(ablation.values())))
    rows = [
        "| plant: ideal + one effect | "
        + " | ".join(f"{n} RMS e_a / max task err (mm)" for n in names)
        + " |",
        "|---|" + "---|" * len(names),
    ]
    for part, mets in ablation.items():
        cells = []
        for n in names:
            m = mets[n]
            if not m["stable"]:
                cells.append("unstable")
            else:
                cells.append(
                    f"{1e3 * np.mean(m['rms_tracking_error_rad']):.3f} / "
                    f"{1e3 * m['max_task_error_m']:.3f}"
                )
        rows.append(f"| {part} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def platform_table(steady: dict[str, dict], whole: dict[str, dict] | None = None) -> str:
    """A platform's runs (metrics with ``rms_orientation_error_rad``): position error
    [mm] and orientation error [10⁻³ rad] apart, RMS and max, over the window of
    ``steady`` (the whole run's in brackets when ``whole`` is given), torques, energy,
    internal torque and the verdict."""
    rows = [
        "| controller | verdict | RMS position err (mm) | max position err (mm) "
        "| RMS orientation err (10⁻³ rad) | max orientation err (10⁻³ rad) "
        "| RMS τ (N·m) | peak τ (N·m) | ∫τᵀτ dt | RMS internal τ (N·m) |",
        "|" + "---|" * 10,
    ]

    def cell(name, key, scale, fmt="{:.3f}"):
        a = _f(steady[name].get(key), scale, fmt)
        if whole is None or name not in whole:
            return a
        return f"{a} ({_f(whole[name].get(key), scale, fmt)})"

    for name, m in steady.items():
        if m.get("rms_tracking_error_rad") is None:
            rows.append(f"| {name} | {verdict_cell(m)} | " + "— | " * 8)
            continue
        tau_rms = float(np.sqrt(np.mean(np.square(m["rms_torque_Nm"]))))
        rows.append(
            f"| {name} | {verdict_cell(m)} "
            f"| {cell(name, 'rms_task_error_m', 1e3)} | {cell(name, 'max_task_error_m', 1e3)} "
            f"| {cell(name, 'rms_orientation_error_rad', 1e3)} "
            f"| {cell(name, 'max_orientation_error_rad', 1e3)} "
            f"| {_f(tau_rms, 1, '{:.2f}')} | {_f(max(m['peak_torque_Nm']), 1, '{:.2f}')} "
            f"| {_f(m['control_energy'], 1, '{:.3g}')} "
            f"| {_f(m.get('rms_internal_torque_Nm'), 1, '{:.2f}')} |"
        )
    return "\n".join(rows)
