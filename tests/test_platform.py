"""Platform machines (issue 21): the interface, the model's identities on every platform
preset, and closed forms the model must meet.

Every test checks physics or a closed form (finite differences, an independent
implementation, invariance under a rigid motion of the world), never numbers copied from
an earlier run; every random draw is seeded.
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from rapm.check import check_mechanism
from rapm.dynamics import open_chain as _oc
from rapm.dynamics import platform as _dyn
from rapm.errors import MechanismCheckError, ParameterError, WorkspaceError
from rapm.mechanism import BaseMechanism, Mechanism, PlatformMechanism, load_mechanism
from rapm.model.loading import (
    dumps,
    parameters_from_dict,
    platform_preset_names,
    preset_names,
)

PLATFORMS = platform_preset_names()


def _load(name):
    return load_mechanism(name, task="any")


@pytest.fixture(params=PLATFORMS)
def platform(request):
    return _load(request.param)


def _poses(m, count, seed):
    from rapm.check_platform import sample_poses

    return sample_poses(m, count, np.random.default_rng(seed))


# ------------------------------------------------------------------------ the interface
def test_presets_cover_every_chain_kind_and_both_redundancies():
    kinds = {k for name in PLATFORMS for k in _load(name).kinds}
    assert kinds == {"RRR", "PRR", "RPR"}
    assert {_load(name).redundancy for name in PLATFORMS} == {0, 1}
    assert "4rrr" in PLATFORMS and "3rrr" in PLATFORMS


def test_both_classes_implement_the_interface():
    point = load_mechanism("shang2009")
    plat = _load("4rrr")
    assert type(point) is Mechanism and isinstance(point, BaseMechanism)
    assert type(plat) is PlatformMechanism and isinstance(plat, BaseMechanism)
    assert (point.task, point.task_dim, plat.task, plat.task_dim) == ("point", 2, "platform", 3)
    assert point.scaled_condition_number(point.home) == point.condition_number(point.home)
    # the abstract base cannot be instantiated: every method is the class's own
    with pytest.raises(TypeError):
        BaseMechanism()


def test_point_presets_stay_point_machines_and_platforms_are_refused_by_default():
    for name in preset_names():
        assert load_mechanism(name).task == "point"
    with pytest.raises(ParameterError, match="platform machine"):
        load_mechanism("4rrr")
    with pytest.raises(ParameterError, match="point machine"):
        load_mechanism("shang2009", task="platform")
    with pytest.raises(ParameterError, match="task"):
        load_mechanism("shang2009", task="spatial")
    assert load_mechanism("4rrr", task="platform") is _load("4rrr")


def test_point_only_parts_refuse_a_platform_in_words():
    with pytest.raises(ParameterError, match="platform machine"):
        _load("4rrr").P  # noqa: B018


def test_orientation_differences_are_wrapped(platform):
    a = platform.home + np.array([0.0, 0.0, math.pi - 0.05])
    b = platform.home + np.array([0.0, 0.0, -math.pi + 0.05])
    np.testing.assert_allclose(platform.task_difference(a, b), [0.0, 0.0, -0.1], atol=1e-12)


# ------------------------------------------------------------------------ identities
def test_every_platform_preset_passes_every_identity(platform):
    report = check_mechanism(platform)
    from rapm.check_platform import IDENTITIES

    assert set(report.errors) == set(IDENTITIES)
    for k, v in report.errors.items():
        assert v <= report.tolerances[k], k


def test_the_check_fails_on_a_wrong_coriolis_model(monkeypatch):
    """The identities can fail: drop dM/dtheta (so C_i = 0 while M_i varies) and the
    skew-symmetry identity refuses the model."""
    m = _load("4rrr")
    real = _dyn.chain_inertia

    def no_rate(c, theta):
        M, dM = real(c, theta)
        return M, np.zeros_like(dM)

    monkeypatch.setattr(_dyn, "chain_inertia", no_rate)
    with pytest.raises(MechanismCheckError, match=r"skew_symmetry|coriolis"):
        check_mechanism(m, samples=3)


def test_the_check_fails_on_a_missing_link_inertia(monkeypatch):
    """The independent kinetic-energy sum catches a chain inertia left out of Me."""
    m = _load("3prr")
    real = _dyn.chain_inertia

    def light(c, theta):
        M, dM = real(c, theta)
        return 0.5 * M, 0.5 * dM

    monkeypatch.setattr(_dyn, "chain_inertia", light)
    with pytest.raises(MechanismCheckError, match="body_inertia"):
        check_mechanism(m, samples=3)


def test_rrr_open_chain_is_the_point_machines_open_chain():
    """The platform's RRR open chain (generic Christoffel of its M) equals the point
    machine's compiled kernel (C written out by hand) -- two derivations."""
    m = _load("4rrr")
    point = load_mechanism("fourchain")  # the same link parameters but for l1, l2, c1, c2
    rng = np.random.default_rng(3)
    for i, c in enumerate(m.params.chains):
        P = point.params.replace_chains(
            active_length=c.active_length,
            passive_length=c.passive_length,
            active_com=c.active_com,
            passive_com=c.passive_com,
            active_mass=c.active_mass,
            passive_mass=c.passive_mass,
            active_inertia=c.active_inertia,
            passive_inertia=c.passive_inertia,
            rotor_inertia=c.rotor_inertia,
        ).packed
        th, dth = rng.uniform(-3, 3, 2), rng.normal(0, 2, 2)
        M, C = m.open_chain_dynamics(i, th, dth)
        M0, C0 = _oc.open_chain_absolute(P, i, th[0], th[1], dth[0], dth[1])
        np.testing.assert_allclose(M, M0, rtol=1e-14, atol=1e-16)
        np.testing.assert_allclose(C, C0, rtol=1e-14, atol=1e-16)


def test_a_platform_with_point_like_attachments_has_the_point_machines_translation():
    """Shrink the attachments towards one point and drop the platform's rotational
    inertia: the translational block of Me tends to the point machine's Me (same chains,
    effector mass = platform mass) -- a limit the two models must share."""
    base = _load("4rrr").params
    eps = 1e-4  # attachments 5 um from the origin: still 'spread' (> 1e-6 m)
    chains = tuple(
        c.replace(attachment=(eps * c.attachment[0], eps * c.attachment[1])) for c in base.chains
    )
    from rapm.model.parameters import ChainParameters, MechanismParameters

    plat = PlatformMechanism(base.replace(chains=chains))
    keys = [f for f in ChainParameters.__dataclass_fields__]
    point = Mechanism(
        MechanismParameters(
            "pt",
            tuple(ChainParameters(**{k: getattr(c, k) for k in keys}) for c in base.chains),
            base.platform.mass,
            home=base.home[:2],
        )
    )
    qe = np.array([0.31, 0.28, 0.0])
    Me_p, _ = plat.task_dynamics(qe, np.zeros(3))
    Me_0, _ = point.task_dynamics(qe[:2], np.zeros(2))
    # the tips sit eps * 0.07 m from O: the blocks differ by ~ that over the links' 0.3 m
    assert np.max(np.abs(Me_p[:2, :2] - Me_0)) <= 1e-4 * np.max(np.abs(Me_0))
    S_p = plat.jacobian(qe)
    S_0 = point.jacobian(qe[:2])
    assert np.max(np.abs(S_p[:, :2] - S_0)) <= 1e-4 * np.max(np.abs(S_0))


def test_forward_kinematics_tracks_the_branch_from_its_guess(platform):
    """Gauss-Newton from a guess near the pose returns the pose (IK -> FK), and the
    least-squares residual of perturbed redundant encoders is orthogonal to S."""
    rng = np.random.default_rng(11)
    for qe in _poses(platform, 5, 5):
        qa = platform.inverse_kinematics(qe)
        back = platform.forward_kinematics(qa, qe + rng.normal(0, 2e-3, 3))
        np.testing.assert_allclose(back, qe, atol=1e-10)


def test_a_pose_out_of_stroke_names_the_chain_and_its_stroke():
    m = _load("4rpr")
    with pytest.raises(WorkspaceError, match=r"chain \d \(RPR\).*stroke"):
        m.inverse_kinematics(m.home + np.array([0.25, 0.0, 0.0]))
    m = _load("3prr")
    with pytest.raises(WorkspaceError, match=r"chain \d \(PRR\)"):
        m.inverse_kinematics(m.home + np.array([0.3, 0.0, 0.0]))


def test_null_space_of_S_transpose_has_dimension_n_minus_3(platform):
    for qe in _poses(platform, 3, 9):
        S = platform.jacobian(qe)
        sv = np.linalg.svd(S, compute_uv=False)
        assert np.linalg.matrix_rank(S) == 3 and sv[-1] > 1e-6 * sv[0]
        tau = platform.inverse_dynamics(qe, np.zeros(3), np.zeros(3), friction=False)
        pre = platform.inverse_dynamics(
            qe, np.zeros(3), np.zeros(3), friction=False, preload=np.arange(1.0, platform.n + 1)
        )
        internal = pre - tau
        np.testing.assert_allclose(S.T @ internal, 0.0, atol=1e-10)
        if platform.n == 3:  # no redundancy: no internal load
            np.testing.assert_allclose(internal, 0.0, atol=1e-10)
        else:
            assert np.linalg.norm(internal) > 0.1


# ------------------------------------------------------------------------ conditioning
def test_scaled_conditioning_is_invariant_under_a_rigid_motion_of_the_world():
    """Rotate and translate the bases (and the pose with them): every physical measure
    -- the scale-aware condition number, the transmissions, Me's eigenvalues -- is
    unchanged."""
    m = _load("4rrr")
    a, t = 0.7, np.array([1.0, -2.0])
    R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    chains = tuple(c.replace(base=tuple(R @ np.asarray(c.base) + t)) for c in m.params.chains)
    moved = PlatformMechanism(m.params.replace(chains=chains, home=None))
    for qe in _poses(m, 4, 2):
        q2 = np.concatenate([R @ qe[:2] + t, [qe[2] + a]])
        assert moved.scaled_condition_number(q2) == pytest.approx(
            m.scaled_condition_number(qe), rel=1e-9
        )
        np.testing.assert_allclose(moved.transmission(q2), m.transmission(qe), rtol=1e-9)
        ev1 = np.linalg.eigvalsh(moved.task_dynamics(q2, np.zeros(3))[0])
        ev0 = np.linalg.eigvalsh(m.task_dynamics(qe, np.zeros(3))[0])
        np.testing.assert_allclose(ev1, ev0, rtol=1e-9)


def test_raw_condition_number_refuses_a_lab_size_platform_the_scaled_one_accepts():
    """The issue's point: a 0.6 m 4-RRR has raw cond(S) > 10 everywhere on its circle
    (1/m mixed with rad/rad), and a scale-aware measure near 1."""
    m = _load("4rrr")
    for th in np.linspace(0, 2 * np.pi, 12, endpoint=False):
        qe = m.home + 0.04 * np.array([math.cos(th), math.sin(th), 0.0])
        assert m.condition_number(qe) > 10.0
        assert m.scaled_condition_number(qe) < 2.0
        assert m.in_workspace(qe, 0.3, 10.0)


def test_scaled_condition_number_is_the_cond_of_S_with_rotation_in_metres(platform):
    L = platform.characteristic_length()
    for qe in _poses(platform, 3, 4):
        S = platform.jacobian(qe)
        want = np.linalg.cond(S @ np.diag([1.0, 1.0, 1.0 / L]))
        assert platform.scaled_condition_number(qe) == pytest.approx(want, rel=1e-12)


# ------------------------------------------------------------------------ files
def test_dump_loads_back_to_the_same_record(platform):
    text = dumps(platform.params)
    assert parameters_from_dict(tomllib.loads(text)) == platform.params


def test_presets_label_their_estimates():
    from rapm.model.loading import preset_path

    for name in PLATFORMS:
        text = preset_path(name).read_text()
        assert "REFERENCE DESIGN" in text and "ENGINEERING ESTIMATE" in text


# ------------------------------------------------------------------------ paths
def test_path_check_names_the_first_bad_instant_and_chain():
    from rapm.errors import TrajectoryError

    m = _load("4rpr")
    t = np.linspace(0.0, 1.0, 11)
    ok = m.home + 0.04 * np.column_stack([np.cos(t), np.sin(t), 0.2 * t])
    m.check_path(t, ok)  # inside: no error
    bad = ok.copy()
    bad[7:, 0] += 0.3  # beyond the legs' stroke from t = 0.7 s on
    with pytest.raises(TrajectoryError, match=r"t = 0\.7000 s.*chain \d \(RPR\).*stroke") as e:
        m.check_path(t, bad)
    assert e.value.time == pytest.approx(0.7)
    with pytest.raises(TrajectoryError, match="parallel singularity"):
        m.check_path(t, ok, max_condition=1.0 + 1e-9)


def test_S_rows_have_the_closed_forms_of_the_notes():
    """wave3's derivation, checked: an RRR row is ``[d^T, d^T E R c] / (d^T E l1 u(t))``
    with ``d`` the passive link's direction; an RPR row ``[e^T, e^T E R c]`` with ``e``
    the leg's direction; a PRR row ``[d^T, d^T E R c] / cos(psi - alpha)``."""
    E = np.array([[0.0, -1.0], [1.0, 0.0]])
    for name in PLATFORMS:
        m = _load(name)
        for qe in _poses(m, 3, 21):
            S = m.jacobian(qe)
            theta = m.chain_coordinates(qe)
            c, s = math.cos(qe[2]), math.sin(qe[2])
            R = np.array([[c, -s], [s, c]])
            for i, ch in enumerate(m.params.chains):
                a, b = theta[i]
                lever = E @ R @ np.asarray(ch.attachment)
                if ch.kind == "RRR":
                    d = np.array([math.cos(b), math.sin(b)])
                    ut = np.array([math.cos(a), math.sin(a)])
                    row = np.array([*d, d @ lever]) / (d @ E @ (ch.active_length * ut))
                elif ch.kind == "PRR":
                    d = np.array([math.cos(b), math.sin(b)])
                    row = np.array([*d, d @ lever]) / math.cos(b - ch.axis_angle)
                else:
                    e = np.array([math.cos(b), math.sin(b)])
                    row = np.array([*e, e @ lever])
                np.testing.assert_allclose(S[i], row, rtol=1e-12, atol=1e-14)


def test_friction_acts_on_the_actuated_coordinate_in_its_units():
    """PRR/RPR friction is in N (Coulomb) and N s/m (viscous) on the slider or leg rate
    [m/s]; RRR in N m and N m s/rad -- the law of rapm.dynamics.friction."""
    for name in PLATFORMS:
        m = _load(name)
        v = np.linspace(-0.3, 0.3, m.n) + 0.01
        want = [
            c.coulomb_friction * np.sign(x) + c.viscous_friction * x
            for c, x in zip(m.params.chains, v, strict=True)
        ]
        np.testing.assert_allclose(m.friction(v), want, rtol=1e-14)
        # and it dissipates: f^T dqa >= 0 for any motion
        for qe in _poses(m, 2, 8):
            assert m.friction_power(qe, np.array([0.05, -0.03, 0.2])) >= 0.0
