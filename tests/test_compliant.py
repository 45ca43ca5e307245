"""The compliant-transmission plant (issue 23 item 1): its identities and its inputs.

Physics checked: energy conservation with the spring, the work-energy balance with
damping, friction and held torques, convergence to the rigid plant as the stiffness
grows (at the rate 1/k derived below), no torque inside the backlash's play, and
what each encoder reads. Bad gear keys: one message naming the key, exit 2.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rapm.errors import MechanismFileError, ParameterError
from rapm.mechanism import load_mechanism
from rapm.model.loading import dumps, load_parameters, parameters_from_dict
from rapm.model.transmission import Transmission, curve_torque, dead_zone, spring_energy
from rapm.simulation.compliant import CompliantPlant, plant_for
from rapm.simulation.compliant_kernels import transmitted_torque
from rapm.simulation.rigid import RigidPlant

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "shang2009_harmonic.toml"
SRC = str(ROOT / "src")


def _machine(**tr):
    """shang2009 with the same transmission in every chain."""
    m = load_mechanism("shang2009")
    return m.with_params(m.params.replace_chains(transmission=Transmission(**tr)))


def _twisted(plant, twist, motor_rate):
    x = plant.x
    n = plant.n
    x[4 : 4 + n] += np.asarray(twist)
    x[4 + n :] += np.asarray(motor_rate)
    plant.set_state(x)


# ----------------------------------------------------------------- the model
def test_example_loads_and_keeps_the_rigid_packed_layout():
    """The gear keys add a transmission without touching ``P`` (the controllers' model
    and every rigid kernel read exactly the preset's numbers)."""
    m = load_mechanism(str(EXAMPLE))
    rigid = load_mechanism("shang2009")
    assert m.params.compliant and not rigid.params.compliant
    assert np.array_equal(m.P, rigid.P)
    assert m.P.shape == rigid.P.shape
    assert isinstance(plant_for(rigid), RigidPlant)
    assert isinstance(plant_for(m), CompliantPlant)


def test_dump_round_trip():
    p = load_parameters(str(EXAMPLE))
    import tomllib

    back = parameters_from_dict(tomllib.loads(dumps(p)))
    assert back == p
    one = _machine(stiffness=2.0e4, damping=0.5, encoder="motor").params
    assert parameters_from_dict(tomllib.loads(dumps(one))) == one


def test_curve_slopes_breaks_and_spring_energy():
    """T is continuous with the datasheet's slopes; dU/d delta = T(z(delta)) (finite
    differences), with and without play."""
    for bl in (0.0, 3e-4):
        t = Transmission(stiffness=(7e3, 1.1e4, 1.3e4), torque_breaks=(3.0, 11.0), backlash=bl)
        p1, p2 = t.break_twists
        assert curve_torque(t, p1) == pytest.approx(3.0, rel=1e-12)
        assert curve_torque(t, p2) == pytest.approx(11.0, rel=1e-12)
        eps = 1e-9
        for z, k in ((0.5 * p1, 7e3), (0.5 * (p1 + p2), 1.1e4), (2 * p2, 1.3e4)):
            assert (curve_torque(t, z + eps) - curve_torque(t, z - eps)) / (2 * eps) == (
                pytest.approx(k, rel=1e-5)
            )
            assert curve_torque(t, -z) == -curve_torque(t, z)
        rng = np.random.default_rng(7)
        for d in rng.uniform(-3e-3, 3e-3, 12):
            h = 1e-8
            num = (spring_energy(t, d + h) - spring_energy(t, d - h)) / (2 * h)
            z, _ = dead_zone(d, 0.5 * bl, t.backlash_smoothing)
            assert num == pytest.approx(curve_torque(t, z), rel=1e-5, abs=1e-6)


def test_no_torque_inside_the_play():
    """Inside |delta| <= (b - w)/2 neither spring nor damper transmits anything."""
    m = _machine(stiffness=1e4, damping=3.0, backlash=4e-4, backlash_smoothing=2e-5)
    G = CompliantPlant(m).G
    half = 0.5 * (4e-4 - 2e-5) * (1 - 1e-12)  # the edge itself: up to rounding
    for d in np.linspace(-half, half, 41):
        for dd in (-2.0, 0.0, 5.0):
            assert transmitted_torque(G, 0, d, dd) == 0.0
    # beyond the play: the shifted spring, exactly
    d = 2e-4 + 3e-4  # past the blend (which ends at b/2 + w/2 = 2.1e-4 rad)
    assert transmitted_torque(G, 0, d, 0.0) == pytest.approx(1e4 * 3e-4, rel=1e-12)


def test_link_stays_put_while_the_motor_crosses_the_play():
    """A small motor torque turns the motor inside the play: the link does not move at
    all (bit for bit); held longer, the motor takes up the play and the link moves."""
    m = _machine(stiffness=1e4, backlash=4e-4)
    p = CompliantPlant(m, friction=False, integrator="rk4", substeps=20)
    p.reset(m.home, np.zeros(2))
    qe0 = p.state()[0]
    tau = np.array([0.01, 0.0, 0.0])  # theta_m = tau t^2 / (2 J_m): 6.7e-5 rad at 20 ms
    for _ in range(10):
        p.advance(tau, 0.002)
    qe, dqe = p.state()
    assert np.array_equal(qe, qe0) and np.all(dqe == 0.0)
    assert 0 < p.twist()[0] < 0.5 * (4e-4 - 2e-5)
    for _ in range(40):  # 100 ms: 1.7e-3 rad, well past the play
        p.advance(tau, 0.002)
    assert np.abs(p.state()[0] - qe0).max() > 1e-6


def test_encoder_reads_its_side():
    """encoder = "link" reads the link angle (the rigid meaning of qa), "motor" the motor
    angle (link-referenced), both with the chain's encoder offset."""
    base = load_mechanism("shang2009")
    chains = list(base.params.chains)
    chains[0] = chains[0].replace(transmission=Transmission(stiffness=1e4, encoder="motor"))
    chains[1] = chains[1].replace(transmission=Transmission(stiffness=1e4, encoder="link"))
    chains[2] = chains[2].replace(
        transmission=Transmission(stiffness=1e4, encoder="motor"), encoder_offset=0.1
    )
    m = base.with_params(base.params.replace(chains=tuple(chains)))
    p = CompliantPlant(m)
    p.reset(m.home, np.zeros(2))
    link = base.inverse_kinematics(m.home)  # rigid readings: link angles (+ offset 0)
    twist = np.array([1e-3, -2e-3, 3e-3])
    _twisted(p, twist, np.zeros(3))
    qa = p.measure()
    assert qa[0] == pytest.approx(link[0] + 1e-3, abs=1e-14)
    assert qa[1] == pytest.approx(link[1], abs=1e-14)
    assert qa[2] == pytest.approx(math.remainder(link[2] + 3e-3 + 0.1, 2 * math.pi), abs=1e-13)


# --------------------------------------------------------------- identities
def test_energy_conserved_with_the_spring():
    """No damping, friction, play or torque: links + motors + springs keep their
    energy, to RK4's accuracy (on a one-slope spring the drift falls by more than 8x
    when the step halves)."""
    drifts = []
    for sub in (40, 80):
        m = _machine(stiffness=1.3e4)
        p = CompliantPlant(m, friction=False, integrator="rk4", substeps=sub)
        _twisted(p, [2e-3, -1e-3, 5e-4], [0.3, 0.0, -0.2])
        e0 = p.energy()
        for _ in range(250):
            p.advance(np.zeros(3), 0.002)
        drifts.append(abs(p.energy() - e0) / e0)
    assert drifts[1] < 1e-7
    assert drifts[0] / drifts[1] > 8.0  # order >= 3 visible: a real integration error
    # the three-slope curve: its slope jumps at the breaks, where RK4 drops to low
    # order; the drift still goes to 0 with the step
    kinked = []
    for sub in (160, 640):
        m = _machine(stiffness=(7e3, 1.1e4, 1.3e4), torque_breaks=(3.0, 11.0))
        p = CompliantPlant(m, friction=False, integrator="rk4", substeps=sub)
        _twisted(p, [2e-3, -1e-3, 5e-4], [0.3, 0.0, -0.2])
        e0 = p.energy()
        assert spring_energy(m.params.chains[0].transmission, 2e-3) > 0.1 * e0  # springs matter
        for _ in range(250):
            p.advance(np.zeros(3), 0.002)
        kinked.append(abs(p.energy() - e0) / e0)
    assert kinked[1] < 2e-6 and kinked[1] < kinked[0] / 10


def _power(p, tau, smoothing):
    """Power into the machine [W]: motor torques in, damper and friction out."""
    n = p.n
    x = p.x
    wm = x[4 + n :]
    d = p.twist()
    dqa = p.link_rates()
    out = 0.0
    for i, c in enumerate(p.mechanism.params.chains):
        tr = c.transmission
        _, dz = dead_zone(d[i], 0.5 * tr.backlash, tr.backlash_smoothing)
        rel = wm[i] - dqa[i]
        fr = p.mechanism.friction(np.eye(n)[i] * wm[i], smoothing=smoothing)[i]
        out += tau[i] * wm[i] - tr.damping * dz * rel * rel - fr * wm[i]
    return out


def test_work_energy_balance_with_damping_friction_and_play():
    """E(T) - E(0) = int (tau . dtheta_m - damper and friction losses) dt (Simpson on
    0.1 ms points; both sides independent of each other)."""
    m = _machine(
        stiffness=(7e3, 1.1e4, 1.3e4), torque_breaks=(3.0, 11.0), damping=2.0, backlash=3e-4
    )
    smoothing = 0.05
    p = CompliantPlant(m, friction=True, smoothing=smoothing, integrator="rk4", substeps=10)
    p.reset(m.home, np.zeros(2))
    tau = np.array([0.8, -0.5, 0.3])
    h = 1e-4
    e0 = p.energy()
    P = [_power(p, tau, smoothing)]
    for _ in range(1000):
        p.advance(tau, h)
        P.append(_power(p, tau, smoothing))
    P = np.array(P)
    work = h / 3 * (P[0] + P[-1] + 4 * P[1:-1:2].sum() + 2 * P[2:-1:2].sum())
    gain = p.energy() - e0
    assert gain > 1e-3  # the torques did work
    assert gain == pytest.approx(work, rel=2e-4)


def test_stiff_transmission_converges_to_the_rigid_plant():
    """k -> inf: the compliant plant tends to the rigid one at the rate 1/k.

    Derivation: with the torques held, the twist settles about its quasi-static value
    delta ~ tau_t / k and oscillates about it with an amplitude of the same order (the
    torque steps excite the joint mode, omega ~ sqrt(k / J)), so the link angles, and
    with them qe, differ from the rigid motion by O(1/k); the mode's velocity error
    delta' ~ omega delta ~ k^(-1/2) integrates to O(1/k) in position again. A decade
    of k should cut the worst qe error by a decade.
    """
    tau = np.array([0.6, -0.4, 0.3])
    rigid = RigidPlant(load_mechanism("shang2009"), friction=False, integrator="rk4", substeps=50)
    rigid.reset(rigid.mechanism.home, np.zeros(2))
    ref = []
    for _ in range(50):
        rigid.advance(tau, 0.002)
        ref.append(rigid.state()[0])
    errs = []
    ks = (1e4, 1e5, 1e6)
    for k in ks:
        m = _machine(stiffness=k)
        omega = math.sqrt(k / 0.015)
        sub = math.ceil(0.002 * omega / 0.05)  # h omega <= 0.05
        p = CompliantPlant(m, friction=False, integrator="rk4", substeps=sub)
        p.reset(m.home, np.zeros(2))
        e = 0.0
        for j in range(50):
            p.advance(tau, 0.002)
            e = max(e, float(np.abs(p.state()[0] - ref[j]).max()))
        errs.append(e)
    assert errs[0] > errs[1] > errs[2] > 0
    slope = np.polyfit(np.log10(ks), np.log10(errs), 1)[0]
    assert -1.25 < slope < -0.75, (errs, slope)


def test_stiff_limit_with_friction_on_the_motor_side():
    """With friction (moved to the motor side) the limit is the rigid plant with its
    friction at the joint rate, again at the rate 1/k when the friction's tanh layer
    (0.05 rad/s here) is wider than the joint mode's velocity ripple ~ k^(-1/2). (With
    the default 1e-3 rad/s layer the measured slope from rest is -1/2: the ripple flips
    the friction's sign while the joints start; docs/model.md section 15.)"""
    tau = np.array([0.6, -0.4, 0.3])
    sm = 0.05
    rigid = RigidPlant(
        load_mechanism("shang2009"), friction=True, smoothing=sm, integrator="rk4", substeps=50
    )
    rigid.reset(rigid.mechanism.home, np.zeros(2))
    ref = []
    for _ in range(50):
        rigid.advance(tau, 0.002)
        ref.append(rigid.state()[0])
    errs = []
    ks = (1e4, 1e5, 1e6)
    for k in ks:
        m = _machine(stiffness=k)
        sub = math.ceil(0.002 * math.sqrt(k / 0.015) / 0.05)
        p = CompliantPlant(m, friction=True, smoothing=sm, integrator="rk4", substeps=sub)
        p.reset(m.home, np.zeros(2))
        e = 0.0
        for j in range(50):
            p.advance(tau, 0.002)
            e = max(e, float(np.abs(p.state()[0] - ref[j]).max()))
        errs.append(e)
    slope = np.polyfit(np.log10(ks), np.log10(errs), 1)[0]
    assert errs[0] > errs[1] > errs[2] > 0
    assert -1.25 < slope < -0.75, (errs, slope)


def test_a_closed_loop_runs_on_the_compliant_plant():
    """rapm's experiment layer picks the compliant plant for a gear_stiffness, and a
    law tracks with it (the paper circle, 1 s)."""
    from rapm.experiments.run import Experiment, build, run

    e = Experiment(mechanism=str(EXAMPLE), controller="apd", duration=1.0)
    _, plant, _ = build(e)
    assert isinstance(plant, CompliantPlant)
    r = run(e)
    assert not r.failure
    err = np.sqrt(np.sum((r.qe - r.qe_d) ** 2, axis=1))
    assert np.max(err) < 5e-3


# ---------------------------------------------------------------- bad input
BAD = [
    ("gear_stiffness = -1.0e4", "gear_stiffness = -10000.0: must be a finite number > 0"),
    ("gear_stiffness = [1e4, 2e4]\ngear_torque_breaks = [3.0, 1.0]", "gear_torque_breaks"),
    (
        "gear_stiffness = [1e4, 2e4, 3e4]\ngear_torque_breaks = [5.0, 2.0]",
        "must be increasing torques",
    ),
    ("gear_stiffness = 1e4\nbacklash = -1e-4", "backlash = -0.0001: must be a finite number >= 0"),
    ('gear_stiffness = 1e4\nencoder = "wrist"', "encoder = 'wrist': must be 'link'"),
    ("gear_damping = 2.0", "gear_damping = 2.0: needs gear_stiffness"),
    ("gear_stiffness = 1e4\ngear_damping = -1.0", "gear_damping = -1.0"),
]


def _bad_file(tmp_path, extra):
    text = (ROOT / "src/rapm/model/presets/shang2009.toml").read_text()
    head, rest = text.split("[[chain]]", 1)
    path = tmp_path / "bad.toml"
    path.write_text(
        head + "[[chain]]" + rest.replace("working_mode = 1", "working_mode = 1\n" + extra, 1)
    )
    return path


@pytest.mark.parametrize("extra,needle", BAD)
def test_bad_gear_keys_name_the_key(tmp_path, extra, needle):
    path = _bad_file(tmp_path, extra)
    with pytest.raises(MechanismFileError) as exc:
        load_parameters(str(path))
    assert needle in str(exc.value) and "chain 1" in str(exc.value)


def test_transmission_validates_itself():
    with pytest.raises(ParameterError, match="gear_stiffness"):
        Transmission(stiffness=(1e4, 2e4, 3e4, 4e4), torque_breaks=(1, 2, 3))
    with pytest.raises(ParameterError, match="backlash_smoothing"):
        Transmission(stiffness=1e4, backlash=1e-4, backlash_smoothing=2e-4)
    with pytest.raises(ParameterError, match="rotor_inertia"):
        load_mechanism("shang2009").params.chains[0].replace(
            rotor_inertia=0.0, transmission=Transmission(stiffness=1e4)
        )


@pytest.mark.parametrize("command", ["model", "simulate"])
def test_cli_refuses_bad_gear_keys_in_one_line(tmp_path, command):
    path = _bad_file(tmp_path, "gear_stiffness = 1e4\nbacklash = -1e-4")
    args = [str(path)]
    if command == "simulate":
        exp = tmp_path / "exp.toml"
        exp.write_text(f'[experiment]\nmechanism = "{path}"\n\n[controller]\nkind = "apd"\n')
        args = [str(exp), "--out", str(tmp_path / "out")]
    made = set(tmp_path.iterdir())
    out = subprocess.run(
        [sys.executable, "-m", "rapm.cli.main", command, *args],
        capture_output=True,
        text=True,
        env={"PYTHONPATH": SRC, "PATH": "/usr/bin:/bin"},
        cwd=tmp_path,
    )
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in out.stderr
    assert lines[0].startswith(f"rapm {command}: error:")
    assert "backlash = -0.0001" in lines[0]
    assert set(tmp_path.iterdir()) == made  # nothing half-written


def test_the_study_five_bar_is_the_machine_minus_chain_3():
    """examples/fivebar_*.toml are the 3-chain files with chain 3 removed (the
    compliance study's claim), and a law runs on the compliant one with n = m."""
    from rapm.experiments.run import Experiment, run

    for three, two in (
        (EXAMPLE, ROOT / "examples" / "fivebar_harmonic.toml"),
        ("shang2009", ROOT / "examples" / "fivebar_shang2009.toml"),
    ):
        a = load_parameters(str(three))
        b = load_parameters(str(two))
        assert b.chains == a.chains[:2]
        assert b.end_effector_mass == a.end_effector_mass and b.home == a.home
    five = str(ROOT / "examples" / "fivebar_harmonic.toml")
    # APD at a quarter of the paper's gains (at the full gains the compliant five-bar
    # diverges: docs/redundancy.md)
    r = run(Experiment(mechanism=five, duration=0.3, controller_options={"Kp": 8750.0, "Kv": 75.0}))
    assert not r.failure and r.tau.shape[1] == 2


def test_the_mujoco_plant_refuses_a_compliant_machine():
    """Not silently wrong: MujocoPlant would leave the motor hinges where the keyframe has
    them, so a compliant machine on plant = "mujoco" is refused naming the field."""
    from rapm.experiments.run import make_plant

    with pytest.raises(ParameterError, match=r"experiment\.plant"):
        make_plant("mujoco", load_mechanism(str(EXAMPLE)))


def test_the_default_step_meets_the_accuracy_contract():
    """The accuracy measure of docs/performance.md on the compliant plant: from the states
    of a reference closed-loop run (APD, paper circle, realistic scenario, RK4 at 640
    steps per sample), one sample of the default integrator (bs3) and of rk4 at its
    default substeps lands within 1e-6 rad (motor angles) and 1e-7 m of the reference
    (docs/model.md §15 has the measured table)."""
    from rapm.experiments.run import Experiment, build, simulate_built
    from rapm.simulation.compliant import COMPLIANT_RK4_SUBSTEPS
    from rapm.simulation.scenario import from_spec

    class Rec:
        def __init__(self, p):
            self.p, self.n, self.X, self.T = p, p.n, [], []

        def reset(self, qe, dqe):
            self.p.reset(qe, dqe)

        def advance(self, tau, d):
            self.X.append(self.p.x)
            self.T.append(np.array(tau, float))
            self.p.advance(tau, d)

        def measure(self):
            return self.p.measure()

        def state(self):
            return self.p.state()

        def closure_residual(self):
            return 0.0

    e = Experiment(
        mechanism=str(EXAMPLE),
        controller="apd",
        controller_options={"Kp": 17500.0, "Kv": 150.0},
        scenario=from_spec("realistic"),
        integrator="rk4",
        substeps=640,
        duration=0.6,
    )
    nominal, plant, ctl = build(e)
    rec = Rec(plant.plant if hasattr(plant, "plant") else plant)
    plant.plant = rec
    r = simulate_built(e, nominal, plant, ctl)
    assert not r.failure and len(rec.X) == 300
    X, T = np.array(rec.X), np.array(rec.T)
    for integrator, sub in (("bs3", None), ("rk4", COMPLIANT_RK4_SUBSTEPS)):
        p = CompliantPlant(rec.p.mechanism, integrator=integrator, substeps=sub)
        eq = eth = 0.0
        for k in range(len(X) - 1):
            p.set_state(X[k])
            p.advance(T[k], 0.002)
            d = p.x - X[k + 1]
            eq, eth = max(eq, np.abs(d[:2]).max()), max(eth, np.abs(d[4:7]).max())
        assert eq < 1e-7 and eth < 1e-6, (integrator, eq, eth)


def test_compiled_loop_equals_the_interpreted_one():
    """The compliant plant's kernels run the closed loop compiled end to end with the
    same numbers, bit for bit, as the interpreted loop through its methods."""
    from rapm.experiments.run import Experiment, run
    from rapm.simulation.scenario import from_spec

    e = Experiment(
        mechanism=str(EXAMPLE),
        controller="apd",
        controller_options={"Kp": 17500.0, "Kv": 150.0, "preload": 1.5},
        scenario=from_spec("realistic"),
        duration=0.3,
    )
    fast = run(e)
    slow = run(Experiment(**{**e.__dict__, "engine": "python"}))
    assert not fast.failure
    assert np.array_equal(fast.qe, slow.qe) and np.array_equal(fast.tau, slow.tau)
    assert np.array_equal(fast.qa, slow.qa)
