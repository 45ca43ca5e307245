"""What one run's set-up shares with the next: the desired path on the sample grid (with
the nominal joint references), passed trajectory checks, and validated parameter
records -- each a pure function of immutable inputs, so sharing them changes no
number, and a failure is never remembered."""

import numpy as np
import pytest

import rapm.control.reference as reference
import rapm.trajectories as trajectories
from rapm.control.coordination import CoordinationParams
from rapm.errors import ParameterError, TrajectoryError
from rapm.experiments.run import Experiment, run
from rapm.mechanism import load_mechanism
from rapm.simulation.scenario import REALISTIC
from rapm.trajectories import check_trajectory, paper_circle


def _exp(**kw):
    return Experiment(
        controller="coordination",
        controller_options={"map": "pinv"},
        scenario=REALISTIC,
        seed=4,
        duration=0.3,
        **kw,
    )


def test_shared_grid_changes_no_number():
    exp = _exp()
    a = run(exp)
    reference._GRIDS.clear()
    b = run(exp)  # computed afresh
    for f in ("qa", "tau", "qe", "qe_d", "dqe_d", "qa_d"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f


def test_a_longer_grid_starts_with_the_shorter_one():
    m = load_mechanism("shang2009")
    reference._GRIDS.clear()
    short = reference._compute_grid(m, paper_circle(), 0.002, 50)
    long = reference.grid_reference(m, paper_circle(), 0.002, 800)
    for x, y in zip(short[:6], long[:6], strict=True):
        assert np.array_equal(x, y[:50])
    assert reference.grid_reference(m, paper_circle(), 0.002, 50) is long


def test_grids_of_other_models_trajectories_or_sample_times_are_their_own():
    m = load_mechanism("shang2009")
    g = reference.grid_reference(m, paper_circle(), 0.002, 100)
    assert reference.grid_reference(m, paper_circle(), 0.001, 100) is not g
    assert reference.grid_reference(m, paper_circle(radius=0.03), 0.002, 100) is not g
    L = m.params.chains[0].active_length
    other = m.with_params(m.params.replace_chains(active_length=L * 1.001))
    g2 = reference.grid_reference(other, paper_circle(), 0.002, 100)
    assert g2 is not g and not np.array_equal(g2.qa, g.qa)


def test_a_result_does_not_alias_the_shared_grid():
    r = run(_exp())
    r.qe_d[:] = 0.0
    r.qa_d[:] = 0.0
    again = run(_exp())
    assert np.all(again.qe_d[:, 0] != 0.0) and np.all(np.isfinite(again.qa_d))


def test_trajectory_checks_remember_passes_only():
    m = load_mechanism("shang2009")
    far = paper_circle(radius=0.5)
    for _ in range(2):  # refused every time, never remembered
        with pytest.raises(TrajectoryError):
            check_trajectory(m, far, 0.002)
    trajectories._PASSED.clear()
    check_trajectory(m, paper_circle(), 0.002)
    check_trajectory(m, paper_circle(), 0.002)
    assert len(trajectories._PASSED) == 1
    # another machine's pass is its own: the model's parameters are in the key
    L = m.params.chains[0].active_length
    other = m.with_params(m.params.replace_chains(active_length=L * 1.001))
    check_trajectory(other, paper_circle(), 0.002)
    assert len(trajectories._PASSED) == 2


def test_parameter_records_are_shared_and_refusals_repeat():
    a = CoordinationParams.make(R=[30.0, 30.0], map="pinv")
    assert CoordinationParams.make(R=[30.0, 30.0], map="pinv") is a
    assert a == CoordinationParams(R=[30.0, 30.0], map="pinv")
    assert CoordinationParams.make(R=(30.0, 30.0), map="pinv") == a
    for _ in range(2):
        with pytest.raises(ParameterError, match="map"):
            CoordinationParams.make(map="inverse")
    # the types are part of the key: an integer flag is refused, not matched to a bool
    assert CoordinationParams.make(R=[30, 30], map="pinv") == a
