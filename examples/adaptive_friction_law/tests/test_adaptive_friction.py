"""The compiled adaptive example law: registered, compiled end to end (equal to the
interpreted loop), and its adaptation helps: starting from half the friction, adapting
tracks better than not adapting, on the ideal plant."""

from dataclasses import replace

import numpy as np

from rapm.control import resolve
from rapm.experiments.run import Experiment, run
from rapm.simulation.scenario import IDEAL, REALISTIC
from rapm_adaptive_friction import AdaptiveFriction


def _rms_late(r):
    e = np.linalg.norm(r.e_task, axis=1)
    return float(np.sqrt(np.mean(e[len(e) // 2 :] ** 2)))


def test_registered_and_compiled():
    assert resolve("adaptive_friction") is AdaptiveFriction
    from rapm import load_mechanism
    from rapm.trajectories import paper_circle

    ctl = AdaptiveFriction(load_mechanism("shang2009"), paper_circle(), 0.002)
    assert ctl.compiled_step() is not None


def test_compiled_equals_interpreted_loop():
    exp = Experiment(
        controller="adaptive_friction",
        controller_options={"theta0_scale": 0.5},
        scenario=REALISTIC,
        duration=0.3,
    )
    a, b = run(exp), run(replace(exp, engine="python"))
    np.testing.assert_array_equal(a.tau, b.tau)
    np.testing.assert_array_equal(a.signals["Fc_hat"], b.signals["Fc_hat"])
    # the joint error signal: the wrapped qa_d - qa_hat (wrap_angle in the kernel)
    np.testing.assert_array_equal(a.signals["e_a"], b.signals["e_a"])
    assert np.max(np.abs(a.signals["e_a"])) < 0.05


def test_adaptation_beats_no_adaptation_from_a_wrong_start():
    base = Experiment(
        controller="adaptive_friction",
        controller_options={"theta0_scale": 0.5},
        scenario=IDEAL,
    )
    adapt = run(base)
    frozen = run(
        replace(
            base,
            controller_options={"theta0_scale": 0.5, "gamma_coulomb": 0.0, "gamma_viscous": 0.0},
        )
    )
    assert adapt.stable and frozen.stable
    assert _rms_late(adapt) < 0.5 * _rms_late(frozen)
    # the Coulomb estimates moved up from half the true value (0.175 of 0.35 N m)
    assert np.all(adapt.signals["Fc_hat"][-1] > 0.25)
    np.testing.assert_array_equal(frozen.signals["Fc_hat"][-1], np.full(3, 0.175))
