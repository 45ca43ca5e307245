"""Nonlinear computed torque and sliding mode on platform machines (issue 28: each law
written for any task dimension with a compiled kernel).

What is checked: the compiled step equals the interpreted one bit for bit and tracks on
the ideal 4-RRR plant with the laws' default gains; one step's torques against the
law's closed form built from the mechanism's own Python API (``task_dynamics``,
``task_gravity``, ``jacobian``, ``distribute``) on the vertical 4-RPR, so gravity is in
it; the power shape with ``alpha = 1`` is computed torque exactly; the angle error is
wrapped; the gains' rotation scaling; and the verdicts see the boundary layer's chatter
(a layer -> 0 is rated chattering, the default one is not, the other gains equal).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rapm.control.adaptive import Adaptive
from rapm.control.computed_torque import ComputedTorque
from rapm.control.nonlinear_ct import NonlinearComputedTorque
from rapm.control.platform_laws import platform_entry
from rapm.control.sliding_mode import SlidingMode
from rapm.errors import ParameterError
from rapm.mechanism import load_mechanism
from rapm.simulation.loop import simulate
from rapm.simulation.rigid import RigidPlant
from rapm.simulation.verdicts import verdicts
from rapm.trajectories import Circle

TS = 0.002

LAWS = [
    (NonlinearComputedTorque, {"shape": "tanh"}),
    (NonlinearComputedTorque, {"shape": "power"}),
    (SlidingMode, {"variant": "boundary_layer"}),
    (SlidingMode, {"variant": "super_twisting"}),
]


def _m(name="4rrr"):
    return load_mechanism(name, task="any")


def _circle(m, center=None, **kw):
    opts = dict(radius=0.02, speed=0.1, duration=0.4, ramp=0.15, phi_amplitude=0.15)
    opts.update(kw)
    return Circle(center=tuple(m.home) if center is None else center, **opts)


def _errors(r):
    e = r.qe - r.qe_d
    return np.max(np.hypot(e[:, 0], e[:, 1])), np.max(np.abs(np.angle(np.exp(1j * e[:, 2]))))


def test_both_laws_are_registered_for_platforms():
    for cls in (NonlinearComputedTorque, SlidingMode):
        entry = platform_entry(cls)
        assert entry is not None, cls.name
        assert entry[0].__name__.endswith("_platform_step")


@pytest.mark.parametrize(("cls", "kw"), LAWS)
def test_laws_track_on_a_platform_compiled_equal_to_interpreted(cls, kw):
    m = _m()
    traj = _circle(m)
    a, b = (
        simulate(RigidPlant(m), cls(m, traj, TS, **kw), traj, m, compiled=c) for c in (True, False)
    )
    assert a.stable and b.stable, (a.failure, b.failure)
    assert a.qe.shape == (len(a.t), 3) and a.tau.shape == (len(a.t), 4)
    np.testing.assert_array_equal(a.qe, b.qe)
    np.testing.assert_array_equal(a.tau, b.tau)
    for key in a.signals:
        np.testing.assert_array_equal(a.signals[key], b.signals[key])
    pos, ang = _errors(a)
    assert pos < 1e-3 and ang < 2e-2  # 1 mm, 20 mrad on the default gains (as the built-ins)
    np.testing.assert_allclose(a.qe_hat, a.qe, atol=1e-9)
    names = ("phi_e", "phi_de") if cls is NonlinearComputedTorque else ("s", "u_switch")
    for key in names:
        assert a.signals[key].shape == (len(a.t), 3)
        assert np.all(np.isfinite(a.signals[key]))
    units = cls(m, traj, TS, **kw).signal_units()
    assert all(units[k] for k in names)


def _two_steps(ctl, m, traj):
    """Reset on the reference's start, then two steps off it (a pose and a rate error):
    the controller's torques of the second step, its estimate, reference row, signals
    and the first step's signals."""
    qe0 = np.asarray(ctl.ref.at(0)[0], dtype=float)
    qa0 = m.inverse_kinematics(qe0 + np.array([1.0e-3, -2.0e-3, 0.02]))
    qa1 = m.inverse_kinematics(qe0 + np.array([1.4e-3, -2.3e-3, 0.025]))
    ctl.reset(qa0)
    ctl.step(0, 0.0, qa0)
    first = {k: v.copy() for k, v in ctl.signals().items()}
    tau = ctl.step(1, TS, qa1)
    sig = ctl.signals()
    return tau, sig["qe_hat"].copy(), sig["dqe_hat"].copy(), ctl.ref.at(1), sig, first


def _wrapped(d):
    d = np.array(d, dtype=float)
    d[2] = math.atan2(math.sin(d[2]), math.cos(d[2]))
    return d


@pytest.mark.parametrize("variant", ["boundary_layer", "super_twisting"])
def test_sliding_mode_step_is_its_closed_form_with_gravity(variant):
    """``tau = (S^T)^+ (Me qe_r'' + Ce qe_r' + g + K s + u_sw)`` on the vertical 4-RPR,
    from the mechanism's Python API; ``K`` one number -> ``diag(K, K, K L^2)``, the
    switching on ``sigma = [s_x, s_y, L s_phi]`` and applied as ``[u_x, u_y, L u_phi]``."""
    m = _m("4rpr")
    L = m.characteristic_length()
    traj = _circle(m)
    kw = dict(Lambda=[50.0, 40.0, 30.0], K=150.0, Ks=4.0, phi=0.01, k1=7.0, k2=90.0)
    ctl = SlidingMode(m, traj, TS, variant=variant, friction_velocity="none", **kw)
    tau, qe, dqe, ref, sig, first = _two_steps(ctl, m, traj)
    qd, dqd, ddqd = (np.asarray(x) for x in ref[:3])
    Lam = np.diag([50.0, 40.0, 30.0])
    K = np.diag([150.0, 150.0, 150.0 * L * L])
    e, de = _wrapped(qd - qe), dqd - dqe
    s = de + Lam @ e
    vr, ar = dqd + Lam @ e, ddqd + Lam @ de
    arm = np.array([1.0, 1.0, L])
    sigma = arm * s
    if variant == "boundary_layer":
        u = 4.0 * np.clip(sigma / 0.01, -1.0, 1.0)
    else:  # v: two rectangle steps of v' = k2 sgn(s) from 0 (step 0's s, then this one's)
        v = TS * 90.0 * (np.sign(first["s"]) + np.sign(s))
        u = 7.0 * np.sqrt(np.abs(sigma)) * np.sign(sigma) + v
    usw = arm * u
    Me, Ce = m.task_dynamics(qe, dqe)
    g = m.task_gravity(qe)
    assert abs(g[1]) > 1.0  # the vertical machine: gravity is in the law
    te = Me @ ar + Ce @ vr + g + K @ s + usw
    expected = m.distribute(m.jacobian(qe), te)
    np.testing.assert_allclose(sig["s"], s, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(sig["u_switch"], usw, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9 * np.max(np.abs(expected)))


def test_nonlinear_ct_step_is_its_closed_form_with_gravity():
    """``tau = (S^T)^+ (Me (qe_d'' + Kv phi_v(e') + Kp phi_p(e)) + Ce qe' + g)``, the
    tanh shaping on ``[e_x, e_y, L e_phi]`` (one width in metres), on the vertical 4-RPR."""
    m = _m("4rpr")
    L = m.characteristic_length()
    traj = _circle(m)
    w, wr = 2.0e-3, 0.1
    ctl = NonlinearComputedTorque(
        m, traj, TS, shape="tanh", width=w, rate_width=wr, friction_velocity="none",
        Kp=[9000.0, 8000.0, 7000.0], Kv=190.0,
    )  # fmt: skip
    tau, qe, dqe, ref, sig, _ = _two_steps(ctl, m, traj)
    qd, dqd, ddqd = (np.asarray(x) for x in ref[:3])
    arm = np.array([1.0, 1.0, L])

    def phi(x, width):
        y = arm * x
        r = np.linalg.norm(y)
        return width * np.tanh(r / width) * y / r / arm

    pe, pde = phi(_wrapped(qd - qe), w), phi(dqd - dqe, wr)
    v = ddqd + 190.0 * pde + np.diag([9000.0, 8000.0, 7000.0]) @ pe
    Me, Ce = m.task_dynamics(qe, dqe)
    te = Me @ v + Ce @ dqe + m.task_gravity(qe)
    expected = m.distribute(m.jacobian(qe), te)
    np.testing.assert_allclose(sig["phi_e"], pe, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(sig["phi_de"], pde, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9 * np.max(np.abs(expected)))
    # the error is larger than the width: the shaping did bound it (not the linear PD)
    assert np.linalg.norm(arm * pe) < 0.99 * np.linalg.norm(arm * _wrapped(qd - qe))


def test_power_shape_with_alpha_one_is_computed_torque():
    m = _m()
    traj = _circle(m)
    taus = []
    for ctl in (
        NonlinearComputedTorque(m, traj, TS, shape="power", alpha=1.0),
        ComputedTorque(m, traj, TS),
    ):
        taus.append(_two_steps(ctl, m, traj)[0])
    np.testing.assert_allclose(taus[0], taus[1], rtol=1e-12, atol=1e-12 * np.max(np.abs(taus[1])))


@pytest.mark.parametrize(("cls", "kw"), LAWS)
def test_orientation_error_is_wrapped(cls, kw):
    """A reference 2 pi away in phi is the same pose: the same torques (the pose off the
    reference, so that no ``sgn(s)`` of the super-twisting sits at a rounding error)."""
    m = _m()
    qa = m.inverse_kinematics(m.home + np.array([1.0e-3, -1.0e-3, 0.02]))
    base = _circle(m, phi_amplitude=0.0)
    shifted = _circle(m, center=(*m.home[:2], m.home[2] + 2 * math.pi), phi_amplitude=0.0)
    taus = []
    for traj in (base, shifted):
        c = cls(m, traj, TS, **kw)
        c.reset(qa)
        taus.append(c.step(0, 0.0, qa))
    np.testing.assert_allclose(taus[1], taus[0], rtol=1e-9, atol=1e-9)


def test_platform_gains_of_both_laws():
    m = _m()
    L = m.characteristic_length()
    traj = _circle(m, duration=0.1)
    g = SlidingMode(m, traj, TS, Lambda=50.0, K=100.0)._kparams
    np.testing.assert_allclose(g.L, np.diag([50.0, 50.0, 50.0]))  # a rate [1/s]
    np.testing.assert_allclose(g.K, np.diag([100.0, 100.0, 100.0 * L * L]))  # force units
    assert g.length == L
    g = SlidingMode(m, traj, TS, Lambda=[1.0, 2.0, 3.0], K=[4.0, 5.0, 6.0])._kparams
    np.testing.assert_allclose(g.L, np.diag([1.0, 2.0, 3.0]))
    np.testing.assert_allclose(g.K, np.diag([4.0, 5.0, 6.0]))
    g = NonlinearComputedTorque(m, traj, TS, omega=100.0, zeta=0.5)._kparams
    np.testing.assert_allclose(g.Kp, np.diag([1e4, 1e4, 1e4]))  # rates: rotation as given
    np.testing.assert_allclose(g.Kv, np.diag([100.0, 100.0, 100.0]))
    for cls, field in (
        (SlidingMode, "Lambda"),
        (SlidingMode, "K"),
        (NonlinearComputedTorque, "Kp"),
    ):
        with pytest.raises(ParameterError) as ei:
            cls(m, traj, TS, **{field: [1.0, 2.0]})
        assert ei.value.field == field


def test_verdicts_see_the_boundary_layers_chatter():
    """Default gains but the layer: ``phi -> 0`` (1e-6 m/s) is a sign function switching
    at the sample rate, rated chattering; the default layer (0.02 m/s) is not."""
    m = _m()
    traj = _circle(m)
    out = {}
    for phi in (1.0e-6, 0.02):
        r = simulate(RigidPlant(m), SlidingMode(m, traj, TS, phi=phi), traj, m)
        assert r.stable, r.failure
        out[phi] = verdicts(r)
    assert out[1.0e-6]["chattering"] is True
    assert out[0.02]["chattering"] is False
    assert out[1.0e-6]["chatter_reversals_per_s"] > 10 * max(
        out[0.02]["chatter_reversals_per_s"], 1.0
    )


# ----------------------------------------------------------- adaptive (friction only)
def _scaled_friction(m, scale):
    """The platform ``m`` with every chain's Coulomb, static and viscous friction x
    ``scale`` (the Stribeck velocity kept)."""
    p = m.params
    chains = tuple(
        c.replace(
            coulomb_friction=scale * c.coulomb_friction,
            static_friction=scale * c.static_friction,
            viscous_friction=scale * c.viscous_friction,
        )
        for c in p.chains
    )
    return m.with_params(p.replace(chains=chains))


def test_adaptive_on_a_platform_tracks_compiled_equal_to_interpreted():
    m = _m()
    traj = _circle(m)
    a, b = (
        simulate(RigidPlant(m), Adaptive(m, traj, TS), traj, m, compiled=c) for c in (True, False)
    )
    assert a.stable and b.stable, (a.failure, b.failure)
    np.testing.assert_array_equal(a.tau, b.tau)
    for key in a.signals:
        np.testing.assert_array_equal(a.signals[key], b.signals[key])
    pos, ang = _errors(a)
    assert pos < 1e-3 and ang < 2e-2
    assert a.signals["s"].shape == (len(a.t), 3)
    for key in ("J1_hat", "J2_hat", "h_hat", "me_hat"):  # not estimated on a platform
        assert np.all(np.isnan(a.signals[key]))
    for key in ("Fc_hat", "Fv_hat"):
        assert a.signals[key].shape == (len(a.t), 4) and np.all(np.isfinite(a.signals[key]))


def test_adaptive_platform_step_is_its_closed_form():
    """One step on the vertical 4-RPR: ``tau = (S^T)^+ (Me qe_r'' + Ce qe_r' + g + K s +
    S^T f_hat)`` with the model's friction, and the estimates' Euler step ``Fc_i += dt
    gamma_c sgn(qa'_i) S_i s``, ``Fv_i += dt gamma_v qa'_i S_i s`` (inside the box)."""
    m = _m("4rpr")
    L = m.characteristic_length()
    traj = _circle(m)
    gc, gv = 3.0, 2.0
    ctl = Adaptive(m, traj, TS, Lambda=40.0, K=120.0, gamma_coulomb=gc, gamma_viscous=gv)
    n = m.n
    fc0 = ctl.state.theta[3 * n + 1 : 4 * n + 1].copy()
    fv0 = ctl.state.theta[4 * n + 1 :].copy()
    tau, qe, dqe, ref, sig, first = _two_steps(ctl, m, traj)
    # the estimates before step 1 are those after step 0: step 0's rates are zero
    # (backward difference from the reset), so sgn = 0 and no Coulomb step was taken
    np.testing.assert_array_equal(first["Fc_hat"], fc0)
    np.testing.assert_array_equal(first["Fv_hat"], fv0)
    qd, dqd, ddqd = (np.asarray(x) for x in ref[:3])
    e, de = _wrapped(qd - qe), dqd - dqe
    s = de + 40.0 * e
    vr, ar = dqd + 40.0 * e, ddqd + 40.0 * de
    K = np.diag([120.0, 120.0, 120.0 * L * L])
    S = m.jacobian(qe)
    dqa = sig["dqa_hat"]
    f = fc0 * np.sign(dqa) + fv0 * dqa
    Me, Ce = m.task_dynamics(qe, dqe)
    te = Me @ ar + Ce @ vr + m.task_gravity(qe) + K @ s + S.T @ f
    expected = m.distribute(S, te)
    np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9 * np.max(np.abs(expected)))
    np.testing.assert_allclose(sig["s"], s, rtol=1e-12, atol=1e-12)
    Ss = S @ s
    np.testing.assert_allclose(sig["Fc_hat"], np.clip(fc0 + TS * gc * np.sign(dqa) * Ss, 0, 5))
    np.testing.assert_allclose(sig["Fv_hat"], np.clip(fv0 + TS * gv * dqa * Ss, 0, 5))
    assert np.any(sig["Fc_hat"] != fc0)  # a step was taken


def test_adaptive_friction_estimates_reduce_the_error_on_a_platform():
    """The plant's friction 1.5 x the model's (nothing else different), the ideal
    4-RRR: with adaptation the RMS position error over the last half is smaller than
    with the ``no_adaptation`` variant (the estimates fixed at the model's), and the
    Coulomb estimates move up, towards the plant's."""
    m = _m()
    plant_m = _scaled_friction(m, 1.5)
    traj = _circle(m, duration=1.2)
    out = {}
    for name, kw in (("adapt", {}), ("fixed", Adaptive.variants["no_adaptation"])):
        r = simulate(RigidPlant(plant_m), Adaptive(m, traj, TS, **kw), traj, m)
        assert r.stable, r.failure
        e = r.qe - r.qe_d
        half = r.t >= r.t[-1] / 2
        out[name] = (np.sqrt(np.mean(np.sum(e[half, :2] ** 2, axis=1))), r)
    assert out["adapt"][0] < out["fixed"][0]
    fc = out["adapt"][1].signals["Fc_hat"]
    fixed_fc = out["fixed"][1].signals["Fc_hat"]
    np.testing.assert_array_equal(fixed_fc[-1], fixed_fc[0])
    assert np.mean(fc[-1]) > np.mean(fc[0])
