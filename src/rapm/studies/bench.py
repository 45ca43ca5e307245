"""``rapm bench``: the performance figures of issue #6, measured in one run.

Every figure is a median over repeats after a warm-up (compilation and first-call
costs excluded), timed with :func:`time.perf_counter`. The record holds the machine
(platform, cores, CPU model, load average at the start) and the versions, so a number
is never read without the conditions that produced it.

The unit "paper run" is one closed-loop run of the paper's experiment: the
coordination controller (map ``S^+``, paper gains R = 30, P = 100, Kd = 210) on the
paper's circle (1.4 s, T_s = 2 ms, 701 samples, the default integrator: bs3) on a plant
drawn from the realistic scenario, through :func:`rapm.experiments.run.run` (setup,
compiled loop, result) -- the same thing ``rapm reproduce`` runs three times.
"""

from __future__ import annotations

import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np

from .._jit import JIT_ENABLED, kernel, specialize
from ..control.observer import observe
from ..experiments.batch import run_batch, seeded
from ..experiments.run import Experiment, build, run
from ..mechanism import load_mechanism
from ..mechanism.kernels.point import task_model
from ..results.output import provenance
from ..simulation.integrators import BS3_TOL, bs3_advance_tol, rk4_advance
from ..simulation.loop import simulate
from ..simulation.scenario import REALISTIC
from .reproduce import PAPER_CONTROLLERS

#: Targets of issue #12 (set on the 2-core Intel VM of BENCHMARKS.md; the bench reports
#: the machine, so a figure from another machine is read against its own "before"):
#: key -> (comparison, value).
TARGETS = {
    "controller_step_us": ("<=", 2.0),
    "paper_run_ms": ("<=", 2.0),
    "batch_runs_per_s": (">=", 1000.0),
    "mujoco_ratio_matched_accuracy": (">=", 8.0),
    "help_s": ("<=", 0.25),
    "first_run_s": ("<=", 10.0),
    "batch_peak_memory_mb": ("<=", 300.0),
}

#: Steps per 2 ms sample scanned for the MuJoCo comparison (RK4 and implicitfast), and
#: rapm's RK4 substeps scanned for its cheapest setting meeting the contract.
MUJOCO_SCAN = {"RK4": (5, 6, 7, 8, 10), "implicitfast": (10, 100)}
RAPM_SCAN = (5, 6, 8, 10)
#: MuJoCo with its step chosen per sample (:func:`.mujoco_baseline.sample_steps`): RK4,
#: one step of T_s unless an active joint rate is below ``near_zero`` [rad/s] at the
#: sample's start, then ``fine`` steps; the thresholds scanned.
MUJOCO_SELECT_FINE = 8
MUJOCO_SELECT_SCAN = (0.02, 0.05, 0.1, 0.2)

#: What the MuJoCo ratio's range means (``mujoco_ratio_range``).
MUJOCO_RATIO_DEFINITION = (
    "CPU time of one paper run (coordination pinv, realistic, seed 0, 1.4 s) on a plain "
    "MuJoCo loop (exported MJCF, controller from Python every 2 ms, mj_step between, "
    "rapm's friction in a compiled passive callback) over rapm's (run(exp), fast engine, "
    "set-up included), one thread each; low = MuJoCo at its cheapest setting meeting "
    "one-sample max |dqa| <= 1e-6 rad, its per-sample step choice included, against rapm "
    "at its cheapest meeting it; high = the largest of that and the fixed-step ratios "
    "(same integrator RK4 at 0.2 ms both; each at its cheapest fixed step meeting the "
    "contract)"
)


def paper_experiment(seed: int = 0, **changes) -> Experiment:
    kind, opts = PAPER_CONTROLLERS["coordination_pinv"]
    exp = Experiment(controller=kind, controller_options=dict(opts), scenario=REALISTIC, seed=seed)
    return replace(exp, **changes) if changes else exp


def _median_time(fn, repeats: int, number: int = 1, warmup: int = 1) -> float:
    """Median over ``repeats`` of the time [s] of one call of ``fn`` (``number`` calls per
    repeat, averaged), after ``warmup`` untimed calls."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return statistics.median(times)


def machine() -> dict:
    cpu = ""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        cpu = platform.processor()
    try:
        load = list(os.getloadavg())
    except OSError:
        load = None
    return {
        "platform": platform.platform(),
        "cpu": cpu,
        "nproc": os.cpu_count(),
        "load_average_at_start": load,
        "jit": JIT_ENABLED,
    }


def versions() -> dict:
    out = provenance()
    try:
        import mujoco

        out["mujoco"] = mujoco.__version__
    except ImportError:
        out["mujoco"] = None
    return out


# ---------------------------------------------------------------- kernel split
@kernel
def _time_plant(P, me, x, tau, Ts, substeps, reps):
    s = 0.0
    for _ in range(reps):
        y, _st = rk4_advance(P, me, x, tau, Ts, substeps, True, 1e-3)
        s += y[0]
    return s


@kernel
def _time_plant_bs3(P, me, x, tau, Ts, reps):
    s = 0.0
    for _ in range(reps):
        y, _st, _ne = bs3_advance_tol(P, me, x, tau, Ts, 1, True, 1e-3, BS3_TOL)
        s += y[0]
    return s


@kernel
def _time_observer(P, qa, qe, dqa, Ts, reps):
    """The observer over a recorded encoder series ``qa`` (N+1, n), each step started
    from the previous estimate, as in the loop (quantized, inconsistent readings: the
    Gauss-Newton FK takes ~5 iterations, not the 1 of consistent ones)."""
    s = 0.0
    for _ in range(reps):
        q = qe.copy()
        d = dqa.copy()
        for k in range(1, qa.shape[0]):
            q, _r, d, _v, _st = observe(P, qa[k], qa[k - 1], q, d, Ts, 0.0)
            s += q[0]
    return s


def _time_controller(ctl, qa, sig, reps):
    """Template (``CTL_STEP`` bound to a law's compiled step): the whole controller step
    (observer + law) over a recorded encoder series, inside one compiled loop."""
    s = 0.0
    tau = np.empty(qa.shape[1])
    for _ in range(reps):
        for k in range(1, qa.shape[0]):
            CTL_STEP(ctl, k, qa[k], tau, sig)  # noqa: F821
            s += tau[0]
    return s


@kernel
def _time_model(P, me, qe, dqe, reps):
    s = 0.0
    for _ in range(reps):
        Me, _c, _s, _d, _qa, _p, _dq, _b, _g = task_model(P, me, qe, dqe)
        s += Me[0, 0]
    return s


@kernel
def _replay_rk4(P, me, X, TAU, dt, substeps):
    """The plant's RK4 over a recorded run: one sample from each state (N, 4) under its
    held torque (N, n)."""
    s = 0.0
    for k in range(X.shape[0] - 1):
        y, _st = rk4_advance(P, me, X[k], TAU[k], dt, substeps, True, 1e-3)
        s += y[0]
    return s


@kernel
def _replay_bs3(P, me, X, TAU, dt):
    """:func:`_replay_rk4` for the ``bs3`` integrator; returns its evaluations."""
    nev = 0
    for k in range(X.shape[0] - 1):
        _y, _st, ne = bs3_advance_tol(P, me, X[k], TAU[k], dt, 1, True, 1e-3, BS3_TOL)
        nev += ne
    return nev


def kernel_split(exp: Experiment, repeats: int, reps: int) -> dict:
    """Per sample [us], timed inside compiled loops (no Python dispatch): the plant's
    RK4 advance (10 substeps x 4 forward dynamics) and bs3 advance from one state of
    the run (a smooth one: one bs3 step; along a whole run bs3 costs more where the
    friction switches, see ``mujoco_comparison``'s plant-kernel rows), the observer and the whole
    controller step (observer + law) over the encoder series of a recorded paper run,
    and one task-model evaluation (IK, S, Me, Ce, with angles)."""
    nominal, _plant, ctl = build(exp)
    P, me = nominal.P, nominal.me
    qe = exp.trajectory.evaluate(0.3)[0]
    dqe = exp.trajectory.evaluate(0.3)[1]
    x = np.concatenate([qe, dqe])
    tau = np.array([1.0, -2.0, 0.5])
    rec = run(exp, nominal)
    qa_rec = np.ascontiguousarray(rec.qa)
    inner = ctl
    while hasattr(inner, "inner"):
        inner = inner.inner
    inner.reset(qa_rec[0])
    qe0 = inner.observer.data.qe_prev.copy()
    time_controller = specialize(_time_controller, CTL_STEP=inner.compiled_step())
    sig = np.empty(max(sl.stop for sl in inner.signal_names().values()))
    steps = len(qa_rec) - 1
    args = {
        "plant_rk4_us": (_time_plant, (P, me, x, tau, exp.sample_time, 10), 1),
        "plant_bs3_us": (_time_plant_bs3, (P, me, x, tau, exp.sample_time), 1),
        "observer_us": (
            _time_observer,
            (P, qa_rec, qe0, np.zeros(nominal.n), exp.sample_time),
            steps,
        ),
        "controller_step_us": (
            time_controller,
            (inner.kernel_data(len(qa_rec)), qa_rec, sig),
            steps,
        ),
        "task_model_us": (_time_model, (P, me, qe, dqe), 1),
    }
    out = {}
    for key, (fn, a, per) in args.items():
        r = max(1, reps // 50) if per > 1 else reps  # passes over the recorded run
        fn(*a, 1)
        out[key] = _median_time(lambda fn=fn, a=a, r=r: fn(*a, r), repeats) / (r * per) * 1e6
    out["forward_dynamics_us"] = out["plant_rk4_us"] / (4 * 10)
    return out


# -------------------------------------------------------------------- figures
def controller_step_us(repeats: int, number: int) -> float:
    """One coordination-controller step from Python: ``ctl.step(k, t, qa)`` (observer
    FK from all encoders, S, Me, Ce, the law, the distribution)."""
    exp = paper_experiment(scenario=replace(REALISTIC, delay_samples=0, torque_limit=math.inf))
    _, plant, ctl = build(exp)
    plant.reset(exp.trajectory.evaluate(0.0)[0], np.zeros(2))
    qa = plant.measure()
    ctl.reset(qa)
    state = {"k": 0}

    def step():
        k = state["k"] = state["k"] % 600 + 1
        ctl.step(k, k * exp.sample_time, qa)

    return _median_time(step, repeats, number, warmup=number) * 1e6


def model_eval_us(repeats: int, number: int) -> float:
    """IK + S + Me + Ce at one configuration from Python (``task_model``)."""
    exp = paper_experiment()
    nominal, _, _ = build(exp)
    qe, dqe, _ = exp.trajectory.evaluate(0.3)
    P, me = nominal.P, nominal.me
    return _median_time(lambda: task_model(P, me, qe, dqe), repeats, number, warmup=number) * 1e6


def paper_run(repeats: int) -> dict:
    """One paper run end to end (``run(exp, model)``, as ``rapm reproduce`` calls it),
    its two parts (``build``: model, scenario draw, trajectory check, controller with
    its reference table; the compiled loop alone) and the same run on the Python loop."""
    exp = paper_experiment()
    model = load_mechanism(exp.mechanism)
    py = replace(exp, engine="python")
    out = {"paper_run_ms": _median_time(lambda: run(exp, model), repeats) * 1e3}
    out["paper_run_setup_ms"] = _median_time(lambda: build(exp, model), repeats) * 1e3
    nominal, plant, ctl = build(exp, model)
    out["paper_run_loop_ms"] = (
        _median_time(
            lambda: simulate(plant, ctl, exp.trajectory, nominal, exp.sample_time), repeats
        )
        * 1e3
    )
    out["paper_run_python_engine_ms"] = _median_time(lambda: run(py, model), 1, warmup=0) * 1e3
    r_fast, r_py = run(exp), run(py)
    out["fast_equals_python"] = bool(
        np.array_equal(r_fast.tau, r_py.tau) and np.array_equal(r_fast.qe, r_py.qe)
    )
    return out


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def batch(n: int, key: str = "batch") -> tuple[dict, list]:
    """``n`` paper runs (seeds from ``SeedSequence(2009)``) on all cores."""
    base = paper_experiment()
    exps = seeded(base, n, root_seed=2009)
    run_batch(exps[: 2 * (os.cpu_count() or 1)])  # warm-up
    rss0 = _rss_mb()
    c0 = time.process_time()
    t0 = time.perf_counter()
    res = run_batch(exps)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    stable = sum(1 for m in res if m["stable"])
    out = {
        f"{key}_runs": n,
        f"{key}_workers": os.cpu_count(),
        f"{key}_runs_per_s": n / wall,
        f"{key}_cpu_ms_per_run": cpu / n * 1e3,
        f"{key}_stable_runs": stable,
    }
    out["batch_peak_memory_mb"] = _rss_mb()
    out["batch_rss_before_mb"] = rss0
    return out, res


def mujoco_run(quick: bool) -> dict:
    exp = paper_experiment(plant="mujoco")
    if quick:
        exp = replace(exp, duration=0.1)
    try:
        import rapm.mujoco  # noqa: F401

        build(exp)
    except Exception as exc:  # not importable / not installed: say so, never fake it
        return {"mujoco_run_ms": None, "mujoco_note": f"unavailable: {exc}"}
    t = _median_time(lambda: run(exp), 1 if quick else 3, warmup=1)
    scale = 1.4 / 0.1 if quick else 1.0
    note = (
        "quick: a 0.1 s run scaled to 1.4 s" if quick else "full 1.4 s run, Python loop, same ctl"
    )
    return {"mujoco_run_ms": t * 1e3 * scale, "mujoco_note": note}


def _thread_time(fn, repeats: int) -> tuple[float, float]:
    """Median over ``repeats`` of ``(thread CPU time, wall time)`` [s] of ``fn()`` (one
    warm-up call first). Thread CPU time is what a shared machine distorts least."""
    fn()
    cpu, wall = [], []
    for _ in range(repeats):
        c0, w0 = time.thread_time(), time.perf_counter()
        fn()
        cpu.append(time.thread_time() - c0)
        wall.append(time.perf_counter() - w0)
    return statistics.median(cpu), statistics.median(wall)


def platform_mujoco_run(quick: bool) -> dict:
    """The 4-RRR platform's APD example (examples/4rrr_apd_circle.toml's circle, the
    realistic scenario) on MujocoPlant (Python loop; rapm's friction per RK4 stage from
    Python) and on the rigid platform plant (fast engine): both run times [ms] and their
    ratio (median wall time, setup included, as ``mujoco_run_ms``)."""
    from ..trajectories import Circle

    T = 0.1 if quick else 1.4
    traj = Circle(center=(0.3, 0.3, 0.0), radius=0.03, speed=0.15, duration=T, ramp=0.2 * T / 1.4)
    exp = Experiment(mechanism="4rrr", trajectory=traj, scenario=REALISTIC, plant="mujoco")
    try:
        import rapm.mujoco  # noqa: F401

        build(exp)
    except Exception as exc:  # not importable / not installed: say so, never fake it
        return {"platform_mujoco_ratio": None, "platform_mujoco_note": f"unavailable: {exc}"}
    reps = 1 if quick else 3
    t_mj = _median_time(lambda: run(exp), reps, warmup=1)
    t_rg = _median_time(lambda: run(replace(exp, plant="rigid")), reps, warmup=1)
    return {
        "platform_mujoco_run_ms": t_mj * 1e3,
        "platform_rigid_run_ms": t_rg * 1e3,
        "platform_mujoco_ratio": t_mj / t_rg,
        "platform_mujoco_note": f"4rrr APD circle, realistic, {T:g} s",
    }


def mujoco_comparison(quick: bool, log=None) -> dict:
    """rapm single thread against a plain MuJoCo loop single thread
    (:mod:`rapm.studies.mujoco_baseline`: exported MJCF, the controller from Python every 2 ms,
    ``mj_step(m, d, nstep)``, rapm's friction law per MuJoCo force evaluation through a
    compiled ``mjcb_passive``), on the paper run, coordination "pinv", realistic, seed 0:

    (a) at the same integrator and step: RK4 at 0.2 ms in both;
    (b) each at its cheapest scanned setting meeting the accuracy contract: one-sample
        max |delta qa| <= 1e-6 rad against the same converged reference (RK4 x 200,
        :mod:`rapm.studies.accuracy`), with the same friction law.

    Times are per run of the closed loop (rapm: ``run(exp)``, fast engine, setup
    included; MuJoCo: the loop, its setup not counted), median thread CPU time (and
    wall time) over repeats; the ratios use CPU time, one thread each.
    """
    log = log or (lambda s: None)
    try:
        from ..mujoco.mjcf import require_mujoco
        from . import mujoco_baseline as plain_loop

        require_mujoco()
    except Exception as exc:  # not installed: say so, never fake it
        return {"mujoco_comparison": {"note": f"unavailable: {exc}"}}
    from .accuracy import CONTRACT_RAD, one_sample_errors, reference

    exp = paper_experiment()
    ref = reference(exp)
    reps = 1 if quick else 5
    Ts = exp.sample_time
    model = load_mechanism(exp.mechanism)
    rapm_rows, mj_rows = {}, {}
    scan = [("rk4", sub) for sub in ((10,) if quick else RAPM_SCAN)] + [("bs3", 1)]
    for integ, sub in scan:
        e = float(np.max(one_sample_errors(ref, integ, sub)))
        ex = paper_experiment(integrator=integ, substeps=sub)
        cpu, wall = _thread_time(lambda ex=ex: run(ex, model), reps)
        key = f"{integ}/{sub}" if integ == "rk4" else integ
        rapm_rows[key] = {"one_sample_rad": e, "cpu_ms": cpu * 1e3, "wall_ms": wall * 1e3}
        log(f"  rapm {key}: {e:.2e} rad, {cpu * 1e3:.2f} ms")
    scan = {"RK4": (10,)} if quick else MUJOCO_SCAN
    for integ, steps in scan.items():
        for n in steps:
            h = Ts / n
            plant = plain_loop.make_plant(ref.mechanism, h, integ)
            e = float(np.max(plain_loop.one_sample_errors(ref, h, integ, plant)))
            row = {"one_sample_rad": e, "timestep_s": h}
            cpu, wall = _thread_time(
                lambda h=h, integ=integ, plant=plant: plain_loop.closed_loop(exp, h, integ, plant),
                reps,
            )
            row.update(cpu_ms=cpu * 1e3, wall_ms=wall * 1e3)
            mj_rows[f"{integ}/{n}"] = row
            log(f"  mujoco {integ}/{n}: {e:.2e} rad, {cpu * 1e3:.1f} ms")
    select_rows = {}
    fine = MUJOCO_SELECT_FINE
    plant = plain_loop.make_plant(ref.mechanism, Ts / fine, "RK4")
    for nz in (MUJOCO_SELECT_SCAN[1],) if quick else MUJOCO_SELECT_SCAN:
        steps: list = []
        e = float(
            np.max(
                plain_loop.one_sample_errors(
                    ref, Ts / fine, "RK4", plant, near_zero=nz, fine=fine, steps_out=steps
                )
            )
        )
        loop = plain_loop.closed_loop(exp, Ts / fine, "RK4", plant, near_zero=nz, fine=fine)
        cpu, wall = _thread_time(
            lambda nz=nz: plain_loop.closed_loop(
                exp, Ts / fine, "RK4", plant, near_zero=nz, fine=fine
            ),
            reps,
        )
        key = f"RK4/1-or-{fine} below {nz:g} rad/s"
        select_rows[key] = {
            "one_sample_rad": e,
            "near_zero_rad_s": nz,
            "fine_steps": fine,
            "steps_per_sample_reference": float(np.mean(steps)),
            "steps_per_sample_run": float(loop["nstep"]),
            "cpu_ms": cpu * 1e3,
            "wall_ms": wall * 1e3,
        }
        log(f"  mujoco {key}: {e:.2e} rad, {np.mean(steps):.2f} steps, {cpu * 1e3:.1f} ms")

    # the plant kernel alone along the reference run: RK4/10 against bs3
    X, TAU = np.ascontiguousarray(ref.x), np.ascontiguousarray(ref.tau)
    P, me = ref.mechanism.P, ref.mechanism.me
    plant_only = {}
    for key, call in (
        ("rk4/10", lambda: _replay_rk4(P, me, X, TAU, Ts, 10)),
        ("bs3", lambda: _replay_bs3(P, me, X, TAU, Ts)),
    ):
        cpu, _ = _thread_time(call, 3 if quick else 7)
        integ, sub = ("rk4", 10) if key == "rk4/10" else ("bs3", 1)
        e = float(np.max(one_sample_errors(ref, integ, sub)))
        plant_only[key] = {"one_sample_rad": e, "plant_cpu_ms": cpu * 1e3}
        log(f"  rapm plant kernel {key}: {e:.2e} rad, {cpu * 1e3:.2f} ms")

    def cheapest(rows):
        ok = {k: r for k, r in rows.items() if r["one_sample_rad"] <= CONTRACT_RAD}
        return min(ok, key=lambda k: ok[k]["cpu_ms"]) if ok else None

    a_r, a_m = rapm_rows["rk4/10"], mj_rows["RK4/10"]
    out = {
        "rapm": rapm_rows,
        "mujoco": mj_rows,
        "rapm_plant_kernel_only": plant_only,
        "contract_rad": CONTRACT_RAD,
        "same_integrator": {"rapm": "rk4/10", "mujoco": "RK4/10"},
        "ratio_same_integrator": a_m["cpu_ms"] / a_r["cpu_ms"],
        "ratio_same_integrator_wall": a_m["wall_ms"] / a_r["wall_ms"],
    }
    br, bm = cheapest(rapm_rows), cheapest(mj_rows)
    out["matched_accuracy"] = {"rapm": br, "mujoco": bm}
    if br and bm:
        out["ratio_matched_accuracy"] = mj_rows[bm]["cpu_ms"] / rapm_rows[br]["cpu_ms"]
        out["ratio_matched_accuracy_wall"] = mj_rows[bm]["wall_ms"] / rapm_rows[br]["wall_ms"]
    else:
        out["ratio_matched_accuracy"] = None
    out["mujoco_step_selection"] = select_rows
    bs = cheapest(select_rows)
    out["step_selection"] = {"rapm": br, "mujoco": bs}
    out["ratio_step_selection"] = (
        select_rows[bs]["cpu_ms"] / rapm_rows[br]["cpu_ms"] if br and bs else None
    )
    out["ratio_range"] = ratio_range(out)
    out["ratio_definition"] = MUJOCO_RATIO_DEFINITION
    return {
        "mujoco_comparison": out,
        "mujoco_ratio_same_integrator": out["ratio_same_integrator"],
        "mujoco_ratio_matched_accuracy": out["ratio_matched_accuracy"],
        "mujoco_ratio_step_selection": out["ratio_step_selection"],
        "mujoco_ratio_range": out["ratio_range"],
    }


def ratio_range(out: dict) -> list | None:
    """``[low, high]`` of the MuJoCo ratio (see :data:`MUJOCO_RATIO_DEFINITION`): the
    least and the largest of the defined ratios (same integrator, matched accuracy at a
    fixed step, matched accuracy with MuJoCo's per-sample step choice)."""
    keys = ("ratio_same_integrator", "ratio_matched_accuracy", "ratio_step_selection")
    vals = [out[k] for k in keys if out.get(k) is not None]
    return [min(vals), max(vals)] if vals else None


def single_core_peak() -> dict:
    """Measured double-precision GFLOP/s on one core: numpy matmul (OpenBLAS, one
    thread, in a child process) and a compiled scalar multiply-add loop."""
    code = (
        "import numpy as np, time\n"
        "a = np.random.rand(1500, 1500); b = np.random.rand(1500, 1500); a @ b\n"
        "ts = []\n"
        "for _ in range(5):\n"
        "    t = time.perf_counter(); a @ b; ts.append(time.perf_counter() - t)\n"
        "print(2 * 1500**3 / min(ts) / 1e9)\n"
    )
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    try:
        out = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
        )
        matmul = float(out.stdout.strip())
    except (subprocess.SubprocessError, ValueError):
        matmul = None
    _scalar_fma(10)
    n = 20_000_000
    t = _median_time(lambda: _scalar_fma(n), 3)
    return {"matmul_gflops_1core": matmul, "scalar_dependent_gflops_1core": 8 * n / t / 1e9}


@kernel
def _scalar_fma(n):
    # four independent multiply-add chains (no SIMD: what the scalar kernels can reach)
    a = 1.0
    b = 1.1
    c = 1.2
    d = 1.3
    for _ in range(n):
        a = a * 0.999999 + 1e-7
        b = b * 0.999999 + 1e-7
        c = c * 0.999999 + 1e-7
        d = d * 0.999999 + 1e-7
    return a + b + c + d


def startup(quick: bool) -> dict:
    """``rapm --help`` (median wall time of a fresh process, 5 runs) and, unless
    ``quick``, the first paper run of a fresh process with an empty kernel cache (wall
    time: compilation included, as a new user meets it)."""
    import tempfile

    exe = [sys.executable, "-c", "import sys; from rapm.cli.main import main; sys.exit(main())"]
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    walls = []
    for _ in range(2 if quick else 5):
        t0 = time.perf_counter()
        subprocess.run([*exe, "--help"], env=env, capture_output=True, check=True, timeout=60)
        walls.append(time.perf_counter() - t0)
    out = {"help_s": statistics.median(walls)}
    if quick:
        out["first_run_s"] = None
        out["first_run_note"] = "not measured with --quick (a cold compile takes seconds)"
        return out
    code = (
        "import time; t = time.perf_counter()\n"
        "from rapm.studies.bench import paper_experiment\n"
        "from rapm.experiments.run import run\n"
        "run(paper_experiment())\n"
        "print(time.perf_counter() - t)\n"
    )
    with tempfile.TemporaryDirectory() as cache:
        c = subprocess.run(
            [sys.executable, "-c", code],
            env=dict(env, NUMBA_CACHE_DIR=cache),
            capture_output=True,
            text=True,
            timeout=600,
        )
    try:
        out["first_run_s"] = float(c.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        out["first_run_s"] = None
        out["first_run_note"] = (c.stderr or c.stdout)[-500:]
    return out


def check_targets(res: dict) -> dict:
    out = {}
    for key, (op, target) in TARGETS.items():
        v = res.get(key)
        if v is None:
            out[key] = None
        else:
            out[key] = bool(v <= target) if op == "<=" else bool(v >= target)
    return out


def bench(quick: bool = False, log=None) -> dict:
    """Every figure of issues #6 and #12; ``quick`` uses few repeats and a small batch."""
    log = log or (lambda s: None)
    res: dict = {"quick": quick, "machine": machine(), "versions": versions()}
    t_all = time.perf_counter()
    log("controller step ...")
    res["controller_step_us"] = controller_step_us(5 if quick else 21, 200 if quick else 2000)
    log("model evaluation ...")
    res["model_eval_us"] = model_eval_us(5 if quick else 21, 200 if quick else 5000)
    log("paper run ...")
    res.update(paper_run(3 if quick else 11))
    log("kernel split ...")
    res["per_sample_split_us"] = kernel_split(
        paper_experiment(), 3 if quick else 7, 20 if quick else 200
    )
    n = 20 if quick else 1000
    log(f"batch of {n} runs ...")
    summary, _rows = batch(n)
    res.update(summary)
    log("mujoco run (MujocoPlant, Python loop) ...")
    res.update(mujoco_run(quick))
    log("platform (4rrr) run on MujocoPlant against the rigid platform plant ...")
    res.update(platform_mujoco_run(quick))
    log("plain MuJoCo loop against rapm, single thread each ...")
    res.update(mujoco_comparison(quick, log))
    log("start-up: rapm --help, first run with an empty kernel cache ...")
    res.update(startup(quick))
    log("single-core peak ...")
    res.update(single_core_peak())
    res["targets_met"] = check_targets(res)
    res["bench_seconds"] = time.perf_counter() - t_all
    return res


def table(res: dict) -> str:
    """The figures as a Markdown table."""
    rows = [
        ("controller_step_us", "one coordination-controller step from Python", "µs"),
        ("model_eval_us", "IK + S + Me + Ce at one configuration", "µs"),
        (
            "paper_run_ms",
            "one paper run, realistic, rigid plant, default integrator (fast engine)",
            "ms",
        ),
        ("paper_run_setup_ms", "  of which setup (build: draw, checks, reference)", "ms"),
        ("paper_run_loop_ms", "  of which the compiled loop", "ms"),
        ("paper_run_python_engine_ms", "the same run on the Python loop", "ms"),
        (
            "batch_runs_per_s",
            f"batch of {res.get('batch_runs')} runs, {res.get('batch_workers')} worker threads",
            "runs/s",
        ),
        ("batch_cpu_ms_per_run", "CPU time per batch run (all threads)", "ms"),
        ("mujoco_run_ms", "the same run on MujocoPlant (Python loop, Python per step)", "ms"),
        (
            "platform_mujoco_ratio",
            "4-RRR platform APD run (realistic): MujocoPlant / rigid platform plant (wall)",
            "×",
        ),
        (
            "mujoco_ratio_same_integrator",
            "plain MuJoCo loop / rapm, RK4 at 0.2 ms both, 1 thread each (CPU time)",
            "×",
        ),
        (
            "mujoco_ratio_matched_accuracy",
            "plain MuJoCo loop / rapm, each at its cheapest setting with one-sample "
            "max |Δqa| ≤ 1e-6 rad, 1 thread each",
            "×",
        ),
        (
            "mujoco_ratio_step_selection",
            "plain MuJoCo loop choosing its RK4 step per sample (1, or 8 near a zero joint "
            "rate) / rapm, both meeting 1e-6 rad, 1 thread each",
            "×",
        ),
        ("batch_peak_memory_mb", "peak RSS of the process after the batch", "MB"),
        ("help_s", "`rapm --help`, a fresh process", "s"),
        ("first_run_s", "first paper run of a fresh process, empty kernel cache", "s"),
    ]
    met = res.get("targets_met", {})
    lines = ["| figure | what | value | target | met |", "|---|---|---:|---|---|"]
    rng = res.get("mujoco_ratio_range")
    for key, what, unit in rows:
        if key == "batch_peak_memory_mb" and rng:
            lines.append(
                f"| `mujoco_ratio_range` | the MuJoCo ratio as a range: {MUJOCO_RATIO_DEFINITION}"
                f" | {rng[0]:.3g}–{rng[1]:.3g} × | | |"
            )
        v = res.get(key)
        val = "unavailable" if v is None else (f"{v:.3g} {unit}" if v < 100 else f"{v:.0f} {unit}")
        t = TARGETS.get(key)
        tgt = f"{t[0]} {t[1]:g}" if t else ""
        ok = met.get(key)
        mark = "" if key not in met else ("n/a" if ok is None else ("yes" if ok else "**no**"))
        lines.append(f"| `{key}` | {what} | {val} | {tgt} | {mark} |")
    return "\n".join(lines)
