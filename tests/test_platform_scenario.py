"""Scenarios on a platform machine: the mismatch drawn on the platform's parameters
(masses, inertias, attachments, friction) -- seeded, within the scenario's bounds, each
effect on its own stream -- and a realistic closed-loop run."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from rapm.experiments.run import load_experiment, run
from rapm.mechanism import load_mechanism
from rapm.simulation.scenario import IDEAL, REALISTIC, only

EXAMPLE = "examples/4rrr_apd_circle.toml"


def _chains(m):
    return m.params.chains


def test_ideal_is_the_nominal_machine_and_a_draw_is_seeded():
    m = load_mechanism("4rrr", task="any")
    assert IDEAL.true_mechanism(m, 3) is m
    a, b, c = (REALISTIC.true_mechanism(m, s) for s in (3, 3, 4))
    assert a.params == b.params and a.params != c.params
    assert a.task == "platform" and a.n == m.n


def test_each_part_changes_only_its_own_parameters():
    for name in ("4rrr", "3prr", "4rpr"):
        m = load_mechanism(name, task="any")
        par = only("parameters").true_mechanism(m, 1).params
        cal = only("calibration").true_mechanism(m, 1).params
        for c0, cp, cc in zip(_chains(m), par.chains, cal.chains, strict=True):
            assert cp.base == c0.base and cp.attachment == c0.attachment
            assert cc.coulomb_friction == c0.coulomb_friction
            moved = np.hypot(*np.subtract(cc.attachment, c0.attachment))
            assert 0 < moved < 10 * REALISTIC.base_error * np.sqrt(2)
        r = par.platform.mass / m.params.platform.mass
        assert r != 1.0 and 0.5 <= r <= 1.5
        assert cal.platform == m.params.platform
        # the calibration draw leaves the parameter draw unchanged (separate streams)
        both = replace(only("parameters"), base_error=REALISTIC.base_error)
        assert both.true_mechanism(m, 1).params.platform == par.platform


def test_a_realistic_platform_run_is_stable_and_tracks():
    exp = replace(load_experiment(EXAMPLE), scenario=REALISTIC)
    r = run(exp)
    assert r.stable, r.failure
    e = r.qe - r.qe_d
    assert np.max(np.hypot(e[:, 0], e[:, 1])) < 2e-3  # 2 mm on the realistic plant
    assert np.max(np.abs(e[:, 2])) < 3e-2  # 30 mrad
