"""The compiled closed loop allocates nothing per sample (issue 12): the NRT allocations
of a run (numba's allocation statistics, counted in a fresh process with
``NUMBA_NRT_STATS=1``) are the same for 50 and 400 samples, for the coordination
(``pinv``) and APD laws -- and the other built-ins -- on the rigid plant with the
default (``rk4``) and the ``bs3`` integrator, in the realistic scenario (quantized
encoders, one-sample delay, saturation: every part of the loop body runs)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rapm._jit import JIT_ENABLED

pytestmark = pytest.mark.skipif(not JIT_ENABLED, reason="counts compiled allocations")

SRC = str(Path(__file__).resolve().parents[1] / "src")

LAWS = {
    "coordination_pinv": ("coordination", {"map": "pinv"}),
    "apd": ("apd", {}),
    "computed_torque": ("computed_torque", {}),
    "pd": ("pd", {}),
}
INTEGRATORS = ("rk4", "bs3")
DURATIONS = (0.1, 0.8)  # 50 and 400 samples at 2 ms

# Runs in a fresh interpreter: NRT statistics must be switched on before numba loads.
# Each run is built outside the count and simulated twice (the first call compiles or
# loads the kernels); the second is counted. Setup inside ``simulate`` (reference
# check, plant reset, observer start, kernel records) makes a fixed number of arrays,
# whatever the run's length; anything done per sample would scale with it.
SCRIPT = r"""
import json, sys
from dataclasses import replace
from numba.core.runtime import rtsys
from rapm.experiments.run import Experiment, build, simulate_built
from rapm.simulation.scenario import REALISTIC

laws, integrators, durations = json.loads(sys.argv[1])
out = {}
for name, (kind, opts) in laws.items():
    for integ in integrators:
        for T in durations:
            exp = Experiment(controller=kind, controller_options=opts, scenario=REALISTIC,
                             integrator=integ, substeps=10 if integ == "rk4" else 1,
                             duration=T)
            counts = []
            for _ in range(2):
                nominal, plant, ctl = build(exp)
                s0 = rtsys.get_allocation_stats()
                r = simulate_built(exp, nominal, plant, ctl)
                s1 = rtsys.get_allocation_stats()
                counts.append(s1.alloc - s0.alloc)
            out[f"{name}/{integ}/{T}"] = {"samples": len(r.t), "stable": r.stable,
                                          "failure": r.failure, "alloc": counts[-1]}
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def counts():
    env = dict(os.environ, NUMBA_NRT_STATS="1")
    env["PYTHONPATH"] = SRC + os.pathsep + env.get("PYTHONPATH", "")
    arg = json.dumps([LAWS, INTEGRATORS, DURATIONS])
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT, arg],
        env=env,
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("law", list(LAWS))
def test_allocations_do_not_grow_with_the_samples(counts, law, integrator):
    short, long = (counts[f"{law}/{integrator}/{T}"] for T in DURATIONS)
    # the runs went the whole way (a run stopping early would hide per-sample work)
    assert short["stable"] and long["stable"], (short["failure"], long["failure"])
    assert (short["samples"], long["samples"]) == (51, 401)
    # one allocation per sample would make 350 more; there must be none
    assert long["alloc"] == short["alloc"], (short, long)
