"""The plain MuJoCo loop's per-sample step choice (``rapm bench``'s step-selection
row): at its two extremes it is the fixed-step loop, bit for bit, and in between it
takes the fine steps exactly where a joint rate is below the threshold."""

import math
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("mujoco")

from rapm.studies import bench
from rapm.studies import mujoco_baseline as plain
from rapm.studies.accuracy import reference


@pytest.fixture(scope="module")
def ref():
    return reference(replace(bench.paper_experiment(), duration=0.06), substeps=20)


def test_step_choice_at_its_extremes_is_the_fixed_step_loop(ref):
    Ts = ref.experiment.sample_time
    fine = 8
    plant = plain.make_plant(ref.mechanism, Ts / fine, "RK4")
    one = plain.one_sample_errors(ref, Ts, "RK4", plant)
    many = plain.one_sample_errors(ref, Ts / fine, "RK4", plant)
    steps = []
    never = plain.one_sample_errors(ref, Ts / fine, "RK4", plant, near_zero=0.0, steps_out=steps)
    assert np.array_equal(never, one) and set(steps) == {1}
    steps = []
    always = plain.one_sample_errors(
        ref, Ts / fine, "RK4", plant, near_zero=math.inf, steps_out=steps
    )
    assert np.array_equal(always, many) and set(steps) == {fine}
    # in between: fine steps exactly on the samples whose slowest joint is below it
    va = np.abs(np.diff(ref.qa, axis=0)).min(axis=1) / Ts  # a rough rate, to pick a threshold
    nz = float(np.median(va))
    steps = []
    mid = plain.one_sample_errors(ref, Ts / fine, "RK4", plant, near_zero=nz, steps_out=steps)
    steps = np.array(steps)
    assert 0 < np.count_nonzero(steps == fine) < len(steps)
    assert np.array_equal(mid[steps == 1], one[steps == 1])
    assert np.array_equal(mid[steps == fine], many[steps == fine])


def test_closed_loop_reports_its_mean_steps(ref):
    exp = ref.experiment
    Ts = exp.sample_time
    plant = plain.make_plant(ref.mechanism, Ts / 8, "RK4")
    fixed = plain.closed_loop(exp, Ts, "RK4", plant)
    never = plain.closed_loop(exp, Ts / 8, "RK4", plant, near_zero=0.0)
    assert never["nstep"] == 1 and np.array_equal(never["qa"], fixed["qa"])
    always = plain.closed_loop(exp, Ts / 8, "RK4", plant, near_zero=math.inf)
    assert always["nstep"] == 8
    assert np.array_equal(always["qa"], plain.closed_loop(exp, Ts / 8, "RK4", plant)["qa"])


def test_ratio_range_is_the_least_and_largest_defined_ratio():
    out = {"ratio_same_integrator": 20.0, "ratio_matched_accuracy": 30.0}
    assert bench.ratio_range({**out, "ratio_step_selection": None}) == [20.0, 30.0]
    assert bench.ratio_range({**out, "ratio_step_selection": 17.0}) == [17.0, 30.0]
    assert bench.ratio_range({}) is None
