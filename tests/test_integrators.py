"""The plant integrators' accuracy contract on the paper run, and their kernels' shape.

Reference: RK4 with 200 substeps per 2 ms sample. Measure: max over the run and the
joints of |delta qa| [rad] of one sample advanced from the reference's states under its
held torques (the contract), and of the whole closed-loop run with exact encoders.
"""

import numpy as np
import pytest

from rapm.errors import ParameterError
from rapm.experiments.run import Experiment
from rapm.mechanism import load_mechanism
from rapm.simulation.integrators import INTEGRATORS, rk4_advance
from rapm.simulation.rigid import INTEGRATOR_SUBSTEPS, RigidPlant
from rapm.studies.accuracy import (
    CONTRACT,
    CONTRACT_RAD,
    closed_loop_error,
    one_sample_errors,
    reference,
)
from rapm.studies.bench import paper_experiment
from rapm.studies.reproduce import PAPER_CONTROLLERS


@pytest.fixture(scope="module", params=["apd", "coordination_pinv"])
def refs(request):
    kind, opts = PAPER_CONTROLLERS[request.param]
    exp = paper_experiment(controller=kind, controller_options=dict(opts))
    return reference(exp), reference(exp, encoders=False)


def test_default_meets_the_contract(refs):
    """The default integrator meets 1e-6 rad in one sample and, with exact encoders, in
    closed loop too (RK4 with 10 substeps, the default before, met only the first)."""
    ref, ref_exact = refs
    plant = RigidPlant(ref.mechanism)
    assert plant.integrator == Experiment().integrator == "bs3"
    e = one_sample_errors(ref, plant.integrator, plant.substeps)
    assert np.max(e) <= CONTRACT_RAD
    assert max(CONTRACT[plant.integrator]) <= CONTRACT_RAD
    closed = closed_loop_error(ref_exact, plant.integrator, plant.substeps, encoders=False)
    assert closed <= CONTRACT_RAD
    assert closed_loop_error(ref_exact, "rk4", 10, encoders=False) > CONTRACT_RAD


@pytest.mark.parametrize("name", sorted(INTEGRATORS))
def test_each_integrator_states_and_meets_its_bounds(refs, name):
    ref, ref_exact = refs
    one, closed = CONTRACT[name]
    sub = INTEGRATOR_SUBSTEPS[name]
    e = one_sample_errors(ref, name, sub)
    assert np.all(np.isfinite(e))
    assert np.max(e) <= one
    assert closed_loop_error(ref_exact, name, sub, encoders=False) <= closed


def test_the_measure_can_fail(refs):
    """A coarse RK4 (one step per sample) misses the contract: the test has teeth."""
    ref, _ = refs
    assert np.max(one_sample_errors(ref, "rk4", 1)) > CONTRACT_RAD


@pytest.mark.parametrize("name", sorted(INTEGRATORS))
def test_kernels_share_rk4s_signature_and_converge(name):
    """Same arguments and return as rk4_advance; without friction every integrator
    agrees with a fine RK4 to its order (smooth dynamics, one 2 ms sample)."""
    m = load_mechanism("shang2009")
    x = np.array([m.home[0] + 0.01, m.home[1] - 0.005, 0.05, 0.03])
    tau = np.array([0.3, -0.2, 0.1])
    ref, st = rk4_advance(m.P, m.me, x, tau, 0.002, 100, False, 1e-3)
    y, st2 = INTEGRATORS[name](m.P, m.me, x, tau, 0.002, INTEGRATOR_SUBSTEPS[name], False, 1e-3)
    assert y.shape == (4,) and st == -1 and st2 == -1
    tol = 1e-6 if name == "semi_implicit" else 1e-10
    assert np.max(np.abs(y - ref)) < tol
    # out of reach: status names a chain, as rk4_advance
    far = np.array([m.home[0] + 5.0, m.home[1] + 5.0, 0.0, 0.0])
    _, bad = INTEGRATORS[name](m.P, m.me, far, tau, 0.002, 1, True, 1e-3)
    assert bad >= 0


def test_plant_attributes_and_bad_names():
    m = load_mechanism("shang2009")
    p = RigidPlant(m, integrator="bs3")
    assert (p.integrator, p.substeps, p.friction, p.smoothing) == ("bs3", 1, True, 1e-3)
    assert p.kernel is INTEGRATORS["bs3"]
    assert RigidPlant(m).substeps == 1  # bs3: one trial step per sample
    assert RigidPlant(m, integrator="rk4").substeps == 10
    with pytest.raises(ParameterError, match="integrator"):
        RigidPlant(m, integrator="euler")
    with pytest.raises(ParameterError, match=r"experiment\.integrator"):
        Experiment(integrator="euler")
    assert Experiment().settings()["integrator"] == "bs3"
    assert Experiment().settings()["substeps"] == 1  # the number used is recorded
    assert Experiment(integrator="rk4").settings()["substeps"] == 10


def test_bs3_scalar_kernel_is_the_generic_pair(refs):
    """bs3_advance_tol (scalars) and erk_advance with the BS3 tableau: same numbers."""
    from rapm.simulation.integrators import BS3_A, BS3_E, bs3_advance_tol, erk_advance

    ref, _ = refs
    P, me = ref.mechanism.P, ref.mechanism.me
    for k in range(0, len(ref.x) - 1, 7):
        for tol in (1e-7, 1e-9):
            a, sa, na = bs3_advance_tol(P, me, ref.x[k], ref.tau[k], 0.002, 1, True, 1e-3, tol)
            b, sb, nb = erk_advance(
                P, me, ref.x[k], ref.tau[k], 0.002, 1, True, 1e-3, BS3_A, BS3_E, 2, tol
            )
            assert np.array_equal(a, b) and sa == sb and na == nb
