"""Internal-force control and limit-aware distribution for every law (issue 23):
the :class:`~rapm.control.distribution.Redistribute` wrapper, its options in experiment
files, the internal-torque metric and the infeasibility verdict.

Physics: the wrapper changes only the null-space part of the torques (``S^T tau`` at
the estimate is the law's), a preload moves nothing on the rigid plant, the metric is
``|N tau|`` computed independently with numpy; engines: compiled = interpreted = lock-step
bit for bit, and no option = no wrapper (today's runs unchanged).
"""

from dataclasses import replace

import numpy as np
import pytest

import rapm
from rapm.control import make_controller
from rapm.control.distribution import Redistribute
from rapm.dynamics.distribution import null_basis
from rapm.errors import ParameterError
from rapm.experiments.run import Experiment, load_experiment, run
from rapm.simulation.loop import simulate
from rapm.simulation.result import metrics
from rapm.simulation.rigid import RigidPlant
from rapm.simulation.scenario import IDEAL, REALISTIC
from rapm.simulation.verdicts import verdicts
from rapm.trajectories import paper_circle

TS = 0.002
OPTIONS = {
    "preload": {"preload": 1.5},
    "min_norm": {"distribution": "min_norm", "preload": 0.5},
    "limits": {"distribution": "limits", "torque_limit": 20.0, "preload": 1.5},
    "limits_tight": {"distribution": "limits", "torque_limit": 3.0},
    "minimax": {"distribution": "minimax"},
    "flank": {"distribution": "flank", "torque_limit": 20.0, "flank_margin": 0.5},
    "schedule": {"preload": {"t": [0.0, 0.3], "value": [0.0, 2.0]}},
}


@pytest.fixture(scope="module")
def shang():
    return rapm.load_mechanism("shang2009")


def _exp(kind="apd", duration=0.4, scenario=REALISTIC, **opts):
    extra = {"map": "pinv"} if kind == "coordination" else {}
    return Experiment(
        controller=kind,
        controller_options={**extra, **opts},
        scenario=scenario,
        duration=duration,
    )


def test_no_option_is_no_wrapper(shang):
    ctl = make_controller("apd", shang, paper_circle(), TS)
    assert not isinstance(ctl, Redistribute)
    wrapped = make_controller("apd", shang, paper_circle(), TS, preload=0.0)
    assert isinstance(wrapped, Redistribute)


@pytest.mark.parametrize("name", list(OPTIONS))
def test_compiled_equals_interpreted(name):
    exp = _exp(**OPTIONS[name])
    a, b = run(replace(exp, engine="fast")), run(replace(exp, engine="python"))
    assert a.stable and b.stable
    for key in ("tau", "qa", "qe"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert set(a.signals) == set(b.signals)
    for key in a.signals:
        np.testing.assert_array_equal(a.signals[key], b.signals[key], err_msg=key)


def test_zero_preload_on_the_law_is_the_law_bit_for_bit():
    a = run(_exp())
    b = run(_exp(preload=0.0))
    np.testing.assert_array_equal(a.tau, b.tau)
    np.testing.assert_array_equal(a.qe, b.qe)


@pytest.mark.parametrize("kind", ["apd", "coordination", "computed_torque", "pd"])
@pytest.mark.parametrize("name", ["preload", "limits", "minimax", "flank"])
def test_only_the_null_space_part_changes(shang, kind, name):
    """Step a law and its wrapped copy on the same readings: ``S^T tau`` at the law's
    estimate is the same, and with ``distribution = "law"`` the change is ``Z p``."""
    traj = paper_circle()
    ref = run(_exp(kind, scenario=REALISTIC))  # readings of a realistic run
    law = make_controller(
        kind, shang, traj, TS, **({"map": "pinv"} if kind == "coordination" else {})
    )
    opts = {"map": "pinv"} if kind == "coordination" else {}
    wrapped = make_controller(kind, shang, traj, TS, **opts, **OPTIONS[name])
    law.reset(ref.qa[0])
    wrapped.reset(ref.qa[0])
    for k in range(0, len(ref.t), 7):
        qa = ref.qa[k]
        t1 = law.step(k, ref.t[k], qa)
        t2 = wrapped.step(k, ref.t[k], qa)
        S = shang.jacobian(law.signals()["qe_hat"])
        np.testing.assert_allclose(S.T @ t2, S.T @ t1, atol=1e-9 * (1 + np.abs(S.T @ t1).max()))
        if name == "preload":
            Z = null_basis(S)
            np.testing.assert_allclose(Z.T @ (t2 - t1), [1.5], atol=1e-9)
        if name == "limits":
            assert np.all(np.abs(t2) <= 20.0 * (1 + 1e-12))
        if name == "flank" and wrapped.signals()["distribution_status"][0] == 0:
            assert np.all(t2 >= 0.5 - 1e-9)  # the default signs: those of Z (all +)
        for _ in range(6):  # the samples in between, for the observers' memory
            if k + 1 + _ < len(ref.t):
                law.step(k + 1 + _, ref.t[k + 1 + _], ref.qa[k + 1 + _])
                wrapped.step(k + 1 + _, ref.t[k + 1 + _], ref.qa[k + 1 + _])


def test_a_preload_moves_nothing_but_its_hold_leak(shang):
    """Computed torque re-distributed with minimum norm on the ideal plant, with and
    without a 2 N m preload: a null-space torque moves nothing at the instant it is
    computed, but held for T_s while S changes it leaks a task force of order
    p |dS/dt| T_s. So the two
    runs differ by an amount first order in T_s (halved with T_s; measured 2.29e-7 m at
    2 ms, 1.14e-7 m at 1 ms over 0.6 s), far below the tracking error; the metric reads
    the preload."""
    gap = {}
    for ts in (0.002, 0.001):
        e = replace(
            _exp("computed_torque", duration=0.6, scenario=IDEAL, distribution="min_norm"),
            sample_time=ts,
        )
        a = run(e)
        b = run(replace(e, controller_options={"distribution": "min_norm", "preload": 2.0}))
        gap[ts] = np.max(np.abs(a.qe - b.qe))
        assert gap[ts] < 1e-3 * np.max(np.linalg.norm(a.e_task, axis=1))
        assert not np.array_equal(a.tau, b.tau)
        ma, mb = metrics(a), metrics(b)
        assert ma["rms_internal_torque_Nm"] < 1e-9
        assert abs(mb["rms_internal_torque_Nm"] - 2.0) < 1e-9
    assert 0.4 < gap[0.001] / gap[0.002] < 0.6


def test_scheduled_preload_follows_its_schedule(shang):
    r = run(_exp(scenario=IDEAL, **OPTIONS["schedule"]))
    z = r.signals["internal_torque"][:, 0]
    law = run(_exp(scenario=IDEAL))
    z_law = np.array(
        [null_basis(shang.jacobian(q))[:, 0] @ t for q, t in zip(law.qe_hat, law.tau, strict=True)]
    )
    expect = np.interp(r.t, [0.0, 0.3], [0.0, 2.0])
    np.testing.assert_allclose(z - z_law, expect, atol=1e-6)


def test_internal_torque_metric_is_the_null_space_part_in_every_run(shang):
    """``rms_internal_torque_Nm`` against numpy's projector at ``qe_hat``, in the metrics
    of every run (no model passed: the run's own), 0 on the five-bar (n = m)."""
    r = run(_exp(preload=1.0))
    m = metrics(r)
    it = []
    for q, t in zip(r.qe_hat, r.tau, strict=True):
        S = shang.jacobian(q)
        N = np.eye(3) - S @ np.linalg.solve(S.T @ S, S.T)
        it.append(np.linalg.norm(N @ t))
    assert abs(m["rms_internal_torque_Nm"] - np.sqrt(np.mean(np.square(it)))) < 1e-9
    fb = run(
        Experiment(mechanism="fivebar", trajectory=_fivebar_circle(), duration=0.2, scenario=IDEAL)
    )
    assert metrics(fb)["rms_internal_torque_Nm"] < 1e-9


def _fivebar_circle():
    m = rapm.load_mechanism("fivebar")
    from rapm.trajectories import Circle

    c = np.asarray(m.home, dtype=float)
    return Circle(center=(float(c[0]), float(c[1]) - 0.02), radius=0.02, speed=0.1)


def test_infeasible_task_force_is_a_verdict_not_a_silent_clip():
    r = run(_exp(**OPTIONS["limits_tight"]))
    st = r.signals["distribution_status"][:, 0]
    v = verdicts(r)
    assert v["infeasible_torque"] and v["infeasible_torque_samples"] == int(np.sum(st == 1)) > 0
    assert "infeasible torque" in metrics(r)["verdict"] and not metrics(r)["ok"]
    assert np.max(np.abs(r.tau)) <= 3.0 * (1 + 1e-12)  # within the limit, not clipped after
    ok = run(_exp(**OPTIONS["limits"]))
    assert not verdicts(ok)["infeasible_torque"] and verdicts(ok)["infeasible_torque_samples"] == 0
    assert not verdicts(run(_exp()))["infeasible_torque"]  # a run without the wrapper


def test_lockstep_lanes_equal_their_runs(shang):
    from rapm.experiments.batch import run_batch

    exps = [replace(_exp(preload=p), seed=s) for p in (0.0, 1.5) for s in (0, 1)]
    batch = run_batch(exps, workers=1, keep_series=True)
    for e, m in zip(exps, batch, strict=True):
        alone = run(e)
        np.testing.assert_array_equal(m["result"].tau, alone.tau)
        assert m["rms_internal_torque_Nm"] == metrics(alone)["rms_internal_torque_Nm"]


def test_a_python_controller_is_redistributed_too(shang):
    """A protocol-only controller (no observer, no kernel): the wrapper uses the forward
    kinematics of the readings, and the loop runs it through its step."""

    class Hold:
        name = "hold"

        def __init__(self, model, trajectory, sample_time, Kp=400.0):
            self.n = model.n
            self.sample_time = sample_time
            self.Kp = Kp

        def reset(self, qa):
            self.q0 = np.array(qa, dtype=float)

        def step(self, k, t, qa):
            return self.Kp * (self.q0 - qa)

        def signals(self):
            return {}

    traj = paper_circle()
    ctl = Redistribute(Hold(shang, traj, TS), shang, preload=1.0, trajectory=traj)
    r = simulate(RigidPlant(shang), ctl, traj, shang, TS, duration=0.1)
    assert len(r.t) > 1 and "distribution_status" in r.signals
    np.testing.assert_allclose(r.signals["internal_torque"][1:, 0], 1.0, atol=1e-6)


@pytest.mark.parametrize(
    ("opts", "field"),
    [
        ({"distribution": "limit"}, "controller.distribution"),
        ({"distribution": "limits"}, "controller.torque_limit"),
        ({"torque_limit": -1.0}, "controller.torque_limit"),
        ({"preload": [1.0, 2.0]}, "controller.preload"),
        ({"preload": "big"}, "controller.preload"),
        ({"preload": {"t": [0.0, 0.0], "value": [1.0, 2.0]}}, "controller.preload.t"),
        ({"flank_signs": [1, 0, 1]}, "controller.flank_signs"),
        (
            {"distribution": "flank", "torque_limit": 1.0, "flank_margin": 2.0},
            "controller.flank_margin",
        ),
    ],
)
def test_bad_options_name_the_field(shang, opts, field):
    with pytest.raises(ParameterError) as exc:
        make_controller("apd", shang, paper_circle(), TS, **opts)
    assert str(exc.value).startswith(field + " = ")


def test_experiment_file_and_cli(tmp_path, capsys):
    from rapm.cli.main import main

    exp = load_experiment("examples/paper_apd_preload.toml")
    assert exp.controller_options == {
        "preload": 1.5,
        "distribution": "limits",
        "torque_limit": 20.0,
    }
    bad = tmp_path / "bad.toml"
    bad.write_text(open("examples/paper_apd_preload.toml").read().replace('"limits"', '"lmits"'))
    assert main(["simulate", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rapm simulate: error:")
    assert "controller.distribution = 'lmits'" in err[0] and "did you mean 'limits'" in err[0]
    assert not (tmp_path / "o").exists()


def test_the_wrapped_compiled_loop_allocates_nothing_per_sample():
    """As tests/test_no_allocation.py for the built-ins: the NRT allocations of a
    wrapped law's compiled run (fresh process, ``NUMBA_NRT_STATS=1``) are the same for
    50 and 400 samples, for every distribution."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    from rapm._jit import JIT_ENABLED

    if not JIT_ENABLED:
        pytest.skip("counts compiled allocations")
    tests = Path(__file__).resolve().parent
    sys.path.insert(0, str(tests))
    try:
        from test_no_allocation import SCRIPT, SRC
    finally:
        sys.path.remove(str(tests))
    laws = {
        name: ("apd", OPTIONS[name]) for name in ("preload", "limits_tight", "minimax", "flank")
    }
    laws["coordination_schedule"] = ("coordination", {"map": "pinv", **OPTIONS["schedule"]})
    env = dict(os.environ, NUMBA_NRT_STATS="1")
    env["PYTHONPATH"] = SRC + os.pathsep + env.get("PYTHONPATH", "")
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT, json.dumps([laws, ["rk4"], [0.1, 0.8]])],
        env=env,
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    counts = json.loads(done.stdout.strip().splitlines()[-1])
    for name in laws:
        short, long = counts[f"{name}/rk4/0.1"], counts[f"{name}/rk4/0.8"]
        assert short["stable"] and long["stable"], (name, short, long)
        assert (short["samples"], long["samples"]) == (51, 401)
        assert long["alloc"] == short["alloc"], (name, short, long)


def test_a_clone_runs_as_the_original(shang):
    traj = paper_circle()
    proto = make_controller("apd", shang, traj, TS, **OPTIONS["limits"])
    twin = proto.clone()
    assert twin._dist.work.Z is not proto._dist.work.Z and twin.inner is not proto.inner
    a = simulate(RigidPlant(shang), REALISTIC.wrap_controller(proto), traj, shang, TS, 0.2)
    b = simulate(RigidPlant(shang), REALISTIC.wrap_controller(twin), traj, shang, TS, 0.2)
    np.testing.assert_array_equal(a.tau, b.tau)


def test_option_checks_that_depend_on_the_choice(shang):
    traj = paper_circle()
    # the flank margin is held against the limit only for flank
    make_controller("apd", shang, traj, TS, distribution="limits", torque_limit=0.05)
    with pytest.raises(ParameterError, match=r"^controller\.flank_margin = "):
        make_controller("apd", shang, traj, TS, distribution="flank", torque_limit=0.05)

    class NoSampleTime:
        name = "bare"
        n = 3

        def reset(self, qa):
            pass

        def step(self, k, t, qa):
            return np.zeros(3)

        def signals(self):
            return {}

    with pytest.raises(ParameterError, match=r"^controller\.preload = .*sample_time"):
        Redistribute(NoSampleTime(), shang, preload=OPTIONS["schedule"]["preload"])
    Redistribute(NoSampleTime(), shang, preload=1.0)  # a constant needs no clock
