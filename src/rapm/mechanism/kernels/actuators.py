"""The kernel contract, per actuator on any machine class (see :mod:`rapm.mechanism.kernels`).

Friction (:mod:`rapm.dynamics.friction`): Coulomb + viscous with an optional Stribeck
peak, on the friction columns ``FC, FV, FS, VS`` of a chain's row -- of the point
machine's ``P`` or the platform's ``T`` alike (the columns sit at the same places) --
in the actuated coordinate's units (N m at rad/s, or N at m/s):

* ``friction(P, dqa, smoothing) -> f_a`` (n,); ``friction_one(P, i, v, smoothing)`` one
  actuator; ``smoothing`` [rad/s or m/s] > 0 replaces ``sgn(v)`` by ``tanh(v/smoothing)``;
* ``friction_core_slope(fc, fv, fs, vs, v, smoothing) -> (f, df/dv)`` on scalars (the
  plants' integrators);
* ``add_compensation(P, tau, dqa, dqad, mode)``: ``tau += f_a`` at the measured rates
  (``mode`` 0), the desired ones (1) or not (2), in place (the laws').

Distribution (:mod:`rapm.dynamics.distribution`) of a task force ``tau_e`` / ``F`` (m,)
over the n actuators, ``S^T tau = F`` with ``S`` (n, m), any m:

* ``distribute_min_norm(S, tau_e) -> tau``, ``distribute_min_norm_into(S, t0, t1, tau)``
  (m = 2, no array), ``min_norm_into(S, F, work, tau)`` (any m): ``tau = S (S^T S)^-1 F``;
* ``distribute_weighted(S, tau_e, w)``, ``add_preload(S, tau, preload)`` (the null-space
  part of ``preload``), ``internal_torque_norm(S, tau, work) = |N tau|``, ``N = I - S
  (S^T S)^-1 S^T``; ``null_basis(S)``, ``null_basis_into(S, work)``: an orthonormal
  basis of ``null(S^T)`` (n, n - m);
* the constrained distributions ``limits_into``, ``flank_into``, ``minimax_into`` return
  :data:`FEASIBLE` or :data:`INFEASIBLE`; their scratch is a ``DistributionWork`` made
  once by ``distribution_work(n, m)``.
"""

# ruff: noqa: F401  (this module is the contract: every name is re-exported)

from ...dynamics.distribution import (
    FEASIBLE,
    INFEASIBLE,
    DistributionWork,
    add_preload,
    distribute_min_norm,
    distribute_min_norm_into,
    distribute_weighted,
    distribution_work,
    flank_into,
    internal_torque_norm,
    limits_into,
    min_norm_into,
    minimax_into,
    null_basis,
    null_basis_into,
)
from ...dynamics.friction import (
    add_compensation,
    friction,
    friction_core,
    friction_core_slope,
    friction_one,
)
