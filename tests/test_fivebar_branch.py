"""A non-redundant machine (n = m = 2) keeps its assembly mode: the forward kinematics
from two encoders has two exact solutions (mirror images across the elbows' line), and
the cold start, the observer and the model check must take the machine's branch (the
one of ``home``), not the first intersection found."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from rapm.check import check_mechanism
from rapm.control.observer import EncoderObserver
from rapm.kinematics import parallel as par
from rapm.mechanism import Mechanism, load_mechanism

ROOT = Path(__file__).resolve().parents[1]
FIVEBAR = str(ROOT / "examples" / "fivebar_shang2009.toml")


def _mirror(m, p):
    """The other assembly of ``p``: the second circle intersection of the elbows of
    ``IK(p)``, which the same encoder angles also explain."""
    qa = m.inverse_kinematics(p)
    cand = par._circle_candidates(par.elbow_points(m.P, qa), m.P, 0, 1)
    k = int(np.argmax(np.linalg.norm(cand - p, axis=1)))
    return cand[k]


def _both_branches():
    """The five-bar of examples/ as written, and the same machine assembled in its
    other mode (home moved to the mirror image of home)."""
    m = load_mechanism(FIVEBAR)
    other = _mirror(m, m.home)
    assert np.allclose(m.inverse_kinematics(other), m.inverse_kinematics(m.home), atol=1e-12)
    flipped = Mechanism(replace(m.params, home=tuple(float(v) for v in other)))
    assert par.assembly_side(m.P, m.home) == -par.assembly_side(m.P, flipped.home)
    return m, flipped


def _points_near_home(m, count=20, seed=3):
    rng = np.random.default_rng(seed)
    side = par.assembly_side(m.P, m.home)
    pts = []
    while len(pts) < count:
        p = m.home + rng.uniform(-0.03, 0.03, 2)
        if par.assembly_side(m.P, p) == side and m.in_workspace(p, 0.3, 10.0):
            pts.append(p)
    return pts


@pytest.mark.parametrize("branch", [0, 1])
def test_fk_without_a_guess_keeps_homes_assembly_mode(branch):
    m = _both_branches()[branch]
    for p in _points_near_home(m):
        qa = m.inverse_kinematics(p)
        assert np.max(np.abs(m.forward_kinematics(qa) - p)) < 1e-12
        # the mirror explains the same encoders exactly: the branch is a choice
        assert np.max(np.abs(m.inverse_kinematics(_mirror(m, p)) - qa)) < 1e-9


def test_the_cold_start_takes_the_branch_of_its_reference():
    m = load_mechanism(FIVEBAR)
    for p in _points_near_home(m, 5):
        qa = m.inverse_kinematics(p)
        q = _mirror(m, p)
        for ref, want in ((m.home, p), (_mirror(m, m.home), q)):
            x, _, _, st = par.forward_kinematics(m.P, qa, np.asarray(ref), False, 1e-14, 50)
            assert st == 0 and np.max(np.abs(x - want)) < 1e-12


@pytest.mark.parametrize("branch", [0, 1])
def test_observer_starts_on_the_machines_branch(branch):
    m = _both_branches()[branch]
    p = _points_near_home(m, 1)[0]
    obs = EncoderObserver(m, 0.002)
    obs.reset(m.inverse_kinematics(p))
    assert np.max(np.abs(obs.data.qe_prev - p)) < 1e-12


@pytest.mark.parametrize("name", [FIVEBAR, str(ROOT / "examples" / "fivebar_harmonic.toml")])
def test_the_five_bars_pass_the_model_check(name):
    rep = check_mechanism(load_mechanism(name))
    assert rep.errors["ik_fk_roundtrip"] < 1e-10


def test_the_redundant_machine_is_unchanged():
    """With three chains the encoders decide the branch; the cold start is the old one."""
    m = load_mechanism("shang2009")
    for p in _points_near_home(m, 5):
        qa = m.inverse_kinematics(p)
        assert np.max(np.abs(m.forward_kinematics(qa) - p)) < 1e-12
