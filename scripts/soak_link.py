"""Soak: `rapm run` against `rapm virtual-robot` at a chosen period, through the CLI, and
the deadline histogram of the run (issue 24, item 9).

    PYTHONPATH=src python scripts/soak_link.py --period 0.001 --duration 60 [--out DIR]

The robot (rigid plant, ideal scenario, CPU 1) and the runner (CPU 0) are separate
processes, both SCHED_FIFO where granted; the experiment is the paper's coordination
controller (``map = "pinv"``) on the paper's circle, repeated for the duration. Prints
one JSON line: the run's exit status, its timing summary (timing.json), the latency
histogram (deadline to command sent, 50 us bins), the robot's counters and the load.
Not a test: the figures depend on the machine and its load (report them with it).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import select
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

EXPERIMENT = """
[experiment]
mechanism = "shang2009"
duration = {T}
sample_time = {Ts}
scenario = "ideal"
[trajectory]
kind = "circle"
duration = {T}
[controller]
kind = "coordination"
map = "pinv"
"""
SAFETY = """
[safety]
stale_samples = 10
max_missed = 10
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--period", type=float, default=0.001)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--out", type=Path, default=None, help="keep the run's files here")
    a = ap.parse_args()
    work = Path(a.out or tempfile.mkdtemp(prefix="rapm-soak-"))
    work.mkdir(parents=True, exist_ok=True)
    (work / "exp.toml").write_text(EXPERIMENT.format(T=a.duration, Ts=a.period))
    (work / "safety.toml").write_text(SAFETY)
    env = {**os.environ}
    py = [sys.executable, "-m", "rapm.cli.main"]
    load0 = os.getloadavg()
    robot = subprocess.Popen(
        [*py, "virtual-robot", "shang2009", "--port", "0", "--at", "0.29,0.29", "--once",
         "--max-idle", "300", "--period", str(a.period), "--cpu", "1"],
        stdout=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    select.select([robot.stdout], [], [], 300)
    port = int(robot.stdout.readline().split("udp://127.0.0.1:")[1].split()[0])
    run = subprocess.run(
        [*py, "run", str(work / "exp.toml"), "--robot", f"udp://127.0.0.1:{port}", "--log",
         str(work / "log.csv"), "--out", str(work / "out"), "--no-figures", "--safety",
         str(work / "safety.toml"), "--cpu", "0"],
        capture_output=True, text=True, env=env,
    )  # fmt: skip
    out, _ = robot.communicate(timeout=60)
    stats = json.loads(out.strip().splitlines()[-1])["virtual_robot"]
    timing = json.loads((work / "out" / "timing.json").read_text())["timing"]
    with open(work / "log.csv") as fh:
        lat = np.array([float(row["rt_latency_us"]) for row in csv.DictReader(fh)])
    edges = np.arange(0, max(2000.0, lat.max() + 50), 50.0)
    hist, _ = np.histogram(lat, edges)
    print(json.dumps({
        "period_s": a.period, "duration_s": a.duration, "exit": run.returncode,
        "summary": [e for e in run.stderr.splitlines() if e.startswith("rapm run:")],
        "load_before_after": [load0, os.getloadavg()],
        "timing": timing,
        "latency_histogram_us": {f"{int(lo)}-{int(lo + 50)}": int(c)
                                 for lo, c in zip(edges[:-1], hist, strict=True) if c},
        "robot": {k: v for k, v in stats.items() if not isinstance(v, dict)},
    }))  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
