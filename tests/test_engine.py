"""The one closed-loop engine: compiled and interpreted runs of the same loop agree bit
for bit, the built-in laws reproduce the runs recorded before the rewrite, and a
controller the engine does not know runs through the same loop with its failures named.
"""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from rapm.control import Law, OneSampleDelay, TorqueSaturation, make_controller
from rapm.errors import ParameterError
from rapm.experiments.run import Experiment, run
from rapm.simulation.loop import simulate
from rapm.simulation.result import SERIES, metrics
from rapm.simulation.rigid import RigidPlant
from rapm.simulation.scenario import IDEAL, REALISTIC, from_spec
from rapm.simulation.wrappers import QuantizedEncoders
from rapm.studies.reproduce import PAPER_CONTROLLERS
from rapm.trajectories import paper_circle

DATA = Path(__file__).parent / "data"

CASES = {
    **PAPER_CONTROLLERS,
    "computed_torque": ("computed_torque", {}),
    "pd": ("pd", {}),
    "apd_filtered_desired": (
        "apd",
        {"velocity": "filtered", "cutoff_hz": 60.0, "friction_velocity": "desired"},
    ),
    "coordination_difference_joint": (
        "coordination",
        {"map": "pinv", "eps_rate": "difference", "friction": "joint", "friction_velocity": "none"},
    ),
}


def _both(exp):
    return run(replace(exp, engine="fast")), run(replace(exp, engine="python"))


def _assert_same(a, b):
    assert a.stable == b.stable
    assert a.failure == b.failure
    assert a.controller == b.controller
    for key in SERIES:
        x, y = np.asarray(getattr(a, key)), np.asarray(getattr(b, key))
        assert x.shape == y.shape, key
        np.testing.assert_array_equal(x, y, err_msg=key)  # bit for bit (NaN == NaN)
    assert set(a.signals) == set(b.signals)
    for key in a.signals:
        np.testing.assert_array_equal(a.signals[key], b.signals[key], err_msg=key)


@pytest.mark.parametrize("scenario", [IDEAL, REALISTIC], ids=["ideal", "realistic"])
@pytest.mark.parametrize("name", list(CASES))
def test_compiled_equals_interpreted(scenario, name):
    kind, opts = CASES[name]
    exp = Experiment(
        controller=kind, controller_options=dict(opts), scenario=scenario, seed=7, duration=0.5
    )
    a, b = _both(exp)
    _assert_same(a, b)
    assert metrics(a) == metrics(b) or not a.stable


# the runs of tests/data/baseline_dc60c32.npz, recorded on main before the rewrite
BASELINE = {
    "apd": ("apd", {}),
    "apd_desired_filtered": (
        "apd",
        {"friction_velocity": "desired", "velocity": "filtered", "cutoff_hz": 60.0},
    ),
    "coord_pinv": ("coordination", {"map": "pinv"}),
    "coord_transpose": ("coordination", {"map": "transpose"}),
    "coord_pinv_diff_joint": (
        "coordination",
        {"map": "pinv", "eps_rate": "difference", "friction": "joint", "R": [20.0, 25.0]},
    ),
    "ct": ("computed_torque", {}),
    "pd": ("pd", {}),
}


@pytest.mark.parametrize("scenario", ["ideal", "realistic"])
@pytest.mark.parametrize("name", list(BASELINE))
def test_builtins_equal_the_runs_recorded_before_the_rewrite(scenario, name):
    data = np.load(DATA / "baseline_dc60c32.npz")
    meta = json.loads((DATA / "baseline_dc60c32.json").read_text())
    key = f"{scenario}__{name}__fast"
    kind, opts = BASELINE[name]
    assert meta[key]["kind"] == kind and meta[key]["options"] == opts
    # the realistic machine of dc60c32 had no encoder-offset error (issue 15 added it,
    # on its own random stream): switched off, the draws are the recorded ones
    sc = replace(from_spec(scenario), offset_error=0.0)
    # and the recorded runs integrated the plant by RK4 with 10 substeps, the default then
    r = run(
        Experiment(
            controller=kind,
            controller_options=opts,
            scenario=sc,
            seed=3,
            duration=0.4,
            integrator="rk4",
        )
    )
    assert r.stable == meta[key]["stable"] and len(r.t) == meta[key]["n"]
    np.testing.assert_allclose(r.qa, data[key + "__qa"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.tau, data[key + "__tau"], rtol=1e-12, atol=1e-12)


def test_unstable_and_failed_runs_flagged_identically():
    kind, opts = PAPER_CONTROLLERS["coordination_transpose"]
    a, b = _both(Experiment(controller=kind, controller_options=opts, scenario=REALISTIC))
    assert not a.stable and a.failure.startswith("diverged")
    _assert_same(a, b)
    a, b = _both(Experiment(max_task_error=1e-4, scenario=from_spec("delay,saturation")))
    assert not a.stable and len(a.t) < 701
    _assert_same(a, b)
    # a huge gain throws the plant out of its workspace (a plant failure, not divergence)
    exp = Experiment(controller="pd", controller_options={"Kp": 5e6, "Kd": 0.0}, max_task_error=1.0)
    a, b = _both(exp)
    assert not a.stable and "reach of chain" in a.failure
    _assert_same(a, b)


def test_past_the_trajectory_and_other_sample_times():
    a, b = _both(Experiment(duration=1.6, scenario=REALISTIC, seed=3))  # reference extended
    _assert_same(a, b)
    a, b = _both(Experiment(sample_time=0.001, substeps=3, scenario=REALISTIC, duration=0.3))
    _assert_same(a, b)


def test_same_seed_same_bits_and_seeds_differ():
    exp = Experiment(scenario=REALISTIC, seed=11, duration=0.3)
    a, b = run(exp), run(exp)
    np.testing.assert_array_equal(a.tau, b.tau)
    c = run(replace(exp, seed=12))
    assert not np.array_equal(a.tau, c.tau)
    with pytest.raises(ParameterError):
        Experiment(engine="gpu")


# --------------------------------------------- controllers the engine does not know
class Hold:
    """The simplest controller of the documented protocol: holds the start pose with a
    joint PD on the encoders (no settings(), no sample_time attribute)."""

    name = "hold"

    def __init__(self, model, trajectory, sample_time, Kp=800.0, fail_at=None, shape=None):
        self.n = model.n
        self.Kp = Kp
        self.fail_at = fail_at
        self.shape = shape

    def reset(self, qa):
        self.q0 = np.array(qa, dtype=float)
        self.prev = self.q0.copy()

    def step(self, k, t, qa):
        if self.fail_at is not None and k == self.fail_at:
            raise ZeroDivisionError("on purpose")
        if self.shape is not None and k == 5:
            return np.zeros(self.shape)
        tau = self.Kp * (self.q0 - qa) - 10.0 * (qa - self.prev) / 0.002
        self.prev = np.array(qa)
        return tau

    def signals(self):
        return {"prev": self.prev}


def _plant(m):
    return QuantizedEncoders(RigidPlant(m), 2 * np.pi / 2**17)


def test_a_protocol_only_controller_runs_under_the_realistic_wrappers(shang):
    traj = paper_circle(duration=0.1)
    ctl = TorqueSaturation(OneSampleDelay(Hold(shang, traj, 0.002)), 5.0)
    r = simulate(_plant(shang), ctl, traj, shang, 0.002, max_task_error=1.0)
    assert r.stable, r.failure
    assert r.settings == {}  # no settings(): an empty record, not a crash
    assert np.max(np.abs(r.tau)) <= 5.0 and np.array_equal(r.tau[0], np.zeros(3))
    assert r.signals["prev"].shape == (len(r.t), 3)


@pytest.mark.parametrize(
    ("options", "expect"),
    [
        ({"fail_at": 7}, "the controller raised ZeroDivisionError: on purpose at sample 7"),
        ({"shape": (2,)}, "torque of shape (2,), not (3,) at sample 5"),
        ({"Kp": float("nan")}, "non-finite torque at sample 0"),
    ],
)
def test_a_failing_controller_stops_the_run_naming_sample_and_reason(shang, options, expect):
    traj = paper_circle(duration=0.1)
    r = simulate(_plant(shang), Hold(shang, traj, 0.002, **options), traj, shang, 0.002)
    assert not r.stable and expect in r.failure, r.failure
    k = int(expect.split("sample ")[1].split()[0])
    assert len(r.t) == k  # the samples before are kept
    assert f"t = {k * 0.002:.4f} s" in r.failure


def test_a_controller_for_another_sample_time_or_machine_is_refused(shang, fivebar):
    traj = paper_circle(duration=0.1)
    ctl = make_controller("apd", shang, traj, 0.001)
    with pytest.raises(ParameterError, match=r"built for T_s = 0.001 s but the loop runs at 0.002"):
        simulate(RigidPlant(shang), OneSampleDelay(ctl), traj, shang, 0.002)
    with pytest.raises(ParameterError, match="drives 3 chains, the mechanism has 2"):
        simulate(RigidPlant(fivebar), Hold(shang, traj, 0.002), traj, fivebar, 0.002)


class ZeroLaw(Law):
    """A Python law on the Law base: zero torque, one signal."""

    name = "zero"

    def law(self, k, est, ref):
        return np.zeros(self.n), {}


def test_a_python_law_on_the_base_gets_the_observer_signals(shang):
    traj = paper_circle(duration=0.05)
    ctl = ZeroLaw(shang, traj, 0.002)
    assert ctl.compiled_step() is None
    r = simulate(RigidPlant(shang), ctl, traj, shang, 0.002)
    assert r.stable and np.all(r.tau == 0.0)
    np.testing.assert_allclose(r.qe_hat, r.qe, atol=1e-9)  # exact encoders: FK is exact
    assert r.settings == {"kind": "zero", "velocity": "backward_difference", "cutoff_hz": 100.0}


def test_another_integrator_runs_compiled_and_equals_interpreted():
    exp = Experiment(
        integrator="bs3",
        scenario=REALISTIC,
        duration=0.2,
        controller="coordination",
        controller_options={"map": "pinv"},
    )
    a, b = _both(exp)
    _assert_same(a, b)
    assert a.stable and a.settings["experiment"]["integrator"] == "bs3"
    # the same physics: on the ideal plant (exact encoders, no count flips feeding back)
    ideal = replace(exp, scenario=IDEAL)
    bs3, ref = run(ideal), run(replace(ideal, integrator="rk4", substeps=200))
    assert np.max(np.abs(bs3.qe - ref.qe)) < 1e-6
