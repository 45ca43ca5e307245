"""Faults: the plant wrappers' physics, detection, isolation, reconfiguration and safe stops
(each closed-loop test fails if detection or reconfiguration is removed), the verdicts,
and faults in experiment files, sweeps and the batch API."""

import math
from dataclasses import replace

import numpy as np
import pytest

import rapm
from rapm.errors import ParameterError
from rapm.faults import Fault, FaultTolerant, SafeStop, Thresholds, fault_from_dict
from rapm.simulation.plant_faults import apply_faults
from rapm.simulation.rigid import RigidPlant
from rapm.simulation.scenario import REALISTIC
from rapm.studies.faults import FaultStudy, controllability_map, run_case

STUDY = FaultStudy()
TH = Thresholds()  # the measured defaults (docs/faults.md)


# ------------------------------------------------------------------ records, wrappers
@pytest.mark.parametrize(
    ("kw", "field"),
    [
        (dict(kind="actuator_gone"), "fault.kind"),
        (dict(kind="actuator_lost", chain=0), "fault.chain"),
        (dict(kind="actuator_lost", start=-1.0), "fault.start"),
        (dict(kind="derating", magnitude=0.0), "fault.magnitude"),
        (dict(kind="dropped_samples", magnitude=1.5), "fault.magnitude"),
        (dict(kind="encoder_noise", magnitude=-1e-3), "fault.magnitude"),
    ],
)
def test_bad_fault_records_name_the_field(kw, field):
    with pytest.raises(ParameterError) as e:
        Fault(**kw)
    assert e.value.field == field
    with pytest.raises(ParameterError, match="unknown key"):
        fault_from_dict({"kind": "actuator_lost", "chan": 2})


def _plant(shang, faults=()):
    p = apply_faults(RigidPlant(shang), faults)
    p.reset(np.array([0.29, 0.29]), np.zeros(2))
    return p


def test_lost_actuator_is_the_plant_with_that_torque_zero(shang):
    tau = np.array([0.8, -0.5, 0.3])
    a = _plant(shang, (Fault("actuator_lost", 2, start=0.004),))
    b = _plant(shang)
    for k in range(6):
        a.advance(tau, 0.002)
        b.advance(tau if k < 2 else tau * [1, 0, 1], 0.002)
    assert np.array_equal(a.state()[0], b.state()[0])
    assert np.array_equal(a.state()[1], b.state()[1])


def test_derating_clips_that_actuator_only(shang):
    tau = np.array([0.8, -0.5, 0.3])
    a = _plant(shang, (Fault("derating", 1, start=0.0, magnitude=0.2),))
    b = _plant(shang)
    for _ in range(4):
        a.advance(tau, 0.002)
        b.advance(np.array([0.2, -0.5, 0.3]), 0.002)
    assert np.array_equal(a.state()[0], b.state()[0])


def test_encoder_faults_change_only_that_reading(shang):
    tau = np.array([0.8, -0.5, 0.3])
    faults = (
        Fault("encoder_frozen", 1, start=0.004),
        Fault("encoder_bias", 2, start=0.004, magnitude=0.01),
        Fault("dropped_samples", 3, start=0.004, magnitude=1.0),  # every sample lost
    )
    p = _plant(shang, faults)
    truth = _plant(shang)
    readings = []
    for _ in range(6):
        readings.append((p.measure(), truth.measure()))
        p.advance(tau, 0.002)
        truth.advance(tau, 0.002)
    q, t = map(np.array, zip(*readings, strict=True))
    assert np.array_equal(q[:2], t[:2])  # before the start
    assert np.all(q[2:, 0] == t[2, 0]) and np.ptp(t[2:, 0]) > 1e-5  # frozen while moving
    assert np.allclose(q[2:, 1], t[2:, 1] + 0.01, atol=1e-15)
    assert np.all(q[2:, 2] == t[1, 2])  # every sample dropped: the last one before the fault
    assert np.array_equal(p.state()[0], truth.state()[0])  # the machine itself is untouched


def test_noise_burst_is_seeded_and_of_its_std(shang):
    f = Fault("encoder_noise", 2, start=0.0, magnitude=1e-3, duration=0.5, seed=7)
    reads = []
    for _ in range(2):
        p = _plant(shang, (f,))
        reads.append(np.array([p.measure() for _ in range(2000)]))
    assert np.array_equal(reads[0], reads[1])
    dev = reads[0][:, 1] - reads[0][:, 1].mean()
    assert 0.9e-3 < dev.std() < 1.1e-3 and np.ptp(reads[0][:, 0]) == 0


def test_seized_joint_holds_its_angle_while_the_others_move(shang):
    p = _plant(shang, (Fault("actuator_seized", 3, start=0.0),))
    q0 = p.measure()
    for _ in range(100):
        p.advance(np.array([1.0, -1.0, 5.0]), 0.002)
    q = p.measure()
    # deflection of a 1e4 N m/rad spring under a few N m, and the remaining freedom used
    assert abs(q[2] - q0[2]) < 2e-3
    assert np.max(np.abs(q[:2] - q0[:2])) > 0.05


# ------------------------------------------------------------------ closed loop
def _case(faults, mode="reconfigure", seed=0):
    return run_case(STUDY, tuple(faults), mode, seed, TH)


def _rms_after(case, t0=0.5):
    r = case.result
    sel = r.t >= t0
    return float(np.sqrt(np.mean(np.sum(r.e_task[sel] ** 2, axis=1))))


def _events(case, event):
    return [(e["what"], e["chain"]) for e in case.tolerant.events if e["event"] == event]


@pytest.mark.parametrize("seed", [0, 1])
def test_no_false_alarm_on_fault_free_realistic_runs(seed):
    c = _case((), seed=seed)
    assert c.tolerant.events == [] and c.result.stable and c.metrics["ok"]


@pytest.mark.parametrize("chain", [1, 2, 3])
def test_lost_actuator_is_isolated_and_its_torque_redistributed(chain):
    c = _case((Fault("actuator_lost", chain, 0.5),))
    r = c.result
    assert _events(c, "detected") == [("actuator", chain)]  # fails without detection
    t_rec = c.metrics["verdicts"]["reconfigured_at_s"]
    assert t_rec is not None and t_rec - 0.5 < 0.1
    # from the sample after reconfiguration (one-sample delay) the drive gets nothing ...
    later = r.t > t_rec + 0.003
    assert np.all(r.tau[later, chain - 1] == 0.0)  # fails without the redistribution
    # ... and the task is held: RMS below 1 mm for the rest of the circle
    assert r.stable and r.t[-1] > 1.39 and _rms_after(c) < 1e-3
    assert c.metrics["ok"], c.metrics["verdict"]


def test_redistribution_keeps_the_task_force_and_zeroes_the_lost_drive(shang):
    class Const:
        name, n = "const", 3

        def reset(self, qa):
            pass

        def step(self, k, t, qa):
            return np.array([0.7, -0.4, 0.9])

        def signals(self):
            return {}

    qe = np.array([0.30, 0.26])
    qa = shang.inverse_kinematics(qe)
    ft = FaultTolerant(Const(), shang, 0.002)
    ft.reset(qa)
    ft.lost = [0]
    tau = ft.step(0, 0.0, qa)
    S = shang.jacobian(qe)
    assert tau[0] == 0.0
    assert np.allclose(S.T @ tau, S.T @ np.array([0.7, -0.4, 0.9]), atol=1e-12)
    assert np.allclose(tau[1:], np.linalg.lstsq(S[1:].T, S.T @ [0.7, -0.4, 0.9], rcond=None)[0])
    # where the reduced machine is too ill-conditioned, it stops instead
    ft = FaultTolerant(Const(), shang, 0.002, max_condition=1.0)
    ft.reset(qa)
    ft.lost = [0]
    with pytest.raises(SafeStop, match="cannot hold the task"):
        ft.step(0, 0.0, qa)


@pytest.mark.parametrize(
    ("kind", "magnitude", "chain"),
    [
        ("encoder_frozen", 0.0, 1),
        ("encoder_bias", 0.01, 2),
        ("dropped_samples", 0.5, 2),
    ],
)
def test_encoder_fault_is_isolated_and_the_estimate_drops_it(kind, magnitude, chain):
    c = _case((Fault(kind, chain, 0.5, magnitude=magnitude),))
    assert _events(c, "detected") == [("encoder", chain)]
    assert _events(c, "reconfigured") == [("encoder", chain)]
    assert c.result.stable and _rms_after(c) < 1e-3 and c.metrics["ok"], c.metrics["verdict"]


def test_encoder_noise_is_isolated_on_every_draw_and_never_ends_unsafe():
    """A burst of encoder noise (1e-3 rad std on chain 3) over four noise draws: the
    encoder is the first and correct isolation on every draw. On some draws the momentum
    residual then also alarms, an actuator fault no lost or weakened drive explains, and
    the wrapper stops safely (measured: 1 of draws 0-3 and 2 of 0-5, with the stream keyed
    by the kind's name as with the old positional key); a run either completes with the
    reading replaced or stops safely, never diverges."""
    for s in range(4):
        c = _case((Fault("encoder_noise", 3, 0.5, magnitude=1e-3, seed=s),))
        assert _events(c, "detected")[0] == ("encoder", 3), s
        assert _events(c, "reconfigured")[0] == ("encoder", 3), s
        if c.result.stable:
            assert _rms_after(c) < 1e-3 and c.metrics["ok"], (s, c.metrics["verdict"])
        else:
            assert c.result.failure.startswith("stopped safely"), (s, c.result.failure)


def test_a_frozen_encoder_left_in_the_estimate_diverges():
    # the same fault with detection only (the law keeps the frozen reading): it is detected,
    # and it is the reconfiguration above that saves the run
    c = _case((Fault("encoder_frozen", 1, 0.5),), mode="monitor")
    assert ("encoder", 1) in _events(c, "detected")
    assert c.metrics["verdicts"]["diverged"] and not c.metrics["ok"]


def test_seized_joint_stops_the_machine_safely():
    c = _case((Fault("actuator_seized", 2, 0.5),))
    v = c.metrics["verdicts"]
    assert v["stopped_safely"] and not v["diverged"] and not c.metrics["ok"]
    assert c.result.t[-1] < 0.55 and "seized" in v["stop_reason"]
    assert np.max(np.linalg.norm(c.result.e_task, axis=1)) < 2e-3


def test_derated_actuator_is_dropped():
    c = _case((Fault("derating", 3, 0.5, magnitude=0.3),))
    assert _events(c, "reconfigured") == [("actuator", 3)]
    assert c.result.stable and _rms_after(c) < 1e-3


def test_reduced_machine_map_has_the_five_bar_singularity(shang):
    m = controllability_map(shang, points=31)
    assert np.nanmax(m["full"]) < 30  # the redundant machine is well conditioned inside
    for i in range(3):
        assert np.nanmax(m["lost"][i]) > 30  # each 2-chain machine has its singular curve


# ------------------------------------------------------------------ verdicts
def _run(mech, kind, opts, **traj):
    from rapm.experiments.run import Experiment, run
    from rapm.trajectories import Circle, paper_circle

    tr = Circle(**traj) if traj else paper_circle()
    return run(
        Experiment(
            mechanism=mech,
            trajectory=tr,
            controller=kind,
            controller_options=opts,
            scenario=REALISTIC,
        )
    )


@pytest.mark.parametrize(("kind", "opts"), [("apd", {}), ("coordination", {"map": "pinv"})])
def test_paper_controllers_on_shang2009_are_ok(kind, opts):
    from rapm.simulation.result import metrics

    m = metrics(_run("shang2009", kind, opts), None)
    assert m["ok"] and m["verdict"] == "ok"


def test_stable_but_chattering_fourchain_run_is_not_ok():
    from rapm.simulation.result import metrics

    r = _run("fourchain", "coordination", {"map": "pinv", "R": 60.0}, center=(0.25, 0.25))
    m = metrics(r, None)
    v = m["verdicts"]
    assert m["stable"] and not m["ok"]
    assert v["saturated"] and v["chattering"], m["verdict"]
    assert v["saturated_fraction"] > 0.2  # some actuator at its 60 N m limit


def test_saturation_without_a_recorded_limit_is_seen_from_the_plateaus():
    from rapm.simulation.verdicts import chatter, saturation_fraction

    t = np.arange(500) * 0.002
    smooth = np.c_[np.sin(2 * np.pi * t), np.cos(2 * np.pi * t)]
    square = np.c_[np.clip(100 * np.sin(2 * np.pi * 120 * t), -60, 60), smooth[:, 0]]
    assert saturation_fraction(smooth) == 0.0
    assert saturation_fraction(square) > 0.5
    assert chatter(smooth, 0.002) == pytest.approx((0.0, 0.0), abs=1e-9)
    hf, rev = chatter(square, 0.002)
    assert hf > 10 and rev > 100


# ------------------------------------------------------------------ files, sweeps, batch
def test_experiment_file_faults_and_bad_ones(tmp_path, capsys):
    from pathlib import Path

    from rapm.cli.main import main
    from rapm.experiments.run import load_experiment

    ex = Path(__file__).resolve().parents[1] / "examples" / "paper_actuator_lost.toml"
    exp = load_experiment(ex)
    assert exp.scenario.faults == (Fault("actuator_lost", 2, 0.5),)
    assert exp.scenario.fault_tolerance == "reconfigure"
    bad = tmp_path / "bad.toml"
    bad.write_text(ex.read_text().replace("chain = 2", "chain = 4"))
    assert main(["simulate", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "fault.chain" in err[0]
    assert exp.scenario.fault_thresholds == Thresholds(encoder=7.3e-4, encoder_rate=0.053)
    bad.write_text(ex.read_text().replace("momentum = 2.86", "momentun = 2.86"))
    assert main(["simulate", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "fault_thresholds.momentun" in capsys.readouterr().err
    assert main(["faults", "--seeds", "x", "--out", str(tmp_path / "f")]) == 2


def test_batch_and_sweep_carry_fault_verdicts():
    from rapm.experiments.batch import run_batch
    from rapm.experiments.run import Experiment
    from rapm.studies.sweep import Sweep, aggregate

    sc = replace(REALISTIC, faults=(Fault("actuator_lost", 1, 0.5),), fault_tolerance="reconfigure")
    base = Experiment(controller="coordination", controller_options={"map": "pinv"}, scenario=sc)
    sweep = Sweep(base, {"Kd": (210.0,)}, (sc,), seeds=1)
    rows = run_batch([e for _, e in sweep.experiments()])
    (m,) = rows
    assert m["verdicts"]["fault_detected_at_s"] is not None and m["ok"]
    assert math.isclose(m["verdicts"]["fault_injected_at_s"], 0.5)
    (cell,) = aggregate(sweep, rows).cells
    assert cell["n_ok"] == 1 and cell["n_fault_detected"] == 1 and cell["n_reconfigured"] == 1
    assert rapm.load_mechanism("shang2009").n == 3


def test_an_ambiguous_actuator_isolation_is_revised_on_fourchain():
    # fourchain's opposite chains have nearly parallel rows of S, so the first isolation
    # can name the wrong drive; the clean residual after that reconfiguration names the
    # right one and the wrongly dropped drive is given back (thresholds: rapm faults
    # --mechanism fourchain, docs/faults.md)
    study = FaultStudy(mechanism="fourchain")
    th = Thresholds(encoder=4.72e-4, encoder_rate=0.0559, momentum=2.64)
    seed = study.seed_values()[1][0]
    c = run_case(study, (Fault("actuator_lost", 1, 0.5),), "reconfigure", seed, th)
    rec = [e for e in c.tolerant.events if e["event"] == "reconfigured"]
    assert [e["chain"] for e in rec] == [3, 1] and "revised" in rec[-1]["action"]
    assert c.tolerant.lost == [0] and c.result.stable and _rms_after(c) < 1.5e-3


def test_the_virtual_robot_takes_machine_faults():
    """rapm virtual-robot --fault: the fault wrappers go around the robot's plant."""
    from rapm import load_mechanism
    from rapm.cli.cmd_virtual_robot import parse_fault, with_faults
    from rapm.errors import ParameterError
    from rapm.experiments.run import make_plant
    from rapm.simulation.scenario import from_spec

    m = load_mechanism("shang2009")
    sc = with_faults(from_spec("realistic"), ["actuator_lost:2@0.5", "encoder_frozen:1@0.2"], m.n)
    assert [(f.kind, f.chain, f.start) for f in sc.faults] == [
        ("actuator_lost", 2, 0.5),
        ("encoder_frozen", 1, 0.2),
    ]
    plant = sc.wrap_plant(make_plant("rigid", sc.true_mechanism(m, 0)))
    names = []
    p = plant
    while p is not None:
        names.append(type(p).__name__)
        p = getattr(p, "plant", None)
    assert len(names) >= 3  # the faults and the quantisation wrap the rigid plant
    for bad in ("actuator_lost", "actuator_lost:x@1", "nosuch:1@0.1"):
        with pytest.raises(ParameterError):
            parse_fault(bad)
    with pytest.raises(ParameterError, match=r"chain must be in 1\.\.3"):
        with_faults(from_spec("ideal"), ["actuator_lost:4@0.5"], m.n)
