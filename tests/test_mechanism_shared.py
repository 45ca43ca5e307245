"""What the two machine classes now share through BaseMechanism behaves alike on both."""

import numpy as np
import pytest

from rapm import load_mechanism
from rapm.errors import ParameterError

MACHINES = [("shang2009", "point"), ("4rrr", "platform")]


@pytest.mark.parametrize("name,task", MACHINES)
def test_inverse_dynamics_checks_smoothing(name, task):
    """A negative friction smoothing is refused naming the field, on both classes (the
    point machine used to pass it to the friction kernel unchecked)."""
    m = load_mechanism(name, task=task)
    z = np.zeros(m.task_dim)
    with pytest.raises(ParameterError, match="smoothing"):
        m.inverse_dynamics(m.home, z, z, smoothing=-1.0)


@pytest.mark.parametrize("name,task", MACHINES)
def test_inverse_dynamics_balances_the_task_force(name, task):
    """``S^T (tau - f_a) = Me ddqe + Ce dqe + g`` and the preload stays in the null
    space of ``S^T`` (the shared inverse_dynamics over each class's terms)."""
    m = load_mechanism(name, task=task)
    rng = np.random.default_rng(3)
    qe = m.home
    dqe = rng.normal(0.0, 0.05, m.task_dim)
    ddqe = rng.normal(0.0, 0.5, m.task_dim)
    pre = rng.normal(0.0, 1.0, m.n)
    tau = m.inverse_dynamics(qe, dqe, ddqe, friction=True, preload=pre, smoothing=1e-3)
    S = m.jacobian(qe)
    Me, Ce = m.task_dynamics(qe, dqe)
    f = m.friction(S @ dqe, 1e-3)
    rhs = Me @ ddqe + Ce @ dqe + m.task_gravity(qe)
    np.testing.assert_allclose(S.T @ (tau - f), rhs, rtol=1e-9, atol=1e-9)
    free = m.inverse_dynamics(qe, dqe, ddqe, friction=True, smoothing=1e-3)
    np.testing.assert_allclose(S.T @ (tau - free), 0.0, atol=1e-9)
    np.testing.assert_allclose(m.forward_dynamics(qe, dqe, tau, smoothing=1e-3), ddqe, atol=1e-7)
