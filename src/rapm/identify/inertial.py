"""Inertial base parameters: which combinations of ``pi = [J1_i, J2_i, h_i, me]`` the
task-space balance can identify, and how to turn estimates back into a mechanism.

``Me ddqe + Ce dqe = Yi pi`` (:mod:`.regressor`) is linear in the ``3n + 1`` inertial
constants, but not all of them are identifiable. A point mass ``m`` at the far end
(at O) of chain ``i``'s passive link changes that chain's constants by
``(dJ1, dJ2, dh) = m (l1^2, l2^2, l1 l2)`` and moves exactly like the end-effector
mass: the direction ``v_i = l1^2 e_J1i + l2^2 e_J2i + l1 l2 e_hi - e_me`` is in the
null space of ``Yi`` for every motion, one per chain. :func:`find_base_parameters`
finds the null space numerically (rank of ``Yi`` stacked over random states) and keeps
the columns in the preference order ``J1_i, h_i, me, J2_i``; for a generic mechanism
it keeps ``2n + 1`` of them and the base parameters are (``r_i = l1_i / l2_i``)

    J1_i - r_i^2 J2_i,   h_i - r_i J2_i   (i = 1..n),   me + sum_i J2_i / l2_i^2,

which the tests check against the numerical reduction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import RapmError
from ..model.parameters import MechanismParameters
from .regressor import inertial_names, inertial_vector, regressor_rows


class IdentificationError(RapmError, ValueError):
    """The data cannot identify what was asked (rank deficiency, infeasible result)."""


@dataclass(frozen=True)
class BaseParameters:
    """A reduction ``base = pi[independent] + K @ pi[dependent]``.

    ``names`` the ``3n + 1`` inertial constants; ``independent``/``dependent`` index
    them; ``K`` (len(independent), len(dependent)); ``base_names`` readable
    definitions of the base parameters.
    """

    names: tuple[str, ...]
    independent: tuple[int, ...]
    dependent: tuple[int, ...]
    K: np.ndarray
    base_names: tuple[str, ...]

    @property
    def count(self) -> int:
        return len(self.independent)

    def values(self, pi: np.ndarray) -> np.ndarray:
        """Base-parameter values of the full inertial vector ``pi`` (3n + 1,)."""
        pi = np.asarray(pi, dtype=float)
        return pi[list(self.independent)] + self.K @ pi[list(self.dependent)]

    def realize(self, base: np.ndarray, pi_nominal: np.ndarray) -> np.ndarray:
        """A full ``pi`` with these base values, closest to ``pi_nominal``.

        Among all ``pi`` with ``values(pi) = base`` (an affine set along the null space
        of the reduction), the one of least relative change from the nominal one,
        ``min sum_j ((pi_j - pi_nom_j) / pi_nom_j)^2``.
        """
        pi_nom = np.asarray(pi_nominal, dtype=float)
        pi0 = pi_nom.copy()
        pi0[list(self.independent)] = (
            np.asarray(base, dtype=float) - self.K @ pi_nom[list(self.dependent)]
        )
        # null space of pi -> values(pi): dependent coordinates free
        p = len(self.names)
        N = np.zeros((p, len(self.dependent)))
        for b, d in enumerate(self.dependent):
            N[d, b] = 1.0
            N[list(self.independent), b] = -self.K[:, b]
        w = 1.0 / np.where(np.abs(pi_nom) > 0, np.abs(pi_nom), 1.0)
        alpha, *_ = np.linalg.lstsq(N * w[:, None], -(pi0 - pi_nom) * w, rcond=None)
        return pi0 + N @ alpha


def _rich_states(mechanism, samples: int, rng: np.random.Generator):
    home = mechanism.home
    l = float(np.min(mechanism.P[:, 2]))
    qe = []
    while len(qe) < samples:
        p = home + rng.uniform(-0.3 * l, 0.3 * l, 2)
        if mechanism.in_workspace(p, min_transmission=0.2, max_condition=20.0):
            qe.append(p)
    qe = np.array(qe)
    return qe, rng.normal(size=(samples, 2)), rng.normal(size=(samples, 2)) * 5.0


def find_base_parameters(
    mechanism, samples: int = 400, seed: int = 0, rtol: float = 1e-9
) -> BaseParameters:
    """Numerical base-parameter reduction of ``mechanism``'s inertial regressor.

    Stacks ``Yi`` over ``samples`` random states near ``home`` (seeded), normalises
    its columns and keeps, in the order ``J1_i, h_i, me, J2_i``, each column that raises
    the rank (singular values above ``rtol`` times the largest); the others are
    expressed by least squares in the kept ones.
    """
    rng = np.random.default_rng(seed)
    n = mechanism.n
    qe, dqe, ddqe = _rich_states(mechanism, samples, rng)
    _, _, Yi, _, _, bad = regressor_rows(
        mechanism.P, mechanism.me, qe, dqe, ddqe, np.zeros((samples, n))
    )
    if bad >= 0:  # pragma: no cover - states were checked
        raise IdentificationError("random state left the workspace")
    Y = Yi.reshape(2 * samples, 3 * n + 1)
    scale = np.linalg.norm(Y, axis=0)
    Ys = Y / scale
    names = inertial_names(n)
    order = [3 * i for i in range(n)] + [3 * i + 2 for i in range(n)] + [3 * n]
    order += [3 * i + 1 for i in range(n)]
    keep: list[int] = []
    for j in order:
        trial = [*keep, j]
        sv = np.linalg.svd(Ys[:, trial], compute_uv=False)
        if sv[-1] > rtol * sv[0] * np.sqrt(len(trial)):
            keep = trial
    keep.sort()
    dep = [j for j in range(3 * n + 1) if j not in keep]
    if dep:
        K, *_ = np.linalg.lstsq(Y[:, keep], Y[:, dep], rcond=None)
        K[np.abs(K) < 1e-9 * max(1.0, np.abs(K).max())] = 0.0
    else:
        K = np.zeros((len(keep), 0))
    base_names = []
    for a, j in enumerate(keep):
        s = names[j]
        for b, d in enumerate(dep):
            if K[a, b] != 0.0:
                s += f" {'+' if K[a, b] > 0 else '-'} {abs(K[a, b]):.6g} {names[d]}"
        base_names.append(s)
    return BaseParameters(tuple(names), tuple(keep), tuple(dep), K, tuple(base_names))


def nominal_inertial(mechanism) -> np.ndarray:
    """``pi`` (3n + 1,) of ``mechanism``."""
    return inertial_vector(mechanism.P, mechanism.me)


def apply_inertial(params: MechanismParameters, pi: np.ndarray) -> MechanismParameters:
    """Mechanism parameters whose inertial constants are ``pi`` (3n + 1,).

    Keeps the masses, the active link's COM and inertia and the lengths; ``h`` sets the
    passive COM (``c2 = h / (m2 l1)``), ``J2`` the passive inertia about its COM
    (``I2 = J2 - m2 c2^2``) and ``J1`` the reflected rotor inertia
    (``Jr = J1 - I1 - m1 c1^2 - m2 l1^2``); ``me`` the end-effector mass. Raises
    :class:`IdentificationError` naming the chain whose values are not physical.
    """
    pi = np.asarray(pi, dtype=float)
    n = params.n
    chains = []
    for i, c in enumerate(params.chains):
        J1, J2, h = pi[3 * i : 3 * i + 3]
        l1 = c.active_length
        c2 = h / (c.passive_mass * l1)
        I2 = J2 - c.passive_mass * c2 * c2
        Jr = J1 - c.active_inertia - c.active_mass * c.active_com**2 - c.passive_mass * l1 * l1
        problems = []
        if not 0.0 <= c2 <= c.passive_length:
            problems.append(f"passive COM h/(m2 l1) = {c2:.4g} m outside [0, l2]")
        if I2 < 0:
            problems.append(f"passive inertia J2 - m2 c2^2 = {I2:.4g} kg m^2 < 0")
        if Jr < 0:
            problems.append(f"rotor inertia J1 - I1 - m1 c1^2 - m2 l1^2 = {Jr:.4g} kg m^2 < 0")
        if problems:
            raise IdentificationError(
                f"chain {i + 1}: identified inertia (J1, J2, h) = ({J1:.4g}, {J2:.4g}, {h:.4g}) "
                "is not realisable with the nominal masses: " + "; ".join(problems)
            )
        chains.append(c.replace(passive_com=c2, passive_inertia=I2, rotor_inertia=Jr))
    me = float(pi[3 * n])
    if me < 0:
        raise IdentificationError(f"identified end-effector mass {me:.4g} kg < 0")
    return params.replace(chains=tuple(chains), end_effector_mass=me)
