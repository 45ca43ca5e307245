"""The worked example of docs/controllers.md is real code: written to a module, it
defines a compiled law that runs compiled end to end and equals its interpreted run,
and the simplest protocol example runs through the same loop."""

import importlib
import re
import sys
from pathlib import Path

import numpy as np

from rapm.simulation.loop import simulate
from rapm.simulation.rigid import RigidPlant
from rapm.trajectories import paper_circle

DOC = Path(__file__).parents[1] / "docs" / "controllers.md"


def _blocks():
    return re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)


def test_the_documented_law_compiles_and_runs(tmp_path, shang):
    protocol, law = _blocks()[:2]
    (tmp_path / "doc_laws.py").write_text("import numpy as np\n" + protocol + "\n" + law)
    sys.path.insert(0, str(tmp_path))
    try:
        mod = importlib.import_module("doc_laws")
    finally:
        sys.path.remove(str(tmp_path))
    traj = paper_circle(duration=0.2)
    ctl = mod.MyLaw(shang, traj, 0.002)
    assert ctl.compiled_step() is not None
    a = simulate(RigidPlant(shang), ctl, traj, shang, 0.002)
    b = simulate(
        RigidPlant(shang), mod.MyLaw(shang, traj, 0.002), traj, shang, 0.002, compiled=False
    )
    assert a.stable and np.array_equal(a.tau, b.tau)
    assert a.signals["e_norm"].shape == (len(a.t), 1)
    hold = simulate(
        RigidPlant(shang), mod.Hold(shang, traj, 0.002), traj, shang, 0.002, max_task_error=1.0
    )
    assert hold.stable
