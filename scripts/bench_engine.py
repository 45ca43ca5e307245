"""Issue-9 benchmark: the one engine against dc60c32's two loops, side by side in one run.

    python scripts/bench_engine.py [--baseline dc60c32] [--rounds 5] [--json FILE]

Runs, in alternating subprocesses (same machine, same moment, one thread each), the
paper's experiment (realistic scenario, seed 0, rigid plant, 10 RK4 substeps) for APD
and the coordination controller (S+ map) on this tree and on a checkout of the baseline
commit, and reports the median wall time per run and per loop. Then, on this tree:
a user's compiled law of APD's arithmetic (the worked example of docs/controllers.md)
against the built-in APD, per sample (and a verbatim copy of APD's kernel in a user's
module: the engine's cost of a law being external); and a user's Python law (zero
torque) through the interpreted loop, per sample, beside the plant's own compiled cost per sample.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: How the user's copy of APD is compiled: what rapm's inline_kernel does, spelled in numba.
NJIT = '@njit(cache=True, nogil=True, error_model="numpy", inline="always")'


TIMER = textwrap.dedent(
    """
    import json, statistics, sys, time
    from rapm.experiments.run import Experiment, run, build
    from rapm.simulation.loop import simulate
    from rapm.simulation.scenario import REALISTIC
    from rapm.mechanism import load_mechanism
    out = {}
    model = load_mechanism("shang2009")
    laws = (("apd", "apd", {}), ("coordination_pinv", "coordination", {"map": "pinv"}))
    for name, kind, opts in laws:
        exp = Experiment(controller=kind, controller_options=opts, scenario=REALISTIC, seed=0)
        run(exp, model)  # compile / warm
        ts = []
        for _ in range(int(sys.argv[1])):
            t0 = time.perf_counter()
            run(exp, model)
            ts.append(time.perf_counter() - t0)
        nominal, plant, ctl = build(exp, model)
        try:
            from rapm.simulation.fast_loop import simulate_fast as loop
        except ImportError:
            loop = simulate
        loop(plant, ctl, exp.trajectory, nominal, exp.sample_time)
        tl = []
        for _ in range(int(sys.argv[1])):
            t0 = time.perf_counter()
            loop(plant, ctl, exp.trajectory, nominal, exp.sample_time)
            tl.append(time.perf_counter() - t0)
        out[name] = {"run_ms": statistics.median(ts) * 1e3, "loop_ms": statistics.median(tl) * 1e3}
    print(json.dumps(out))
    """
)


def _time_tree(src: Path, reps: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src), "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    env.pop("NUMBA_CACHE_DIR", None)
    p = subprocess.run(
        [sys.executable, "-c", TIMER, str(reps)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(p.stdout.strip().splitlines()[-1])


def engine_vs_baseline(baseline: str, rounds: int, reps: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        tar = subprocess.run(
            ["git", "-C", str(ROOT), "archive", baseline, "src"], capture_output=True, check=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=tar, check=True)
        base_src = Path(tmp) / "src"
        rows = {"this_tree": [], baseline: []}
        for _ in range(rounds):  # alternate, so both see the same machine load
            rows["this_tree"].append(_time_tree(ROOT / "src", reps))
            rows[baseline].append(_time_tree(base_src, reps))
    out = {}
    for tree, rs in rows.items():
        out[tree] = {
            law: {k: sorted(r[law][k] for r in rs)[len(rs) // 2] for k in rs[0][law]}
            for law in rs[0]
        }
    return out


def per_sample(samples: int = 701) -> dict:
    """User laws on this tree, per sample [us] (single thread)."""
    import importlib
    import re
    import statistics
    import time

    import numpy as np

    from rapm.control import Law
    from rapm.experiments.run import Experiment, build, run
    from rapm.mechanism import load_mechanism
    from rapm.simulation.loop import simulate
    from rapm.simulation.rigid import RigidPlant
    from rapm.simulation.scenario import REALISTIC
    from rapm.trajectories import paper_circle

    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "docs/controllers.md").read_text(), re.S)
    tmp = Path(tempfile.mkdtemp())
    (tmp / "doc_law_bench.py").write_text("import numpy as np\n" + blocks[0] + blocks[1])
    src = (ROOT / "src/rapm/control/apd.py").read_text()
    body = src[src.index("@inline_kernel\ndef apd_torque") : src.index("class APD(Law):")]
    (tmp / "user_apd_bench.py").write_text(
        "import numpy as np\nfrom numba import njit\nfrom rapm.control import Law\n"
        "from rapm.control.apd import APDParams, pd_gains\n"
        "from rapm.dynamics.distribution import distribute_min_norm\n"
        "from rapm.dynamics.friction import add_compensation\n"
        "from rapm.dynamics.task import task_terms\n\n"
        + body.replace("@inline_kernel", NJIT).replace("@kernel", NJIT)
        + "\n\nclass UserAPD(Law):\n    name = 'user_apd'\n    Params = APDParams\n"
        "    kernel = apd_step\n\n    def kernel_params(self):\n"
        "        return pd_gains(self.params)\n"
    )
    sys.path.insert(0, str(tmp))
    mod = importlib.import_module("doc_law_bench")
    user_apd = importlib.import_module("user_apd_bench")
    model = load_mechanism("shang2009")
    traj = paper_circle()

    def med(fn, reps=15):
        fn()
        ts = []
        for _ in range(reps):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
        return statistics.median(ts)

    out = {}
    exp = Experiment(controller="apd", scenario=REALISTIC, seed=0)
    nominal, plant, ctl = build(exp, model)
    out["builtin_apd_loop_us_per_sample"] = (
        med(lambda: simulate(plant, ctl, traj, nominal, 0.002)) / samples * 1e6
    )
    clone = REALISTIC.wrap_controller(user_apd.UserAPD(model, traj, 0.002))
    out["user_apd_clone_loop_us_per_sample"] = (
        med(lambda: simulate(plant, clone, traj, nominal, 0.002)) / samples * 1e6
    )
    out["user_apd_clone_over_builtin"] = (
        out["user_apd_clone_loop_us_per_sample"] / out["builtin_apd_loop_us_per_sample"]
    )
    user = REALISTIC.wrap_controller(mod.MyLaw(model, traj, 0.002))
    out["user_compiled_law_loop_us_per_sample"] = (
        med(lambda: simulate(plant, user, traj, nominal, 0.002)) / samples * 1e6
    )
    out["user_compiled_over_builtin"] = (
        out["user_compiled_law_loop_us_per_sample"] / out["builtin_apd_loop_us_per_sample"]
    )

    class Zero(Law):
        name = "zero"

        def law(self, k, est, ref):
            return np.zeros(self.n)

    class ZeroProtocol:  # the simplest protocol: no observer at all
        name = "zero_protocol"

        def __init__(self, n):
            self.n = n
            self._z = np.zeros(n)

        def reset(self, qa):
            pass

        def step(self, k, t, qa):
            return self._z

        def signals(self):
            return {}

    rigid = RigidPlant(model)
    zp = ZeroProtocol(model.n)
    t_zero_protocol = (
        med(lambda: simulate(rigid, zp, traj, model, 0.002, max_task_error=1.0), 5) / samples * 1e6
    )
    t_zero_law = med(
        lambda: simulate(rigid, Zero(model, traj, 0.002), traj, model, 0.002, max_task_error=1.0),
        5,
    )
    # the plant's own compiled cost per sample: the compiled loop with the zero kernel law
    t_plant = out["builtin_apd_loop_us_per_sample"]
    out["python_protocol_law_us_per_sample"] = t_zero_protocol
    out["python_law_on_Law_base_us_per_sample"] = t_zero_law / samples * 1e6
    out["compiled_paper_run_us_per_sample_for_reference"] = t_plant
    r = run(Experiment(controller="apd", scenario=REALISTIC, seed=0))
    out["apd_rms_task_error_m_check"] = float(np.sqrt(np.mean(np.sum(r.e_task**2, axis=1))))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="dc60c32")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--reps", type=int, default=15)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    res = {"side_by_side": engine_vs_baseline(a.baseline, a.rounds, a.reps), **per_sample()}
    text = json.dumps(res, indent=1)
    print(text)
    if a.json:
        Path(a.json).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
