"""The field's baselines built in (issue 28): adaptive, nonlinear computed torque,
sliding mode, iterative learning. Each passes the built-ins' law tests (compiled =
interpreted bit for bit, signals with units, bad options refused by name); the adaptive
regressor is the model term for term; its friction estimates move to the true plant's;
the verdicts see a thin boundary layer chatter and a thick one not; ILC's update is its
closed form and its learning curve on the realistic paper circle is measured."""

from dataclasses import replace

import numpy as np
import pytest

from rapm import load_mechanism
from rapm.control import BUILTINS, make_controller, resolve
from rapm.control.adaptive import model_theta, regressor_into
from rapm.control.ilc import ILCParams, ilc_update
from rapm.control.law import Law
from rapm.control.task_space import distribute_into
from rapm.dynamics.friction import friction
from rapm.dynamics.task import task_model
from rapm.errors import ParameterError
from rapm.experiments.run import Experiment, run
from rapm.identify.regressor import regressor_rows
from rapm.model.layout import FC, FV
from rapm.simulation.result import SERIES
from rapm.simulation.scenario import IDEAL, REALISTIC, Scenario
from rapm.simulation.verdicts import verdicts
from rapm.trajectories import paper_circle

NEW = ("adaptive", "nonlinear_ct", "smc", "ilc")

CASES = {
    "adaptive": ("adaptive", {}),
    "adaptive_desired_friction_half": (
        "adaptive",
        {"friction_velocity": "desired", "friction0_scale": 0.5},
    ),
    "nonlinear_ct_tanh": ("nonlinear_ct", {}),
    "nonlinear_ct_power": ("nonlinear_ct", {"shape": "power", "alpha": 0.6}),
    "smc_boundary_layer": ("smc", {}),
    "smc_super_twisting": ("smc", {"variant": "super_twisting"}),
    "ilc_apd": ("ilc", {}),
}


@pytest.fixture(scope="module")
def shang():
    return load_mechanism("shang2009")


def _same(a, b):
    assert a.stable == b.stable and a.failure == b.failure
    for key in SERIES:
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert set(a.signals) == set(b.signals)
    for key in a.signals:
        np.testing.assert_array_equal(a.signals[key], b.signals[key], err_msg=key)


def test_registered_as_builtins_on_the_law_interface(shang):
    for kind in NEW:
        assert kind in BUILTINS
        cls = resolve(kind)
        assert issubclass(cls, Law)
        for attr in ("label", "color", "linestyle", "search_space"):
            assert getattr(cls, attr), (kind, attr)
        fields = cls.Params.fields()
        for p, (lo, hi) in cls.search_space.items():
            assert p in fields and lo < hi, (kind, p)
        for table in (getattr(cls, "references", {}), getattr(cls, "variants", {})):
            for opts in table.values():
                make_controller(kind, shang, paper_circle(), 0.002, **opts)
        ctl = make_controller(kind, shang, paper_circle(), 0.002)
        assert ctl.compiled_step() is not None, kind


@pytest.mark.parametrize("scenario", [IDEAL, REALISTIC], ids=["ideal", "realistic"])
@pytest.mark.parametrize("name", list(CASES))
def test_compiled_equals_interpreted(scenario, name):
    kind, opts = CASES[name]
    exp = Experiment(
        controller=kind, controller_options=dict(opts), scenario=scenario, seed=7, duration=0.5
    )
    a, b = run(exp), run(replace(exp, engine="python"))
    assert a.stable, a.failure
    _same(a, b)


@pytest.mark.parametrize("kind", NEW)
def test_signals_have_units_and_their_sizes(shang, kind):
    r = run(Experiment(controller=kind, scenario=IDEAL, duration=0.1))
    cls = type(make_controller(kind, shang, paper_circle(), 0.002))
    spec = make_controller(kind, shang, paper_circle(), 0.002).signals_spec
    assert spec, cls
    for s in spec:
        assert s.unit and r.signal_units[s.name] == s.unit
        size = shang.n if s.size == "n" else 2 if s.size == "m" else s.size
        assert r.signals[s.name].shape == (len(r.t), size)
        assert np.all(np.isfinite(r.signals[s.name]))


@pytest.mark.parametrize(
    ("kind", "option", "value"),
    [
        ("adaptive", "K", -1.0),
        ("adaptive", "inertia_min", 1.5),
        ("adaptive", "inertia_max", 0.5),
        ("adaptive", "gamma_coulomb", float("nan")),
        ("adaptive", "friction_velocity", "none"),
        ("nonlinear_ct", "alpha", 1.5),
        ("nonlinear_ct", "alpha", 0.0),
        ("nonlinear_ct", "width", 0.0),
        ("nonlinear_ct", "shape", "cubic"),
        ("smc", "phi", 0.0),
        ("smc", "variant", "twisting"),
        ("smc", "Ks", -1.0),
        ("ilc", "law", "ilc"),
        ("ilc", "update", "q"),
        ("ilc", "q_cutoff_hz", 0.0),
        ("ilc", "law_options", 3.0),
    ],
)
def test_bad_options_are_refused_by_name(shang, kind, option, value):
    with pytest.raises(ParameterError) as ei:
        make_controller(kind, shang, paper_circle(), 0.002, **{option: value})
    assert ei.value.field == option


def test_ilc_refuses_an_unknown_wrapped_law_and_its_bad_options(shang):
    with pytest.raises(ParameterError) as ei:
        make_controller("ilc", shang, paper_circle(), 0.002, law="apdd")
    assert ei.value.field == "controller.kind" and "did you mean 'apd'" in str(ei.value)
    with pytest.raises(ParameterError) as ei:
        make_controller("ilc", shang, paper_circle(), 0.002, law_options={"Kq": 1.0})
    assert ei.value.field == "controller.Kq"


# ------------------------------------------------------------ the task-space helper
def test_distribution_for_any_task_dimension_is_the_pseudo_inverse():
    rng = np.random.default_rng(0)
    for n, m in ((3, 2), (4, 3), (6, 3), (2, 2)):
        S = rng.standard_normal((n, m))
        tau_e = rng.standard_normal(m)
        tau = np.empty(n)
        distribute_into(S, tau_e, np.zeros((m, m)), np.zeros(m), tau)
        np.testing.assert_allclose(tau, np.linalg.pinv(S.T) @ tau_e, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(S.T @ tau, tau_e, rtol=1e-10, atol=1e-12)


# ------------------------------------------------------------------- adaptive
def test_adaptive_regressor_is_the_model_term_for_term(shang):
    """``Y theta = Me a + Ce v + S^T f_a(dqa)`` at random states, with theta the model's,
    and its inertial columns with ``v = dqe`` are identification's regressor."""
    rng = np.random.default_rng(1)
    P, me = shang.P, shang.me
    theta = model_theta(shang)
    n = shang.n
    for _ in range(20):
        qe = np.array([0.29, 0.25]) + rng.uniform(-0.05, 0.05, 2)
        dqe, vr, ar = rng.normal(0, 0.3, 2), rng.normal(0, 0.3, 2), rng.normal(0, 5.0, 2)
        dqa = rng.normal(0, 1.0, n)
        Y, S = np.zeros((2, 5 * n + 1)), np.zeros((n, 2))
        assert regressor_into(P, qe, dqe, vr, ar, dqa, Y, S) == -1
        Me, Ce, S_model, *_ = task_model(P, me, qe, dqe)
        expect = Me @ ar + Ce @ vr + S_model.T @ friction(P, dqa, 0.0)
        np.testing.assert_allclose(Y @ theta, expect, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(S, S_model, rtol=1e-13)
        # with v = dqe the inertial part is identify.regressor's Yi
        Y2 = np.zeros_like(Y)
        regressor_into(P, qe, dqe, dqe, ar, dqa, Y2, S)
        _, _, Yi, _, _, bad = regressor_rows(P, me, qe[None], dqe[None], ar[None], np.zeros((1, n)))
        assert bad == -1
        np.testing.assert_allclose(Y2[:, : 3 * n + 1], Yi[0], rtol=1e-9, atol=1e-10)


def test_adaptive_friction_estimates_move_to_the_true_plants():
    """On a plant whose friction differs from the model's (30 % draws, nothing else
    differs), 12 s round the circle: the Coulomb estimates end at less than half the
    model's distance from the true values, and the estimated friction characteristic
    over the joint rates of the last revolution is closer to the true one than the
    model's is, for every joint. Estimates stay in the projection box."""
    sc = Scenario(name="friction_mismatch", friction_error=0.3)
    shang = load_mechanism("shang2009")
    true = sc.true_mechanism(shang, 3)
    r = run(
        Experiment(
            controller="adaptive", scenario=sc, seed=3, trajectory=paper_circle(duration=12.0)
        )
    )
    assert r.stable, r.failure
    fc_true, fv_true = true.P[:, FC], true.P[:, FV]
    fc0, fv0 = shang.P[:, FC], shang.P[:, FV]
    fc, fv = r.signals["Fc_hat"][-1], r.signals["Fv_hat"][-1]
    assert np.linalg.norm(fc - fc_true) < 0.5 * np.linalg.norm(fc0 - fc_true)
    last = r.t > r.t[-1] - 1.2566
    w = r.signals["dqa_hat"][last]
    sg = np.sign(w)
    err_hat = np.sqrt(np.mean(((fc - fc_true) * sg + (fv - fv_true) * w) ** 2, axis=0))
    err_model = np.sqrt(np.mean(((fc0 - fc_true) * sg + (fv0 - fv_true) * w) ** 2, axis=0))
    assert np.all(err_hat < err_model), (err_hat, err_model)
    for key in ("J1_hat", "J2_hat", "h_hat", "me_hat", "Fc_hat", "Fv_hat"):
        assert np.all(r.signals[key] > 0)
    # and the tracking of the last revolution is better than the first's
    e = np.linalg.norm(r.e_task, axis=1)
    assert np.sqrt(np.mean(e[last] ** 2)) < 0.5 * np.sqrt(np.mean(e[r.t < 1.2566] ** 2))


# --------------------------------------------------------- nonlinear computed torque
def test_nonlinear_ct_with_alpha_one_is_computed_torque(shang):
    """``shape = "power"`` with ``alpha = 1`` is the linear PD: the same torques as
    computed torque for the same readings (to rounding: another distribution solve)."""
    traj = paper_circle()
    a = make_controller("nonlinear_ct", shang, traj, 0.002, shape="power", alpha=1.0)
    b = make_controller("computed_torque", shang, traj, 0.002)
    rng = np.random.default_rng(2)
    qa0 = shang.inverse_kinematics(np.array([0.29, 0.29]))
    a.reset(qa0)
    b.reset(qa0)
    for k in range(20):
        qa = qa0 + rng.normal(0, 2e-3, 3)
        np.testing.assert_allclose(a.step(k, k * 0.002, qa), b.step(k, k * 0.002, qa), rtol=1e-9)


def test_nonlinear_ct_tanh_saturates_and_is_linear_near_zero(shang):
    from rapm.control.nonlinear_ct import shaped_into

    out = np.zeros(2)
    shaped_into(np.array([3e-6, -4e-6]), out, 0, 1e-3, 0.7)
    np.testing.assert_allclose(out, [3e-6, -4e-6], rtol=1e-4)
    shaped_into(np.array([3.0, -4.0]), out, 0, 1e-3, 0.7)
    np.testing.assert_allclose(np.linalg.norm(out), 1e-3, rtol=1e-12)  # |phi| -> w
    np.testing.assert_allclose(out / np.linalg.norm(out), [0.6, -0.8])  # direction kept
    shaped_into(np.array([4e-3, 0.0]), out, 1, 1e-3, 0.5)
    np.testing.assert_allclose(out, [1e-3 * 4**0.5, 0.0], rtol=1e-12)


# ---------------------------------------------------------------- sliding mode
def test_the_verdicts_see_a_thin_boundary_layer_chatter_and_a_thick_one_not():
    """The same switching gain (10 N), realistic plant: a 1 mm/s layer switches at the
    sample rate and is flagged chattering; a 0.2 m/s layer is not."""
    base = Experiment(controller="smc", scenario=REALISTIC, seed=0)
    thin = run(replace(base, controller_options={"Ks": 10.0, "phi": 1e-3}))
    thick = run(replace(base, controller_options={"Ks": 10.0, "phi": 0.2}))
    vt, vk = verdicts(thin, after=0.1), verdicts(thick, after=0.1)
    assert thin.stable and thick.stable
    assert vt["chattering"] and "chattering" in vt["bad"]
    assert not vk["chattering"]
    assert vt["chatter_reversals_per_s"] > 5 * max(vk["chatter_reversals_per_s"], 1.0)


def test_super_twisting_integral_is_the_rectangle_rule_of_k2_sign_s(shang):
    ctl = make_controller("smc", shang, paper_circle(), 0.002, variant="super_twisting")
    qa0 = shang.inverse_kinematics(np.array([0.29, 0.29]))
    ctl.reset(qa0)
    total = np.zeros(2)
    for k in range(10):
        ctl.step(k, 0.002 * k, qa0)
        s = ctl.signals()["s"].copy()
        total += 0.002 * 100.0 * np.sign(s)
        u = ctl.signals()["u_switch"]
        np.testing.assert_allclose(u, 10.0 * np.sqrt(np.abs(s)) * np.sign(s) + total, rtol=1e-12)


# ------------------------------------------------------------------------ ILC
def test_ilc_update_closed_forms():
    rng = np.random.default_rng(3)
    ff, e = rng.normal(size=(200, 3)), rng.normal(size=(200, 3))
    Ts = 0.002
    # no filter (cut-off at Nyquist), no lead, P-type: u + gamma e exactly
    p = ILCParams(update="p", gamma_p=7.0, lead=0, q_cutoff_hz=250.0)
    np.testing.assert_array_equal(ilc_update(ff, e, Ts, p), ff + 7.0 * e)
    # the lead shifts the error (the tail held at its last value)
    p = ILCParams(update="p", gamma_p=1.0, lead=3, q_cutoff_hz=250.0)
    u = ilc_update(np.zeros_like(ff), e, Ts, p)
    np.testing.assert_array_equal(u[:-3], e[3:])
    np.testing.assert_array_equal(u[-3:], np.repeat(e[-1:], 3, axis=0))
    # D-type: gamma_d times the central difference
    p = ILCParams(update="d", gamma_d=2.0, lead=0, q_cutoff_hz=250.0)
    np.testing.assert_allclose(ilc_update(ff, e, Ts, p), ff + 2.0 * np.gradient(e, Ts, axis=0))
    # the Q-filter is zero phase: a constant passes, a ramp stays centred, noise shrinks
    p = ILCParams(update="p", gamma_p=0.0, lead=0, q_cutoff_hz=20.0)
    c = np.full((200, 3), 1.5)
    np.testing.assert_allclose(ilc_update(c, e, Ts, p), c, rtol=1e-12)
    ramp = np.linspace(0, 1, 200)[:, None] * np.ones(3)
    # a symmetric (zero-phase) response of unit DC gain passes a ramp without lag in
    # the interior (not at the ends, where the padding is a guess)
    np.testing.assert_allclose(ilc_update(ramp, e, Ts, p)[40:160], ramp[40:160], atol=1e-5)
    assert np.std(ilc_update(ff, e, Ts, p)) < 0.5 * np.std(ff)


def test_ilc_feedforward_survives_reset_and_learns_only_in_range_S(shang):
    traj = paper_circle(duration=0.2)
    ctl = make_controller("ilc", shang, traj, 0.002, update="p", gamma_p=100.0, q_cutoff_hz=250.0)
    qa0 = shang.inverse_kinematics(np.array([0.29, 0.29]))
    ctl.reset(qa0)
    bias = np.array([1e-3, -2e-3, 5e-4])
    for k in range(50):
        ctl.step(k, 0.002 * k, qa0 + bias)
    ff = ctl.end_trial()
    ctl.reset(qa0)
    np.testing.assert_array_equal(ctl.feedforward, ff)
    assert np.abs(ff[:40]).max() > 0
    # every learned torque lies in range(S(qe_d)) of the sample it acts on (k + lead):
    # no internal (S^T tau = 0) part
    for k in range(0, 40, 7):
        S = shang.jacobian(traj.evaluate(0.002 * (k + 2))[0])
        null = np.linalg.svd(S.T)[2][-1]  # the null direction of S^T (n - m = 1)
        assert abs(null @ ff[k]) < 1e-9 * np.linalg.norm(ff[k])
    tau = ctl.step(0, 0.0, qa0)
    assert np.array_equal(ctl.signals()["u_ff"], ff[0]) and np.all(np.isfinite(tau))


def test_ilc_compiled_equals_interpreted_with_a_learned_feedforward():
    from rapm.studies.learn import learn

    exp = Experiment(controller="apd", scenario=REALISTIC, seed=7, duration=0.4)
    a = learn(exp, 2)
    b = learn(replace(exp, engine="python"), 2)
    _same(a.runs[-1], b.runs[-1])
    np.testing.assert_array_equal(a.feedforward, b.feedforward)
    assert np.abs(a.runs[-1].signals["u_ff"]).max() > 0


def test_ilc_on_the_realistic_paper_circle_five_trials():
    """The issue asks for the RMS joint error halved in 5 trials. Measured (seed 0, APD
    wrapped, default learning): it is not, and cannot be: 95 % of that error's RMS is
    the encoders' inconsistency (the miscalibrated machine's readings disagree, the
    part of e_a orthogonal to range(S)), which no torque changes. The part a motion can
    remove, e_a in range(S), falls trial after trial (0.41 -> 0.31 mrad measured)."""
    from rapm.studies.learn import learn

    res = learn(Experiment(controller="apd", scenario=REALISTIC, seed=0), 5)
    rms, rng_part = np.array(res.rms_joint_error_rad), np.array(res.rms_range_error_rad)
    assert all(res.stable)
    null_part = np.sqrt(rms**2 - rng_part**2)
    assert np.all(null_part > 0.95 * rms)  # the floor
    assert np.ptp(null_part) < 0.02 * null_part[0]  # and learning leaves it alone
    assert np.all(np.diff(rng_part) < 0)  # monotone learning of the removable part
    assert rng_part[4] < 0.8 * rng_part[0]
    assert rms[4] < rms[0]
    assert not rms[4] <= 0.5 * rms[0]  # the criterion, honestly not met


@pytest.mark.parametrize("name", list(CASES))
def test_defaults_pass_the_verdicts_on_realistic_draws(name):
    """As the shipped laws do (the thresholds were measured on them): on the realistic
    plant, four seeds, no bad verdict -- in particular no chatter."""
    kind, opts = CASES[name]
    for seed in range(4):
        r = run(
            Experiment(
                controller=kind, controller_options=dict(opts), scenario=REALISTIC, seed=seed
            )
        )
        v = verdicts(r)
        assert v["ok"], (seed, v["bad"])


def test_adaptive_projection_keeps_every_estimate_in_its_box(shang):
    """With adaptation far too fast the estimates are driven to the box's walls and stay
    on them: never below 0 (friction) or ``inertia_min`` x the model's, never above the
    maxima."""
    opts = {"gamma_coulomb": 1e5, "gamma_viscous": 1e5, "gamma_inertia": 1e6}
    opts.update(coulomb_max=0.5, viscous_max=0.4, inertia_min=0.5, inertia_max=2.0)
    r = run(Experiment(controller="adaptive", controller_options=opts, duration=0.6))
    theta0 = model_theta(shang)
    n = shang.n
    sig = r.signals
    for key, lo, hi in (
        ("J1_hat", 0.5 * theta0[0 : 3 * n : 3], 2.0 * theta0[0 : 3 * n : 3]),
        ("J2_hat", 0.5 * theta0[1 : 3 * n : 3], 2.0 * theta0[1 : 3 * n : 3]),
        ("h_hat", 0.5 * theta0[2 : 3 * n : 3], 2.0 * theta0[2 : 3 * n : 3]),
        ("me_hat", 0.5 * theta0[3 * n], 2.0 * theta0[3 * n]),
        ("Fc_hat", 0.0, 0.5),
        ("Fv_hat", 0.0, 0.4),
    ):
        x = sig[key][np.all(np.isfinite(sig[key]), axis=1)]
        assert np.all(x >= lo) and np.all(x <= hi), key
    walls = np.concatenate([sig["Fc_hat"].ravel(), sig["Fv_hat"].ravel()])
    assert np.any(np.isin(walls, [0.0, 0.5, 0.4]))  # some estimate sits on a wall
