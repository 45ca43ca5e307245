"""Identification on platform machines: the regressor against the model's inverse
dynamics, the derived base-parameter null space, recovery of a plant that differs
from the nominal one, and ``rapm identify --log`` on a 4-RRR log."""

import json

import numpy as np
import pytest

from rapm.identify import platform as ip
from rapm.identify import platform_regressor as pr
from rapm.identify.logs import validate_log, write_log
from rapm.identify.results import apply_friction
from rapm.mechanism import load_mechanism

PRESETS = ("4rrr", "3rrr", "3prr", "4rpr")


def _mech(name, gravity=(0.0, 0.0), com=(0.012, -0.007)):
    """The preset with a COM off the platform origin (so that every first-moment column
    carries weight) and, optionally, gravity in the plane (every gravity constant too)."""
    m = load_mechanism(name, task="any")
    p = m.params
    return m.with_params(p.replace(gravity=gravity, platform=p.platform.replace(com=com)))


def _states(m, N, seed):
    rng = np.random.default_rng(seed)
    qe = []
    while len(qe) < N:
        x = m.home + rng.uniform(-1, 1, 3) * np.array([0.02, 0.02, 0.15])
        if m.in_workspace(x, 0.2, 50.0):
            qe.append(x)
    return np.array(qe), rng.normal(size=(N, 3)), 3.0 * rng.normal(size=(N, 3))


def _truth(m, seed=3):
    """A plant whose platform, chain inertia and friction differ from ``m``'s."""
    p = m.params
    rng = np.random.default_rng(seed)
    chains = []
    for c in p.chains:
        fc = c.coulomb_friction * rng.uniform(0.6, 1.4)
        ch = {
            "coulomb_friction": fc,
            "static_friction": fc,
            "viscous_friction": c.viscous_friction * rng.uniform(0.6, 1.4),
        }
        if c.kind == "RRR":
            ch["rotor_inertia"] = c.rotor_inertia * rng.uniform(0.8, 1.2)
            ch["passive_inertia"] = c.passive_inertia * 1.3
        elif c.kind == "PRR":
            ch["slider_mass"] = c.slider_mass * 1.2
        else:
            ch["rod_mass"] = c.rod_mass * 1.2
            ch["cylinder_inertia"] = c.cylinder_inertia * 1.3
        chains.append(c.replace(**ch))
    pl = p.platform.replace(
        mass=p.platform.mass * 1.25, inertia=p.platform.inertia * 1.4, com=(0.01, -0.005)
    )
    return m.with_params(p.replace(chains=tuple(chains), platform=pl))


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("gravity", [(0.0, 0.0), (0.0, -9.81)])
def test_regressor_equals_inverse_dynamics(name, gravity):
    """``Yi pi + Yf theta_f = S^T tau`` with ``tau`` the model's inverse dynamics (which
    the regressor does not call), at seeded random states: every constant is nonzero, so
    a wrong column fails."""
    m = _mech(name, gravity)
    pi = pr.inertial_vector(m.params)
    assert np.all(pi != 0.0)
    fr = ip.platform_friction_vector(m.params)
    qe, dqe, ddqe = _states(m, 12, seed=7)
    Yi, Yf, S, dqa, bad = pr.regressor_rows(m.params, qe, dqe, ddqe)
    assert bad == -1
    for k in range(len(qe)):
        tau = m.inverse_dynamics(qe[k], dqe[k], ddqe[k])
        lhs = S[k].T @ tau
        np.testing.assert_allclose(
            Yi[k] @ pi + Yf[k] @ fr, lhs, rtol=0, atol=1e-12 * np.abs(lhs).max()
        )
        np.testing.assert_allclose(S[k], m.jacobian(qe[k]), rtol=0, atol=1e-12)
        np.testing.assert_allclose(dqa[k], S[k] @ dqe[k])


@pytest.mark.parametrize("name", PRESETS)
def test_regressor_columns_by_parameter_difference(name):
    """Each platform column is the change of ``S^T tau`` when that constant alone changes
    (the model's inverse dynamics of two parameter records): mass, COM, inertia."""
    m = _mech(name)
    qe, dqe, ddqe = _states(m, 3, seed=11)
    Yi, _, S, _, _ = pr.regressor_rows(m.params, qe, dqe, ddqe)
    p = m.params.platform
    dm = 0.1
    # +dm of mass at the COM: dpi = dm (1, c, |c|^2) (the inertia about the COM unchanged)
    heavier = m.with_params(m.params.replace(platform=p.replace(mass=p.mass + dm)))
    c = np.array(p.com)
    dpi = dm * np.array([1.0, c[0], c[1], c @ c])
    for k in range(3):
        d_tau = heavier.inverse_dynamics(qe[k], dqe[k], ddqe[k], friction=False) - (
            m.inverse_dynamics(qe[k], dqe[k], ddqe[k], friction=False)
        )
        np.testing.assert_allclose(S[k].T @ d_tau, Yi[k][:, :4] @ dpi, atol=1e-12)


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("gravity", [(0.0, 0.0), (0.0, -9.81)])
def test_base_parameters_drop_one_tip_mass_direction_per_chain(name, gravity):
    """The derived null space (docs/identification.md, section 8): a point mass at C_i
    on chain i's distal body equals one on the platform at c_i, one direction per chain;
    with gravity, n_RRR - 3 more (gravity moments of the RRR chains' passive links that
    add up to no mass and no first moment on the platform). The numerical reduction
    finds exactly these."""
    m = _mech(name, gravity)
    base = ip.find_platform_base_parameters(m)
    names = pr.inertial_names(m.params)
    g = any(gravity)
    rrr = [i for i, c in enumerate(m.params.chains) if c.kind == "RRR"]
    extra = max(0, len(rrr) - 3) if g else 0
    assert len(base.dependent) == m.n + extra
    assert base.count == len(names) - m.n - extra
    assert [names[j] for j in range(4)] == ["mp", "mpcx", "mpcy", "Ip"]
    assert {0, 1, 2, 3} <= set(base.independent)  # the platform's constants are kept
    qe, dqe, ddqe = _states(m, 40, seed=5)
    Yi, *_ = pr.regressor_rows(m.params, qe, dqe, ddqe)
    Y = Yi.reshape(-1, len(names))
    if extra:
        C = np.array([[1.0, *m.params.chains[i].attachment] for i in rrr]).T  # (3, n_RRR)
        w = np.linalg.svd(C)[2][3:]  # weights with no mass and no first moment
        for wk in w:
            v = np.zeros(len(names))
            for a, i in enumerate(rrr):
                c = m.params.chains[i]
                v[names.index(f"k1_{i + 1}")] = wk[a] * c.active_length
                v[names.index(f"k2_{i + 1}")] = wk[a] * c.passive_length
            assert np.max(np.abs(Y @ v)) < 1e-12 * np.abs(Y).max()
            np.testing.assert_allclose(base.values(v), 0.0, atol=1e-9)
    for i, c in enumerate(m.params.chains):
        v = np.zeros(len(names))
        cx, cy = c.attachment
        v[:4] = [1.0, cx, cy, cx * cx + cy * cy]
        j = names.index(pr.chain_constant_names(c, g)[0] + f"_{i + 1}")
        if c.kind == "RRR":
            l1, l2 = c.active_length, c.passive_length
            v[j : j + 3] = -np.array([l1 * l1, l2 * l2, l1 * l2])
            if g:
                v[j + 3 : j + 5] = -np.array([l1, l2])
        elif c.kind == "PRR":
            ll = c.passive_length
            v[j : j + 3] = -np.array([1.0, ll, ll * ll])
        else:
            v[j] = -1.0
        assert np.max(np.abs(Y @ v)) < 1e-12 * np.abs(Y).max()
        # and it changes the full vector while keeping every base value
        np.testing.assert_allclose(base.values(v), 0.0, atol=1e-9)


@pytest.mark.parametrize("name", ["4rrr", "3prr", "4rpr"])
def test_exact_motion_recovers_a_different_plant(name):
    """From the exact motion and noise-free efforts of a plant that differs from the
    nominal one, the base parameters and the friction come out as the plant's (not the
    nominal ones) to rounding, and the realised record is physical."""
    nom = load_mechanism(name, task="any")
    true = _truth(nom)
    traj = ip.pose_excitation(nom)
    t, _, tau, (qe, dqe, ddqe) = ip.pose_synthetic_log(true, traj, dt=0.01, seed=0)
    res = ip.estimate_platform(nom, qe, dqe, ddqe, tau, t=t, inertial=True)
    bt = res.base.values(ip.nominal_platform_inertial(true))
    bn = res.base.values(res.inertial_nominal)
    assert np.max(np.abs(bt - bn) / np.abs(bt)) > 0.1  # the plant is not the nominal model
    np.testing.assert_allclose(res.inertial, bt, rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose(
        res.values[res.base.count :], ip.platform_friction_vector(true.params), rtol=1e-7
    )
    out = apply_friction(nom.params, res)
    assert out.platform.mass > 0 and out.platform.inertia >= 0
    # the realised record reproduces the plant's efforts on the motion
    idm = nom.with_params(out)
    for k in (200, 500, 900):
        a = idm.jacobian(qe[k]).T @ idm.inverse_dynamics(qe[k], dqe[k], ddqe[k])
        b = true.jacobian(qe[k]).T @ true.inverse_dynamics(qe[k], dqe[k], ddqe[k])
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-9)


def _log_4rrr(tmp_path, noise):
    nom = load_mechanism("4rrr", task="any")
    true = _truth(nom)
    traj = ip.pose_excitation(nom)
    t, qa, tau, _ = ip.pose_synthetic_log(
        true, traj, dt=0.004, torque_noise=noise, internal_torque=0.5 if noise else 0.0, seed=1
    )
    path = tmp_path / "4rrr_log.csv"
    write_log(path, t, qa, tau)
    return nom, true, path, (t, qa, tau)


def test_log_identification_recovers_the_plant():
    """From encoder readings (least-squares forward kinematics, zero-phase filters) and
    exact efforts of a plant off the nominal one: every base parameter within 1 % and
    the friction within 1 % of the plant's (measured: 0.4 % and 0.1 % at most; the bias
    is the filters'), and the realised platform is physical."""
    nom = load_mechanism("4rrr", task="any")
    true = _truth(nom)
    t, qa, tau, _ = ip.pose_synthetic_log(true, ip.pose_excitation(nom), dt=0.004, seed=1)
    res = ip.identify_platform_log(nom, validate_log(t, qa, tau, "log"), inertial=True)
    fr = ip.platform_friction_vector(true.params)
    nf = 2 * nom.n
    assert np.max(np.abs(res.values[-nf:] - fr) / fr) < 0.01
    bt = res.base.values(ip.nominal_platform_inertial(true))
    bn = res.base.values(res.inertial_nominal)
    assert np.max(np.abs(res.inertial - bt) / np.abs(bt)) < 0.01
    assert np.max(np.abs(bn - bt) / np.abs(bt)) > 0.1
    assert 0.8 < res.plausibility["ratio"] < 1.25 and res.plausibility["lag_samples"] == 0
    out = apply_friction(nom.params, res)
    assert out.platform.mass > 0 and out.platform.inertia >= 0


def test_cli_identifies_a_noisy_4rrr_log(tmp_path):
    """``rapm identify --log --inertial`` on a 4-RRR log with effort noise and an internal
    preload: every estimate within 4 of its standard errors of the plant's value, and a
    loadable platform file with the friction written."""
    from rapm.cli.main import main

    nom, true, path, _ = _log_4rrr(tmp_path, noise=0.02)
    out = tmp_path / "out"
    argv = ["identify", "--log", str(path), "--mechanism", "4rrr", "--inertial", "--out", str(out)]
    assert main(argv) == 0
    doc = json.loads((out / "identified.json").read_text())
    assert doc["task"] == "platform"
    assert doc["units"]["coulomb"] == ["N m"] * 4
    base = ip.find_platform_base_parameters(nom)
    bt = base.values(ip.nominal_platform_inertial(true))
    ib = doc["inertial_base"]
    assert ib["names"] == list(base.base_names)
    z = (np.array(ib["values"]) - bt) / np.array(ib["stderr"])
    assert np.max(np.abs(z)) < 4.0, z
    fr = ip.platform_friction_vector(true.params)
    est = np.r_[doc["coulomb"], doc["viscous"]]
    se = np.r_[doc["coulomb_stderr"], doc["viscous_stderr"]]
    assert np.max(np.abs(est - fr) / se) < 4.0
    assert np.max(np.abs(est - fr) / fr) < 0.05
    m = load_mechanism(out / "identified.toml", task="any")
    assert m.task == "platform" and m.params.platform.mass > 0
    np.testing.assert_allclose([c.coulomb_friction for c in m.params.chains], doc["coulomb"])
    assert (out / "torques.png").stat().st_size > 10_000


def test_cli_refuses_a_log_of_another_machine(tmp_path, capsys):
    """A 3-joint (point machine) log given with the 4-RRR: one line, exit 2, nothing
    written."""
    from rapm.cli.main import main

    t = np.arange(300) * 0.002
    qa = np.tile([1.0, 2.8, -1.1], (300, 1))
    path = tmp_path / "three.csv"
    write_log(path, t, qa, np.zeros_like(qa))
    out = tmp_path / "out"
    assert main(["identify", "--log", str(path), "--mechanism", "4rrr", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rapm identify: error:"), err
    assert "qa4" in err[0] or "4" in err[0]
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        (["--plant", "mujoco"], "--plant"),
        (["--plant", "rigid", "--excitation", "rich"], "--excitation"),
    ],
)
def test_cli_plant_refuses_what_platforms_lack(tmp_path, capsys, extra, field):
    from rapm.cli.main import main

    out = tmp_path / "o"
    assert main(["identify", *extra, "--mechanism", "4rrr", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"rapm identify: error: {field} = "), err
    assert not out.exists() or not any(out.iterdir())


def test_cli_plant_identifies_a_simulated_4rrr(tmp_path):
    """``rapm identify --plant rigid --mechanism 4rrr``: the pose excitation under APD
    (nominal model) on a plant whose parameters and friction the scenario drew off the
    nominal ones (Stribeck included); the friction within 5 % of the plant's (measured
    at most 2.6 %), the platform's base mass combination within 2 % (measured 0.5 %)."""
    from rapm.cli.main import main

    out = tmp_path / "out"
    argv = ["identify", "--plant", "rigid", "--mechanism", "4rrr", "--scenario"]
    argv += ["parameters,friction", "--inertial", "--no-compare", "--out", str(out)]
    assert main(argv) == 0
    rep = json.loads((out / "report.json").read_text())
    c = rep["estimates_vs_truth"]
    assert c["max_abs_error_percent"] < 5.0
    ib = c["inertial_base"]
    assert ib["names"][0].startswith("mp + ")
    assert abs(ib["error_percent"][0]) < 2.0
    assert rep["excitation"]["kind"] == "pose_sum_of_sines"
    m = load_mechanism(out / "identified.toml", task="any")
    np.testing.assert_allclose([ch.coulomb_friction for ch in m.params.chains], c["coulomb"])


@pytest.mark.parametrize(
    ("name", "index", "value", "what"),
    [
        ("4rrr", 0, -0.1, "platform: identified mass"),
        ("4rrr", 3, 1e-6, "platform: identified inertia"),
        ("3prr", 4, 0.01, "chain 1: identified"),
        ("4rpr", 4, -0.2, "chain 1: identified rod mass"),
    ],
)
def test_non_physical_estimates_are_refused_naming_the_body(name, index, value, what):
    """``apply_platform_inertial`` turns constants back into records only when they are
    physical: a mass <= 0, an inertia about the COM < 0 (here I_O below mp |c|^2), a
    slider lighter than its link is refused with the body named."""
    from rapm.identify.inertial import IdentificationError

    m = _mech(name)
    pi = pr.inertial_vector(m.params)
    np.testing.assert_allclose(
        pr.inertial_vector(ip.apply_platform_inertial(m.params, pi)), pi, rtol=1e-12
    )
    pi[index] = value
    with pytest.raises(IdentificationError, match=what):
        ip.apply_platform_inertial(m.params, pi)


@pytest.mark.parametrize("name", ["3prr", "4rpr"])
def test_log_identification_on_prismatic_chains(name):
    """The same from a log of a prismatic machine (readings in m, friction in N and
    N s/m, the 0.005 m/s dead-band): every base parameter within 3 % (measured 2.0 %
    and 1.8 % at most; the filters' bias), the friction within 1 % (measured 0.06 %)."""
    nom = load_mechanism(name, task="any")
    true = _truth(nom)
    t, qa, tau, _ = ip.pose_synthetic_log(true, ip.pose_excitation(nom), dt=0.004, seed=1)
    res = ip.identify_platform_log(nom, validate_log(t, qa, tau, "log"), inertial=True)
    fr = ip.platform_friction_vector(true.params)
    assert np.max(np.abs(res.values[-2 * nom.n :] - fr) / fr) < 0.01
    bt = res.base.values(ip.nominal_platform_inertial(true))
    assert np.max(np.abs(res.inertial - bt) / np.abs(bt)) < 0.03
