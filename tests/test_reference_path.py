"""One source of truth: the same kernels run interpreted (RAPM_DISABLE_JIT=1, in a
subprocess) and compiled give the same closed-loop run to rounding."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from rapm import _jit
from rapm.experiments.run import Experiment, run
from rapm.simulation.scenario import from_spec
from rapm.trajectories import paper_circle

pytestmark = pytest.mark.skipif(not _jit.JIT_ENABLED, reason="needs the compiled path")

CHILD = r"""
import json, sys
import numpy as np
from rapm import _jit
assert not _jit.JIT_ENABLED
from rapm.experiments.run import Experiment, run
from rapm.simulation.scenario import from_spec
from rapm.trajectories import paper_circle
spec = json.loads(sys.argv[1])
exp = Experiment(trajectory=paper_circle(duration=spec["duration"]), controller=spec["kind"],
                 controller_options=spec["options"], scenario=from_spec(spec["scenario"]),
                 seed=3, engine=spec["engine"])
r = run(exp)
np.savez(sys.argv[2], **{k: v for k, v in r.arrays().items()})
"""

CASES = [
    ("apd", {}, "realistic"),
    ("coordination", {"map": "pinv"}, "realistic"),
    ("coordination", {"map": "transpose", "eps_rate": "difference", "friction": "joint"}, "ideal"),
    ("computed_torque", {}, "friction,calibration"),
    ("pd", {}, "ideal"),
]


@pytest.mark.parametrize(("kind", "options", "scenario"), CASES)
def test_interpreted_and_compiled_runs_agree(tmp_path, kind, options, scenario):
    duration = 0.06
    spec = {
        "kind": kind,
        "options": options,
        "scenario": scenario,
        "duration": duration,
        "engine": "python",
    }
    out = tmp_path / "interp.npz"
    env = {**os.environ, "RAPM_DISABLE_JIT": "1"}
    subprocess.run(
        [sys.executable, "-c", CHILD, json.dumps(spec), str(out)], check=True, env=env, timeout=300
    )
    ref = np.load(out)
    exp = Experiment(
        trajectory=paper_circle(duration=duration),
        controller=kind,
        controller_options=options,
        scenario=from_spec(scenario),
        seed=3,
        engine="fast",
    )
    fast = run(exp).arrays()
    assert set(ref.files) == set(fast)
    for key in ("qa", "qe", "dqe", "tau", "qe_hat"):
        a, b = ref[key], fast[key]
        assert a.shape == b.shape, key
        scale = max(float(np.max(np.abs(a))), 1e-12)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12 * scale, err_msg=key)
