"""Benchmark: the paper's experiment on a virtual robot over UDP, in real time.

For each case (sample period, duration, scenario) it runs

* the offline simulation of the same experiment and scenario (``rapm.experiments.run``),
* the same with the safety layer in the loop (its start ramp changes the first
  ``ramp_time``; everything else it only checks),
* the real-time run: ``rapm virtual-robot`` (rigid plant, the scenario's true machine,
  its own process, pinned to CPU 1) driven by the runner (this process, CPU 0) over UDP,

and prints/writes missed deadlines, p50/p99/max latency and the tracking errors.

    PYTHONPATH=src python scripts/bench_hardware.py [--quick] [--json FILE] [--figure-dir DIR]

Not a test: the figures depend on the machine and on its load (report them with it).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from rapm.control import make_controller
from rapm.experiments.run import Experiment, build, run
from rapm.hardware.runner import RunnerOptions, run_on_robot
from rapm.hardware.safety import SafetyLayer, SafetyLimits
from rapm.hardware.timing import timing_report
from rapm.hardware.udp import UdpRobot
from rapm.mechanism import load_mechanism
from rapm.simulation.loop import simulate
from rapm.simulation.result import metrics
from rapm.simulation.scenario import from_spec
from rapm.trajectories import Circle

OPTIONS = {"map": "pinv"}  # the printed "transpose" map is unstable at 2 ms (README)


def experiment(Ts, T, scenario):
    return Experiment(
        mechanism="shang2009",
        trajectory=Circle(duration=T),
        controller="coordination",
        controller_options=OPTIONS,
        scenario=from_spec(scenario),
        seed=0,
        sample_time=Ts,
        duration=T,
        engine="python",
    )


def summary(r, model, after=0.3):
    m = metrics(r, model.P)
    ms = metrics(r, model.P, after=after)
    return {
        "stable": m["stable"],
        "failure": m["failure"],
        "rms_task_error_mm": 1e3 * m["rms_task_error_m"],
        "max_task_error_mm": 1e3 * m["max_task_error_m"],
        "rms_joint_error_mrad": 1e3 * float(np.sqrt(np.mean(np.square(r.e_a)))),
        "rms_task_error_after_0.3s_mm": 1e3 * (ms["rms_task_error_m"] or np.nan),
        "samples": len(r.t),
        "rms_joint_error_after_0.3s_mrad": 1e3
        * float(np.sqrt(np.mean(np.square(r.e_a[r.t >= after]))))
        if r.t[-1] >= after
        else None,
        "peak_torque_Nm": max(m["peak_torque_Nm"]),
    }


def start_robot(exp, cpu):
    qe0 = exp.trajectory.evaluate(np.array([0.0]))[0][0]
    cmd = [sys.executable, "-m", "rapm.cli.main", "virtual-robot", exp.mechanism,
           "--scenario", exp.scenario.name, "--seed", str(exp.seed), "--port", "0",
           "--period", repr(exp.sample_time), "--at", f"{float(qe0[0])!r},{float(qe0[1])!r}",
           "--once", "--max-idle", "30", "--plant", "rigid"]  # fmt: skip
    if cpu is not None:
        cmd += ["--cpu", str(cpu)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    line = p.stdout.readline()
    port = int(line.split("udp://127.0.0.1:")[1].split()[0])
    return p, port


#: The soak tolerates the stalls of a shared machine (up to ~6 ms measured, a few per
#: minute) so that it measures timing for its whole length; the 1.4 s runs use the
#: defaults (3 stale samples or 3 missed deadlines in a row trip).
SOAK_LIMITS = SafetyLimits(stale_samples=10, max_missed=10)


def case(Ts, T, scenario, cpus=(0, 1)):
    exp = experiment(Ts, T, scenario)
    model = load_mechanism(exp.mechanism)
    out = {"sample_time_s": Ts, "duration_s": T, "scenario": scenario}
    out["safety_watchdog"] = "default" if T < 10 else "soak: stale_samples = max_missed = 10"
    t = time.perf_counter()
    out["offline"] = summary(run(exp, model), model)
    # offline with the safety layer between law and plant (same start ramp)
    nominal, plant, _ = build(exp, model)
    law = make_controller(exp.controller, nominal, exp.trajectory, Ts, **OPTIONS)
    limits = SafetyLimits() if T < 10 else SOAK_LIMITS
    ctl = exp.scenario.wrap_controller(SafetyLayer(law, nominal, exp.trajectory, Ts, limits))
    out["offline_with_safety"] = summary(
        simulate(plant, ctl, exp.trajectory, nominal, Ts, T), model
    )
    out["offline_s"] = time.perf_counter() - t
    proc, port = start_robot(exp, cpus[1])
    try:
        law = make_controller(exp.controller, model, exp.trajectory, Ts, **OPTIONS)
        robot = UdpRobot(f"udp://127.0.0.1:{port}", Ts)
        hr = run_on_robot(robot, law, model, exp.trajectory, Ts, T, limits,
                          options=RunnerOptions(cpu=cpus[0]))  # fmt: skip
        stats, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(10)
    out["realtime"] = summary(hr.result, model)
    out["realtime"]["status"] = hr.status
    out["realtime"]["reason"] = hr.reason
    out["timing"] = timing_report(hr.timing, Ts, RunnerOptions().miss_budget)
    out["runner_setup"] = hr.realtime
    try:
        out["virtual_robot"] = json.loads(stats.strip().splitlines()[-1])
    except (ValueError, IndexError):
        out["virtual_robot"] = stats
    off = out["offline_with_safety"]["rms_task_error_mm"]
    out["rms_task_error_ratio_vs_offline_with_safety"] = out["realtime"]["rms_task_error_mm"] / off
    out["rms_task_error_ratio_vs_offline"] = (
        out["realtime"]["rms_task_error_mm"] / out["offline"]["rms_task_error_mm"]
    )
    return out, hr


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="1.4 s runs only")
    ap.add_argument("--json", help="write every figure here")
    ap.add_argument("--figure-dir", help="write the soak's timing figure here")
    ap.add_argument("--soak", type=float, default=60.0, help="soak duration [s] (60)")
    a = ap.parse_args()
    cases = [(0.002, 1.4, "realistic"), (0.002, 1.4, "ideal"), (0.001, 1.4, "realistic")]
    if not a.quick:
        cases += [(0.002, a.soak, "realistic"), (0.001, a.soak, "realistic")]
    load0 = os.getloadavg()
    res = []
    for Ts, T, sc in cases:
        r, hr = case(Ts, T, sc)
        res.append(r)
        tm, rt = r["timing"], r["realtime"]
        L = tm["latency_us"]
        print(
            f"T_s {Ts * 1e3:g} ms, {T:g} s, {sc}: {rt['status']}; missed {tm['missed_deadlines']}"
            f"/{tm['samples']} ({100 * tm['missed_fraction']:.3f} %), stale {tm['stale_samples']}"
            f"; latency p50 {L['p50']:.0f} p99 {L['p99']:.0f} max {L['max']:.0f} us; RMS task "
            f"err {rt['rms_task_error_mm']:.4f} mm vs offline "
            f"{r['offline']['rms_task_error_mm']:.4f}"
            f" / with safety {r['offline_with_safety']['rms_task_error_mm']:.4f} mm "
            f"(ratio {r['rms_task_error_ratio_vs_offline_with_safety']:.3f}); load "
            f"{os.getloadavg()[0]:.2f}",
            flush=True,
        )
        if a.figure_dir:
            from rapm.plots.timing import timing_figure

            Path(a.figure_dir).mkdir(parents=True, exist_ok=True)
            name = f"timing_{Ts * 1e3:g}ms_{T:g}s_{sc}.png"
            timing_figure(hr.timing, tm, Path(a.figure_dir) / name,
                          f"{T:g} s, T_s = {Ts * 1e3:g} ms, {sc}: {rt['status']}")  # fmt: skip
    doc = {"load_average_start": load0, "load_average_end": os.getloadavg(), "cases": res}
    if a.json:
        Path(a.json).write_text(json.dumps(doc, indent=1, default=float) + "\n")


if __name__ == "__main__":
    main()
