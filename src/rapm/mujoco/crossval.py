"""Cross-validation of the MuJoCo plant against the rigid model (measurements).

``python -m rapm.mujoco.crossval`` prints the tables quoted in docs/mujoco.md:
forward-dynamics error against the closure's time constant, the gap between the two
plants in free motion, under a fixed torque history and in the paper's closed-loop
APD run, and the closure stretch under an internal (null-space) preload.
``python -m rapm.mujoco.crossval --platforms`` prints the platform presets' tables: the
worst one-sample error from reference states (as ``rapm bench`` measures the point
machine's plants, :mod:`rapm.studies.accuracy`) of the MuJoCo plant and of the rigid
platform plant, open loop and under APD, and the closed-loop gap between the two. The
tests in ``tests/test_mujoco*.py`` and ``tests/test_platform_mujoco*.py`` check the same
physics with their own tolerances.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control.apd import APD
from ..mechanism import Mechanism, load_mechanism
from ..model.loading import platform_preset_names, preset_names
from ..simulation.loop import simulate
from ..simulation.rigid import RigidPlant
from ..trajectories import Circle, paper_circle
from .mjcf_base import MUJOCO_DEFAULT_CLOSURE, MjcfOptions
from .plant import MujocoPlant

#: RK4 substeps per sample of a converged platform reference (10 us at T_s = 2 ms; the
#: point machine's rapm.studies.accuracy.REFERENCE_SUBSTEPS).
REFERENCE_SUBSTEPS = 200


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


# ------------------------------------------------------------------ platforms
@dataclass
class PlatformReference:
    """A converged reference run of a platform machine: the true ``mechanism``, its
    states ``x`` (N+1, 6) ``[qe, dqe]``, the efforts ``tau`` (N+1, n) held over each
    sample (the last row unused), the true actuated coordinates ``qa`` (N+1, n) (by
    inverse kinematics of the states; rad or m), and the run's largest joint error
    ``e_a`` (rad or m; 0 open loop)."""

    mechanism: object
    sample_time: float
    friction: bool
    x: np.ndarray
    tau: np.ndarray
    qa: np.ndarray
    e_a: float = 0.0


def _reference_plant(mechanism, friction: bool, substeps: int):
    return RigidPlant(mechanism, substeps=substeps, friction=friction, integrator="rk4")


def _coordinates(mechanism, qe) -> np.ndarray:
    return np.array([mechanism.inverse_kinematics(p) for p in qe])


def platform_circle(mechanism, duration: float = 0.6) -> Circle:
    """The closed-loop test path of a platform preset: a 2 cm circle about ``home`` at
    0.1 m/s, the orientation swinging by 0.1 rad, a 0.15 s smooth start."""
    return Circle(
        center=tuple(mechanism.home),
        radius=0.02,
        speed=0.1,
        duration=duration,
        ramp=0.15,
        phi_amplitude=0.1,
    )


def platform_open_loop_reference(
    mechanism,
    duration: float = 0.5,
    dqe0=(0.05, -0.03, 0.2),
    torque_scale: float = 2.0,
    friction: bool = True,
    seed: int = 0,
    sample_time: float = 0.002,
    substeps: int = REFERENCE_SUBSTEPS,
) -> PlatformReference:
    """The rigid platform plant (RK4, ``substeps`` per sample) from ``home`` moving at
    ``dqe0`` under held efforts: the static holding efforts at home (gravity; zero on a
    horizontal machine) plus a seeded N(0, s_i) per sample, ``s_i = torque_scale`` x
    chain i's Coulomb level -- enough to reverse and break the joints away, so the run
    crosses the friction's zero-speed layer."""
    rng = np.random.default_rng(seed)
    m = mechanism
    steps = round(duration / sample_time)
    hold = m.inverse_dynamics(m.home, np.zeros(3), np.zeros(3), friction=False)
    sigma = torque_scale * np.array([c.coulomb_friction for c in m.params.chains])
    tau = hold + rng.normal(0.0, 1.0, (steps + 1, m.n)) * sigma
    plant = _reference_plant(m, friction, substeps)
    plant.reset(m.home, np.asarray(dqe0, dtype=float))
    x = np.empty((steps + 1, 6))
    for k in range(steps + 1):
        x[k] = np.concatenate(plant.state())
        if k < steps:
            plant.advance(tau[k], sample_time)
    return PlatformReference(m, sample_time, friction, x, tau, _coordinates(m, x[:, :3]))


def platform_closed_loop_reference(
    mechanism,
    friction: bool = True,
    sample_time: float = 0.002,
    substeps: int = REFERENCE_SUBSTEPS,
    trajectory=None,
) -> PlatformReference:
    """APD (its default gains) on :func:`platform_circle` (or ``trajectory``), the rigid
    platform plant as the reference (RK4, ``substeps`` per sample)."""
    m = mechanism
    traj = platform_circle(m) if trajectory is None else trajectory
    plant = _reference_plant(m, friction, substeps)
    r = simulate(plant, APD(m, traj, sample_time), traj, m, sample_time)
    if not r.stable:
        raise RuntimeError(f"the reference run is not stable: {r.failure}")
    x = np.hstack([r.qe, r.dqe])
    e_a = float(np.max(np.abs(r.qa - r.qa_d)))
    return PlatformReference(m, sample_time, friction, x, r.tau, _coordinates(m, r.qe), e_a)


def platform_one_sample_errors(ref: PlatformReference, plant) -> np.ndarray:
    """Per sample ``k`` (N,): max over chains of ``|qa(step(x_k, tau_k)) - qa_ref(k+1)|``
    (rad for RRR chains, wrapped; m for sliders and legs), ``step`` one sample of
    ``plant`` (any platform plant: reset to the reference state, advance under the held
    efforts, the true coordinates by inverse kinematics of its state)."""
    m = ref.mechanism
    angular = np.array([k == "RRR" for k in m.kinds])
    N = len(ref.x) - 1
    out = np.empty(N)
    for k in range(N):
        plant.reset(ref.x[k, :3], ref.x[k, 3:])
        plant.advance(ref.tau[k], ref.sample_time)
        d = m.inverse_kinematics(plant.state()[0]) - ref.qa[k + 1]
        d = np.where(angular, np.arctan2(np.sin(d), np.cos(d)), d)
        out[k] = np.max(np.abs(d))
    return out


def platform_closed_loop_gap(
    mechanism,
    options: MjcfOptions | None = None,
    friction: bool = True,
    friction_velocity: str = "measured",
) -> dict:
    """APD on :func:`platform_circle` on the rigid platform plant (its default, bs3)
    and on MuJoCo: the largest differences of the encoders (rad or m), of the pose
    (m, m, rad) and of the efforts, against the run's own largest joint error, and
    MuJoCo's peak closure residual [m].

    ``friction_velocity``: APD's friction compensation (its unsmoothed sign) at the
    ``"measured"`` rates (the paper's law) or the ``"desired"`` ones. At rest the
    measured rates are round-off (1e-14 rad/s), so two plants that agree to 1e-16 rad
    can get compensations of opposite signs in the first samples, and the runs then
    break away differently: the measured-rate gap is the law's discontinuity as much as
    the plants' difference; the desired-rate gap is the plants'."""
    m = mechanism
    traj = platform_circle(m)
    plants = (
        RigidPlant(m, friction=friction),
        MujocoPlant(m, options, friction="applied" if friction else "none"),
    )
    a, b = (
        simulate(p, APD(m, traj, 0.002, friction_velocity=friction_velocity), traj, m, 0.002)
        for p in plants
    )
    return {
        "stable": a.stable and b.stable,
        "qa": float(np.max(np.abs(a.qa - b.qa))),
        "qe": float(np.max(np.abs(a.qe - b.qe))),
        "tau": float(np.max(np.abs(a.tau - b.tau))),
        "e_a": float(np.max(np.abs(a.qa - a.qa_d))),
        "closure": float(np.nanmax(b.closure_residual)),
    }


def platform_main() -> None:  # pragma: no cover - a report, its physics is tested
    """The platform tables of docs/mujoco.md."""
    print(
        "platforms: worst one-sample error from reference states (rad for RRR, m for PRR/RPR);"
        " reference RK4 x 200/sample; MuJoCo RK4 0.2 ms stiff closure; rigid bs3 default"
    )
    print("  preset  run     friction  MuJoCo      rigid bs3   (reference max|e_a|)")
    for name in platform_preset_names():
        m = load_mechanism(name, task="any")
        for run, make in (
            ("open", platform_open_loop_reference),
            ("closed", platform_closed_loop_reference),
        ):
            for fr in (False, True):
                ref = make(m, friction=fr)
                mj = MujocoPlant(m, friction="applied" if fr else "none")
                e_mj = platform_one_sample_errors(ref, mj).max()
                e_rg = platform_one_sample_errors(ref, RigidPlant(m, friction=fr)).max()
                print(
                    f"  {name:6s}  {run:6s}  {fr!s:8s}  {e_mj:.2e}    {e_rg:.2e}    ({ref.e_a:.2e})"
                )
    print("\nplatforms: closed-loop APD on the circle, rigid (bs3) vs MuJoCo, friction on")
    for name in platform_preset_names():
        m = load_mechanism(name, task="any")
        for fv in ("measured", "desired"):
            g = platform_closed_loop_gap(m, friction_velocity=fv)
            print(
                f"  {name:6s} compensation at {fv:8s} rates, stable {g['stable']}: max|dqa| "
                f"{g['qa']:.2e} (max|e_a| {g['e_a']:.2e}), max|dqe| {g['qe']:.2e}, "
                f"max|dtau| {g['tau']:.2e}, closure {g['closure']:.1e} m"
            )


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
    import sys

    platform_main() if "--platforms" in sys.argv[1:] else main()
