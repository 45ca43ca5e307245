"""The compiled closed loop (``engine="fast"``) against the Python loop (``"python"``).

Both run the same kernels, so they must agree bit for bit: every series, the
stable flag and the failure message, for stable and unstable runs, ideal and realistic
plants, every law and its options.
"""

from dataclasses import replace

import numpy as np
import pytest

from rapm import _jit
from rapm.errors import ParameterError
from rapm.experiments.reproduce import PAPER_CONTROLLERS
from rapm.experiments.run import Experiment, build, run
from rapm.simulation import fast_loop
from rapm.simulation.result import SERIES, metrics
from rapm.simulation.scenario import IDEAL, REALISTIC, from_spec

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
    assert a.settings == b.settings or (
        {**a.settings["experiment"], "engine": None} == {**b.settings["experiment"], "engine": None}
    )


@pytest.mark.parametrize("scenario", [IDEAL, REALISTIC], ids=["ideal", "realistic"])
@pytest.mark.parametrize("name", list(CASES))
def test_fast_equals_python(scenario, name):
    kind, opts = CASES[name]
    exp = Experiment(controller=kind, controller_options=dict(opts), scenario=scenario, seed=7)
    a, b = _both(exp)
    _assert_same(a, b)
    assert metrics(a) == metrics(b) or not a.stable  # NaN-free when stable


def test_unstable_runs_flagged_identically():
    kind, opts = PAPER_CONTROLLERS["coordination_transpose"]
    exp = Experiment(controller=kind, controller_options=opts, scenario=REALISTIC, seed=0)
    a, b = _both(exp)
    assert not a.stable and a.failure.startswith("diverged")
    _assert_same(a, b)
    # a tight error bound makes even APD "diverge", at the same sample
    a, b = _both(Experiment(max_task_error=1e-4, scenario=from_spec("delay,saturation")))
    assert not a.stable and len(a.t) < 701
    _assert_same(a, b)


def test_plant_failure_identical():
    # a huge gain throws the plant out of its workspace (a PlantFailure, not divergence)
    exp = Experiment(controller="pd", controller_options={"Kp": 5e6, "Kd": 0.0}, max_task_error=1.0)
    a, b = _both(exp)
    assert not a.stable
    _assert_same(a, b)


def test_past_the_trajectory_and_other_sample_times():
    a, b = _both(Experiment(duration=1.6, scenario=REALISTIC, seed=3))  # reference on demand
    _assert_same(a, b)
    a, b = _both(Experiment(sample_time=0.001, substeps=3, scenario=REALISTIC, duration=0.3))
    _assert_same(a, b)


def test_same_seed_same_bits_and_seeds_differ():
    exp = Experiment(scenario=REALISTIC, seed=11)
    a, b = run(exp), run(exp)
    np.testing.assert_array_equal(a.tau, b.tau)
    c = run(replace(exp, seed=12))
    assert not np.array_equal(a.tau, c.tau)


def test_dispatch_and_fallback():
    exp = Experiment(scenario=REALISTIC)
    _, plant, ctl = build(exp)
    fast_loop.unwrap(plant, ctl)  # the known composition
    with pytest.raises(fast_loop.Unsupported):
        fast_loop.unwrap(object(), ctl)

    class MyCtl:  # an unknown controller: the Python loop runs it
        pass

    with pytest.raises(fast_loop.Unsupported):
        fast_loop.unwrap(plant, MyCtl())
    with pytest.raises(ParameterError):
        Experiment(engine="gpu")
    assert Experiment().engine == "fast" and Experiment().settings()["engine"] == "fast"


@pytest.mark.skipif(not _jit.JIT_ENABLED, reason="JIT disabled: nothing to compare")
def test_compiled_loop_equals_its_source():
    """``run_closed_loop`` compiled and interpreted (``py_func``; inner kernels compiled)."""
    exp = Experiment(scenario=REALISTIC, duration=0.1, controller="coordination")
    calls = []
    real = fast_loop.run_closed_loop

    class Spy:
        def __call__(self, *args):
            calls.append(args)
            return real(*args)

    fast_loop.run_closed_loop = Spy()
    try:
        run(exp)
    finally:
        fast_loop.run_closed_loop = real
    (args,) = calls
    a, b = real(*args), real.py_func(*args)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_allclose(np.asarray(x, float), np.asarray(y, float), rtol=1e-12, atol=0)
