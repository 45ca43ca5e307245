"""Cross-validation of the MuJoCo plant against the rigid model (measurements).

``python -m rapm.mujoco.crossval`` prints the tables quoted in docs/mujoco.md:
forward-dynamics error against the closure's time constant, the gap between the two
plants in free motion, under a fixed torque history and in the paper's closed-loop
APD run, and the closure stretch under an internal (null-space) preload. The tests in
``tests/test_mujoco*.py`` check the same physics with their own tolerances.
"""

from __future__ import annotations

import numpy as np

from ..control.apd import APD
from ..mechanism import Mechanism, load_mechanism
from ..model.loading import preset_names
from ..simulation.loop import simulate
from ..simulation.rigid import RigidPlant
from ..trajectories import paper_circle
from .mjcf_base import MUJOCO_DEFAULT_CLOSURE, MjcfOptions
from .plant import MujocoPlant


def random_states(mechanism: Mechanism, count: int, rng, radius: float = 0.03, speed: float = 0.3):
    """``count`` seeded states ``(qe, dqe, tau)`` near ``home``: positions within
    ``radius`` [m] (every chain reaching, well-conditioned), velocities of std ``speed``
    [m/s] per axis, torques of std 1 N m."""
    out = []
    while len(out) < count:
        qe = mechanism.home + rng.uniform(-radius, radius, 2)
        if not mechanism.in_workspace(qe, min_transmission=0.2, max_condition=10.0):
            continue
        out.append((qe, rng.normal(0.0, speed, 2), rng.normal(0.0, 1.0, mechanism.n)))
    return out


def forward_dynamics_errors(
    mechanism: Mechanism,
    options: MjcfOptions | None = None,
    count: int = 20,
    seed: int = 0,
    friction: bool = False,
) -> np.ndarray:
    """``|ddqe_mujoco - ddqe_rigid| / |ddqe_rigid|`` (count,) at seeded random states."""
    rng = np.random.default_rng(seed)
    plant = MujocoPlant(mechanism, options, friction="applied" if friction else "none")
    errs = []
    for qe, dqe, tau in random_states(mechanism, count, rng):
        plant.reset(qe, dqe)
        a = plant.task_acceleration(tau)
        b = mechanism.forward_dynamics(
            qe, dqe, tau, friction=friction, smoothing=plant.smoothing if friction else 0.0
        )
        errs.append(np.linalg.norm(a - b) / np.linalg.norm(b))
    return np.array(errs)


def forward_dynamics_along_run(
    mechanism: Mechanism,
    options: MjcfOptions | None = None,
    samples: int = 250,
    seed: int = 7,
) -> np.ndarray:
    """As :func:`forward_dynamics_errors`, at the states a MuJoCo run under a seeded
    torque history passes through (no friction): there the closure has drifted (by
    ~1e-10 m when stiff) and MuJoCo's acceleration includes its stabilisation
    ``-b J v - k r``, whose size depends on the closure's time constant."""
    rng = np.random.default_rng(seed)
    taus = rng.normal(0.0, 0.5, (samples + 1, mechanism.n))
    plant = MujocoPlant(mechanism, options, friction="none")
    plant.reset(mechanism.home, np.array([0.15, -0.1]))
    errs = []
    for k in range(samples):
        plant.advance(taus[k], 0.002)
        qe, dqe = plant.state()
        a = plant.task_acceleration(taus[k + 1])
        b = mechanism.forward_dynamics(qe, dqe, taus[k + 1], friction=False)
        errs.append(np.linalg.norm(a - b) / np.linalg.norm(b))
    return np.array(errs)


def open_loop_gap(
    mechanism: Mechanism,
    options: MjcfOptions | None = None,
    duration: float = 1.0,
    dqe0=(0.15, -0.1),
    torque_std: float = 0.0,
    friction: bool = True,
    seed: int = 0,
    sample_time: float = 0.002,
) -> dict:
    """Both plants from ``home`` moving at ``dqe0`` under the same held torques (zero, or
    a seeded N(0, torque_std) history per sample): the largest differences of the
    end-effector position [m] and of the encoders [rad], and MuJoCo's peak closure
    residual [m]."""
    rng = np.random.default_rng(seed)
    steps = round(duration / sample_time)
    taus = rng.normal(0.0, torque_std, (steps, mechanism.n))
    options = MjcfOptions() if options is None else options
    # the same integrator and step as MuJoCo's (RK4 at its timestep), not the default
    rigid = RigidPlant(
        mechanism,
        substeps=max(1, round(sample_time / options.timestep)),
        friction=friction,
        integrator="rk4",
    )
    mj = MujocoPlant(mechanism, options, friction="applied" if friction else "none")
    dqe0 = np.asarray(dqe0, dtype=float)
    rigid.reset(mechanism.home, dqe0)
    mj.reset(mechanism.home, dqe0)
    dqe_max = dqa_max = 0.0
    for k in range(steps):
        rigid.advance(taus[k], sample_time)
        mj.advance(taus[k], sample_time)
        dqe_max = max(dqe_max, float(np.max(np.abs(rigid.state()[0] - mj.state()[0]))))
        dqa_max = max(dqa_max, float(np.max(np.abs(rigid.measure() - mj.measure()))))
    return {"qe": dqe_max, "qa": dqa_max, "closure": mj.peak_closure_residual}


def null_space_preload(mechanism: Mechanism, qe=None) -> np.ndarray:
    """A unit (max-norm) internal torque at ``qe``: ``S^T u = 0`` (zero for n = 2)."""
    qe = mechanism.home if qe is None else np.asarray(qe, dtype=float)
    S = mechanism.jacobian(qe)
    N = np.eye(mechanism.n) - S @ np.linalg.pinv(S)
    u = N @ np.ones(mechanism.n)
    if np.max(np.abs(u)) < 1e-9:
        u = N @ np.arange(1.0, mechanism.n + 1.0)
    return u / np.max(np.abs(u))


def preload_stretch(
    mechanism: Mechanism,
    options: MjcfOptions | None,
    preload: float,
    settle: float = 0.4,
    friction: bool = True,
) -> tuple[float, float]:
    """Hold ``preload * null_space_preload`` on both plants at rest at ``home`` for
    ``settle`` [s]: ``(MuJoCo's tip separation [m], rigid plant's |qe - home| [m])``."""
    u = preload * null_space_preload(mechanism)
    steps = round(settle / 0.002)
    mj = MujocoPlant(mechanism, options, friction="applied" if friction else "none")
    rigid = RigidPlant(mechanism, friction=friction, integrator="rk4")
    rigid.reset(mechanism.home, np.zeros(2))
    for _ in range(steps):
        mj.advance(u, 0.002)
        rigid.advance(u, 0.002)
    return mj.closure_residual(), float(np.max(np.abs(rigid.state()[0] - mechanism.home)))


def closed_loop_gap(options: MjcfOptions | None = None, friction: bool = True) -> dict:
    """The paper's APD experiment (circle, T_s = 2 ms, Kp = 35000, Kv = 300) on both
    plants of the nominal shang2009: largest differences of the encoders [rad], of the
    end-effector [m] and of the torques [N m], against the run's own largest joint error."""
    m = load_mechanism("shang2009")
    traj = paper_circle()
    options = MjcfOptions() if options is None else options
    rigid = RigidPlant(
        m, substeps=max(1, round(0.002 / options.timestep)), friction=friction, integrator="rk4"
    )
    mj = MujocoPlant(m, options, friction="applied" if friction else "none")
    runs = [
        simulate(p, APD(m, traj, 0.002, Kp=35000.0, Kv=300.0), traj, m, 0.002) for p in (rigid, mj)
    ]
    a, b = runs
    return {
        "stable": a.stable and b.stable,
        "qa": float(np.max(np.abs(a.qa - b.qa))),
        "qe": float(np.max(np.abs(a.qe - b.qe))),
        "tau": float(np.max(np.abs(a.tau - b.tau))),
        "e_a_rigid": float(np.max(np.abs(a.e_a))),
        "e_a_mujoco": float(np.max(np.abs(b.e_a))),
        "closure": float(np.nanmax(b.closure_residual)),
    }


def main() -> None:  # pragma: no cover - a report, its physics is tested
    print("forward dynamics: max relative |ddqe| error over 20 seeded states (no friction)")
    print("  mechanism   tc = 2 dt   tc = 10 dt   tc = 0.02 s   MuJoCo-default closure")
    for name in preset_names():
        m = load_mechanism(name)
        row = [
            forward_dynamics_errors(m, MjcfOptions(closure_timeconst=tc)).max()
            for tc in (None, 2e-3, 0.02)
        ]
        row.append(forward_dynamics_errors(m, MjcfOptions(**MUJOCO_DEFAULT_CLOSURE)).max())
        print(f"  {name:10s}" + "".join(f"  {v:10.2e}" for v in row))
    m = load_mechanism("shang2009")
    print("\nforward dynamics along a 0.5 s MuJoCo run (shang2009): median / max relative error")
    for tc in (None, 2e-3, 0.02):
        for label, extra in (
            ("stiff solimp", {}),
            ("MuJoCo solimp", {"closure_solimp": MUJOCO_DEFAULT_CLOSURE["closure_solimp"]}),
        ):
            e = forward_dynamics_along_run(m, MjcfOptions(closure_timeconst=tc, **extra))
            print(
                f"  tc = {tc or 'None (2 dt)'!s:11s} {label:13s}: {np.median(e):.2e} / "
                f"{e.max():.2e}"
            )
    print("\nopen loop, shang2009, 1 s from home at dqe = (0.15, -0.1) m/s: max|dqe| [m]")
    for integ in ("RK4", "implicitfast"):
        for dt in (2e-4, 1e-4):
            for fr in (False, True):
                o = MjcfOptions(timestep=dt, integrator=integ)
                free = open_loop_gap(m, o, friction=fr)
                tq = open_loop_gap(m, o, torque_std=0.5, friction=fr, seed=7)
                print(
                    f"  {integ:12s} dt = {dt:.0e}  friction {fr!s:5s}  free {free['qe']:.2e}"
                    f"  torque {tq['qe']:.2e}  (closure {max(free['closure'], tq['closure']):.1e})"
                )
    print("\nclosed-loop APD, paper's circle:")
    for dt in (2e-4, 1e-4):
        for fr in (True, False):
            g = closed_loop_gap(MjcfOptions(timestep=dt), friction=fr)
            print(
                f"  dt = {dt:.0e} friction {fr!s:5s}: max|dqa| {g['qa']:.2e} rad "
                f"(max|e_a| {g['e_a_rigid']:.2e}), max|dqe| {g['qe']:.2e} m, "
                f"max|dtau| {g['tau']:.2e} N m, closure {g['closure']:.1e} m"
            )
    print("\ninternal preload, shang2009: closure stretch [m] (rigid plant's motion)")
    for label, solimp in (
        ("solimp 0.9999", (0.9999, 0.9999, 0.001, 0.5, 2.0)),
        ("solimp 0.95  ", (0.95, 0.95, 0.001, 0.5, 2.0)),
        ("MuJoCo dflt  ", (0.9, 0.95, 0.001, 0.5, 2.0)),
    ):
        for tc in (0.02, 0.01, 0.005, 4e-4):
            cells = []
            for p in (0.5, 1.0, 2.0, 4.0):
                s, r = preload_stretch(
                    m, MjcfOptions(closure_timeconst=tc, closure_solimp=solimp), p
                )
                cells.append(f"{s:.2e}({r:.0e})")
            print(f"  {label} tc = {tc:<6g} preload 0.5/1/2/4 N m: " + " ".join(cells))


if __name__ == "__main__":  # pragma: no cover
    main()
