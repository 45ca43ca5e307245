"""One measurement pass of the rapm tree on ``PYTHONPATH``, by thread CPU time: the
controller step inside a compiled loop (as ``bench.kernel_split``), the plant's RK4,
``ctl.step`` from Python, and a paper run (``simulate`` alone and end to end) with
``rk4`` and ``bs3``; each ``(min, median)`` over REPEATS, printed as JSON.

A/B against another tree: alternate fresh processes, e.g.

    for i in 1 2 3; do for t in /path/to/old /path/to/new; do
      (cd $t && PYTHONPATH=src python /path/to/bench_alloc_ab.py 7); done; done

Usage: ``PYTHONPATH=src python scripts/bench_alloc_ab.py [REPEATS]`` (docs/performance.md,
"Allocation-free kernels").
"""

import json
import math
import statistics
import sys
import time
from dataclasses import replace

import numpy as np

from rapm._jit import specialize
from rapm.experiments.run import build, simulate_built
from rapm.simulation.scenario import REALISTIC
from rapm.studies import bench

REP = int(sys.argv[1]) if len(sys.argv) > 1 else 7


def tmin(fn, reps, number=1):
    ts = []
    for _ in range(reps):
        t0 = time.thread_time()
        for _ in range(number):
            fn()
        ts.append((time.thread_time() - t0) / number)
    return min(ts), statistics.median(ts)


out = {}
exp = bench.paper_experiment()
nominal, _p, ctl = build(exp)
P, me = nominal.P, nominal.me
qe, dqe, _ = exp.trajectory.evaluate(0.3)
x = np.concatenate([qe, dqe])
tau = np.array([1.0, -2.0, 0.5])
rec = bench.run(exp, nominal)
qa_rec = np.ascontiguousarray(rec.qa)
inner = ctl
while hasattr(inner, "inner"):
    inner = inner.inner
inner.reset(qa_rec[0])
tc = specialize(bench._time_controller, CTL_STEP=inner.compiled_step())
sig = np.empty(max(sl.stop for sl in inner.signal_names().values()))
steps = len(qa_rec) - 1
data = inner.kernel_data(len(qa_rec))
tc(data, qa_rec, sig, 1)
a, b = tmin(lambda: tc(data, qa_rec, sig, 4), REP)
out["controller_step_us"] = (a / (4 * steps) * 1e6, b / (4 * steps) * 1e6)
bench._time_plant(P, me, x, tau, exp.sample_time, exp.substeps, 1)
a, b = tmin(lambda: bench._time_plant(P, me, x, tau, exp.sample_time, exp.substeps, 200), REP)
out["plant_rk4_us"] = (a / 200 * 1e6, b / 200 * 1e6)

# ctl.step from Python (bench.controller_step_us's setting)
e2 = bench.paper_experiment(scenario=replace(REALISTIC, delay_samples=0, torque_limit=math.inf))
_, plant, c2 = build(e2)
plant.reset(e2.trajectory.evaluate(0.0)[0], np.zeros(2))
qa = plant.measure()
c2.reset(qa)
st = {"k": 0}


def step():
    k = st["k"] = st["k"] % 600 + 1
    c2.step(k, k * e2.sample_time, qa)


for _ in range(2000):
    step()
a, b = tmin(step, REP, 5000)
out["ctl_step_python_us"] = (a * 1e6, b * 1e6)

# whole loop of a paper run (simulate only, setup outside), rk4 and bs3
for integ in ("rk4", "bs3"):
    e3 = replace(exp, integrator=integ, substeps=10 if integ == "rk4" else 1)
    objs = [build(e3) for _ in range(REP + 1)]
    simulate_built(e3, *objs[0])
    ts = []
    for o in objs[1:]:
        t0 = time.thread_time()
        simulate_built(e3, *o)
        ts.append(time.thread_time() - t0)
    out[f"paper_run_simulate_{integ}_ms"] = (min(ts) * 1e3, statistics.median(ts) * 1e3)
    ts = []
    for _ in range(REP):
        t0 = time.thread_time()
        bench.run(e3, nominal)
        ts.append(time.thread_time() - t0)
    out[f"paper_run_end_to_end_{integ}_ms"] = (min(ts) * 1e3, statistics.median(ts) * 1e3)
print(json.dumps(out))
