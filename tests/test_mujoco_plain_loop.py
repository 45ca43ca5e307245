"""The plain MuJoCo loop of the benchmark applies rapm's friction law: one sample of
MuJoCo's RK4 matches one sample of rapm's RK4 at the same step from the same state."""

from dataclasses import replace

import numpy as np
import pytest

from rapm import _jit
from rapm.studies import mujoco_baseline as plain_loop
from rapm.studies.accuracy import one_sample_errors, reference
from rapm.studies.bench import paper_experiment

pytest.importorskip("mujoco")
pytestmark = pytest.mark.skipif(not _jit.JIT_ENABLED, reason="the callback is compiled")


@pytest.fixture(scope="module")
def ref():
    return reference(paper_experiment(duration=0.3))


def test_mujoco_rk4_step_is_rapms(ref):
    h = ref.experiment.sample_time / 5
    mj = plain_loop.one_sample_errors(ref, h, "RK4")
    rp = one_sample_errors(ref, "rk4", 5)
    # same integrator, same step, same law: the errors against the reference agree
    # to far below their size (what is left is MuJoCo's soft loop closure)
    assert np.max(mj) > 1e-7
    assert np.max(np.abs(mj - rp)) < 0.05 * np.max(rp)


def test_without_the_callback_the_friction_is_missing(ref, monkeypatch):
    import contextlib

    monkeypatch.setattr(plain_loop, "friction_callback", lambda plant: contextlib.nullcontext())
    h = ref.experiment.sample_time / 5
    assert np.max(plain_loop.one_sample_errors(ref, h, "RK4")) > 1e-5


def test_implicit_friction_is_the_linearised_law(ref):
    """implicitfast with the slope in dof_damping is the semi-implicit friction step:
    first order, as rapm's semi_implicit integrator at the same step."""
    h = ref.experiment.sample_time / 10
    mj = plain_loop.one_sample_errors(ref, h, "implicitfast")
    rp = one_sample_errors(ref, "semi_implicit", 10)
    assert np.max(mj) == pytest.approx(np.max(rp), rel=0.1)


def test_closed_loop_runs(ref):
    exp = replace(ref.experiment, duration=0.1)
    r = plain_loop.closed_loop(exp, exp.sample_time / 5, "RK4")
    assert r["stable"] and r["qa"].shape == (51, 3) and r["nstep"] == 5
    assert np.max(np.abs(r["qa"] - ref.qa[:51])) < 5e-4
