"""check_mechanism runs every physics identity; it must pass on every preset and
must catch a model that is wrong."""

import numpy as np
import pytest

import rapm
from rapm.mechanism import Mechanism


def test_every_preset_passes(mechanism):
    report = rapm.check_mechanism(mechanism, samples=8, seed=1)
    assert set(report.errors) == set(report.tolerances)
    for name, err in report.errors.items():
        assert err <= report.tolerances[name], name


class _WrongCoriolis(Mechanism):
    def task_dynamics(self, qe, dqe):
        Me, Ce = super().task_dynamics(qe, dqe)
        return Me, 0.9 * Ce


class _WrongJacobian(Mechanism):
    def jacobian(self, qe, min_transmission=1e-6):
        S = super().jacobian(qe, min_transmission)
        return S * np.array([1.0, 1.0 + 1e-4])


@pytest.mark.parametrize(
    ("cls", "identity"), [(_WrongCoriolis, "skew_symmetry"), (_WrongJacobian, "jacobian_fd")]
)
def test_a_wrong_model_is_caught(shang, cls, identity):
    with pytest.raises(rapm.MechanismCheckError) as info:
        rapm.check_mechanism(cls(shang.params), samples=3)
    assert info.value.identity == identity
