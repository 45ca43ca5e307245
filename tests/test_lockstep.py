"""Lock-step batches: every lane of a lock-step call equals the same run done alone,
bit for bit, whatever the law, scenario, integrator, and whatever the other lanes do
(diverge, leave the workspace, never start); the batch API, the executors and the
sweep give the records they gave run by run."""

import importlib.util
from dataclasses import replace

import numpy as np
import pytest

from rapm.experiments import unit
from rapm.experiments.batch import run_batch, seeded
from rapm.experiments.executors import map_runs
from rapm.experiments.run import Experiment, build, run, simulate_built
from rapm.experiments.unit import _Setup, lane_groups, run_one
from rapm.simulation import lockstep
from rapm.simulation.lockstep import simulate_lockstep
from rapm.simulation.result import SERIES
from rapm.simulation.scenario import IDEAL, REALISTIC
from rapm.studies.reproduce import PAPER_CONTROLLERS

LAWS = {
    "apd": ("apd", {}),
    "coordination_pinv": PAPER_CONTROLLERS["coordination_pinv"],
    "coordination_transpose": PAPER_CONTROLLERS["coordination_transpose"],
    "computed_torque": ("computed_torque", {}),
    "pd": ("pd", {}),
}
if importlib.util.find_spec("rapm_adaptive_friction") is not None:
    LAWS["adaptive_friction"] = ("adaptive_friction", {})


def _same(a, b):
    """Bit for bit (NaN == NaN): series, signals, verdict and message."""
    assert (a.stable, a.failure, a.controller) == (b.stable, b.failure, b.controller)
    for key in SERIES:
        x, y = np.asarray(getattr(a, key)), np.asarray(getattr(b, key))
        assert x.shape == y.shape, key
        np.testing.assert_array_equal(x, y, err_msg=key)
    assert set(a.signals) == set(b.signals)
    for key in a.signals:
        np.testing.assert_array_equal(a.signals[key], b.signals[key], err_msg=key)
    assert a.settings == b.settings


def _alone_and_lanes(exps):
    """Each experiment run alone, and all of them as lanes of one lock-step call."""
    alone = [simulate_built(e, *build(e)) for e in exps]
    built = [build(e) for e in exps]
    e0 = exps[0]
    lanes = simulate_lockstep(
        [b[1] for b in built],
        [b[2] for b in built],
        e0.trajectory,
        built[0][0],
        e0.sample_time,
        e0.duration,
        e0.max_task_error,
    )
    return alone, lanes


@pytest.mark.parametrize("integrator", ["rk4", "bs3"])
@pytest.mark.parametrize("scenario", [IDEAL, REALISTIC], ids=["ideal", "realistic"])
@pytest.mark.parametrize("name", list(LAWS))
def test_every_lane_equals_its_run_alone(name, scenario, integrator):
    kind, opts = LAWS[name]
    base = Experiment(
        controller=kind,
        controller_options=dict(opts),
        scenario=scenario,
        integrator=integrator,
        duration=0.3,
    )
    exps = seeded(base, 3, root_seed=12)
    alone, lanes = _alone_and_lanes(exps)
    for a, b in zip(alone, lanes, strict=True):
        _same(a, b)
    if scenario is REALISTIC:  # the lanes are different plants, not copies of one
        assert not np.array_equal(lanes[0].tau, lanes[1].tau)


def test_failing_lanes_are_frozen_beside_running_ones():
    pinv, transpose = (
        PAPER_CONTROLLERS["coordination_pinv"],
        PAPER_CONTROLLERS["coordination_transpose"],
    )
    good = Experiment(controller=pinv[0], controller_options=dict(pinv[1]), scenario=REALISTIC)
    # the transpose map diverges on the realistic plant (tests/test_engine.py): one
    # lock-step call, diverging lanes between running ones
    bad = replace(good, controller_options=dict(transpose[1]))
    exps = [replace(good, seed=1), replace(bad, seed=2), replace(good, seed=3), replace(bad)]
    alone, lanes = _alone_and_lanes(exps)
    for a, b in zip(alone, lanes, strict=True):
        _same(a, b)
    assert [r.stable for r in lanes] == [True, False, True, False]
    assert all(lanes[i].failure.startswith("diverged") for i in (1, 3))
    assert len(lanes[0].t) == 701 and len(lanes[1].t) < 701
    # a huge gain throws its plant out of the workspace beside a lane that runs on
    pd = Experiment(controller="pd", max_task_error=1.0, duration=0.3)  # no torque limit
    leaves = replace(pd, controller_options={"Kp": 5e6, "Kd": 0.0}, seed=5)
    alone, lanes = _alone_and_lanes([leaves, pd, replace(leaves, seed=6)])
    for a, b in zip(alone, lanes, strict=True):
        _same(a, b)
    assert lanes[1].stable and len(lanes[0].t) < len(lanes[1].t)
    assert "reach of chain" in lanes[0].failure and "reach of chain" in lanes[2].failure


def test_mixed_lanes_are_grouped_and_the_rest_run_alone():
    """Laws, integrators and delays differ: one lock-step call per kind of lane."""
    base = Experiment(scenario=REALISTIC, duration=0.2)
    exps = [
        base,
        replace(base, controller="pd", seed=1),
        replace(base, integrator="rk4", seed=2),
        replace(base, seed=3, scenario=IDEAL),  # no delay line: a call of its own
        replace(base, seed=4),
        replace(base, controller="coordination", controller_options={"map": "transpose"}),
        replace(base, controller="coordination", controller_options={"map": "pinv"}, seed=6),
    ]
    keys = []
    for e in exps:
        _, p, c = build(e)
        keys.append(lockstep.lockstep_key(p, c))
    assert keys[0] == keys[4] and len(set(keys)) == 5
    assert keys[5] == keys[6]  # the map option does not change the records' types
    alone, lanes = _alone_and_lanes(exps)
    for a, b in zip(alone, lanes, strict=True):
        _same(a, b)


def test_lane_groups_cut_at_the_width_and_keep_keys_apart():
    base = Experiment(duration=0.2)
    exps = [replace(base, seed=i) for i in range(37)]
    exps[5] = replace(exps[5], engine="python")  # runs alone
    exps[9] = replace(exps[9], sample_time=0.001)  # another grid
    groups = lane_groups(exps, 16)
    assert sorted(i for g in groups for i in g) == list(range(37))
    assert [5] in groups and [9] in groups
    assert [len(g) for g in groups if len(g) > 1] == [16, 16, 3]
    assert all(g == sorted(g) for g in groups)
    assert lane_groups(exps, 1) == [[i] for i in range(37)]


def test_batch_of_a_width_that_does_not_divide_it_equals_run_one(monkeypatch):
    kind, opts = PAPER_CONTROLLERS["coordination_pinv"]
    base = Experiment(
        controller=kind, controller_options=dict(opts), scenario=REALISTIC, duration=0.3
    )
    exps = seeded(base, 11, root_seed=4)
    exps[2] = replace(exps[2], controller="apd", controller_options={})
    exps[6] = replace(exps[6], engine="python")
    exps[7] = replace(exps[7], integrator="rk4")
    setup = _Setup()
    one = [run_one(e, i, after=0.1, setup=setup) for i, e in enumerate(exps)]
    monkeypatch.setattr(unit, "LANE_WIDTH", 4)
    monkeypatch.setattr("rapm.experiments.batch.LANE_WIDTH", 4)
    for workers in (1, 2):
        assert run_batch(exps, workers=workers, after=0.1) == one
    full = run_batch(exps, workers=2, after=0.1, keep_series=True, internal_torque=True)
    for e, m in zip(exps, full, strict=True):
        _same(run(e), m["result"])
        assert "rms_internal_torque_Nm" in m
    assert map_runs(exps, "local", workers=2, after=0.1) == one
    assert map_runs(exps, "local", workers=1, chunk=5, after=0.1) == one


def test_a_raising_run_in_a_group_gets_its_own_error_record():
    """The executors keep a record per run: a group in which one run raises is run again
    one run at a time, so the others keep their numbers."""
    base = Experiment(scenario=REALISTIC, duration=0.2)
    exps = seeded(base, 4, root_seed=8)
    # a parameter the law does not have: that run's construction raises
    bad = replace(exps[1], controller_options={"no_such_gain": 1.0})
    assert unit.lane_key(bad) == unit.lane_key(exps[0])  # one group
    recs = map_runs([exps[0], bad, exps[2], exps[3]], "local", workers=1, retries=0)
    assert recs[1]["stable"] is False and recs[1]["failure"].startswith("error after 1")
    assert [recs[i] for i in (0, 2, 3)] == [run_one(exps[i], i) for i in (0, 2, 3)]


def test_a_lane_built_alone_is_left_where_its_run_ended():
    """Like simulate: each controller and plant object ends where its own run ended."""
    exps = seeded(Experiment(scenario=REALISTIC, duration=0.1), 2, root_seed=2)
    built = [build(e) for e in exps]
    rs = simulate_lockstep(
        [b[1] for b in built], [b[2] for b in built], exps[0].trajectory, built[0][0], 0.002, 0.1
    )
    for e, (_, p, _), r in zip(exps, built, rs, strict=True):
        qe, _ = p.state()
        np.testing.assert_array_equal(qe, r.qe[-1])  # the last sample is not advanced
        alone = simulate_built(e, *build(e))
        np.testing.assert_array_equal(alone.tau, r.tau)
