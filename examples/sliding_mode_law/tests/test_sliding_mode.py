"""The sliding-mode example law: registered by its entry point, tracks the paper's
circle, and its sliding variable obeys the closed-loop reaching law on the ideal plant."""

import numpy as np
import pytest

from rapm.control import make_controller, resolve
from rapm.errors import ParameterError
from rapm.experiments.run import Experiment, load_experiment, run
from rapm.simulation.scenario import IDEAL
from rapm_sliding_mode import SlidingMode

EXPERIMENT = __import__("pathlib").Path(__file__).parents[1] / "experiment.toml"


def test_registered_by_entry_point_and_by_import_path():
    assert resolve("sliding_mode") is SlidingMode
    assert resolve("rapm_sliding_mode.law:SlidingMode") is SlidingMode


def test_runs_through_the_python_path_and_s_decays_on_the_ideal_plant():
    exp = Experiment(controller="sliding_mode", scenario=IDEAL, duration=0.6)
    r = run(exp)
    assert r.stable, r.failure
    s = np.linalg.norm(r.signals["s"], axis=1)
    # the printed velocity step makes |s| jump at t = 0; K s + Ks sat(s/phi) then drives
    # it down: the late |s| is a small fraction of the start-up peak
    assert np.max(s[-100:]) < 0.05 * np.max(s[:50])
    e = np.linalg.norm(r.e_task, axis=1)
    assert np.sqrt(np.mean(e[150:] ** 2)) < 1e-4  # < 0.1 mm after the transient


def test_experiment_file_names_it_and_bad_parameters_are_refused():
    exp = load_experiment(EXPERIMENT)
    assert exp.controller == "sliding_mode" and exp.controller_options["Ks"] == 5.0
    from rapm import load_mechanism
    from rapm.trajectories import paper_circle

    m = load_mechanism("shang2009")
    with pytest.raises(ParameterError, match="did you mean 'Lambda'"):
        make_controller("sliding_mode", m, paper_circle(), 0.002, Lamda=3.0)
    with pytest.raises(ParameterError, match="phi"):
        make_controller("sliding_mode", m, paper_circle(), 0.002, phi=0.0)


def test_its_joint_error_signal_is_wrapped_where_qa2_crosses_pi():
    """On the paper's circle qa_2 crosses +-pi: the law's e_a signal is the wrapped
    difference (rapm.kinematics.chain.wrap_angle), small everywhere, never a 2 pi jump."""
    from rapm.mechanism.kernels.point import wrap_angle

    r = run(Experiment(controller="sliding_mode", scenario=IDEAL))
    assert r.stable, r.failure
    assert r.qa[:, 1].min() < -3.1 and r.qa[:, 1].max() > 3.1  # it does cross
    e = r.signals["e_a"]
    d = r.qa_d - r.qa
    np.testing.assert_allclose(e, np.arctan2(np.sin(d), np.cos(d)), atol=1e-12)
    assert np.max(np.abs(e)) < 0.01
    # across the cut, the plain difference is 2 pi off; the wrapped one is not
    assert abs(wrap_angle((np.pi - 1e-3) - (-np.pi + 1e-3)) - (-2e-3)) < 1e-12
