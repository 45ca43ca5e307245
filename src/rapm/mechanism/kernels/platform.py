"""The kernel contract of the platform machine (see :mod:`rapm.mechanism.kernels`): n
RRR, PRR or RPR chains carrying a rigid platform, pose ``qe = [px, py, phi]`` (m, m,
rad; ``phi`` counter-clockwise from +x, continuous, not wrapped), actuated coordinates
``qa`` (n,) [rad for RRR, m for a PRR slider or an RPR leg], efforts ``tau`` [N m or N].

Data: ``T`` (n, PCOL), the packed table of :mod:`rapm.kinematics.platform_kernels`
(one row per chain: base ``AX, AY`` [m], attachment ``CX, CY`` in the platform frame
[m], ``KIND`` 0 RRR / 1 PRR / 2 RPR (:data:`RRR`, ``PRR``, ``RPR``), ``MODE``, ``OFF``,
lengths, axis angle, stroke ``LO, HI`` [m], the chain's inertia constants, and the
friction columns at the point layout's places); ``pl`` the platform vector (mass,
inertia, COM, gravity); a mechanism's are ``m.T`` and ``m.pl``. The compiled kernels
write into a :class:`PlatformWork` made once per run by ``platform_work(n)``: ``qa``,
``th`` (n, 2) the open chains' coordinates, ``H`` (n, 2, 3), ``tr`` (n,) the
transmissions, ``S`` (n, 3), ``Me``, ``Ce`` (3, 3), ``g`` (3,), and scratch.

Compiled kernels (:mod:`rapm.kinematics.platform_kernels`,
:mod:`rapm.dynamics.platform_kernels`), ``Me ddqe + Ce dqe + g + S^T f_a = S^T tau``:

* ``kinematics_into(T, qe, w) -> (chain, status)``: IK, ``H``, ``S`` and the
  transmissions at ``qe`` (``(-1, 0)`` when every chain reaches it; else the first chain
  that does not, status 1 out of reach or 2 beyond its stroke);
  ``jacobian_rate_into(T, dqe, w, out)``: ``S' dqe`` (n,);
* ``forward_kinematics_into(T, qa, guess, tol, max_iter, w, x) -> (iterations,
  status)``: Gauss-Newton over all n encoders into ``x`` (3,), the residual in ``w.r``;
* ``joint_reference(T, qe, dqe, w) -> (qa_d, dqa_d, bad_row)`` on a grid (N, 3);
* ``task_terms_into(T, pl, qe, dqe, w)``: ``Me, Ce, g`` into ``w`` (after
  ``kinematics_into`` at ``qe``); ``forward_dynamics_into(T, pl, qe, dqe, tau,
  use_friction, smoothing, w, ddqe) -> (chain, status)`` (status 3: ``Me`` not positive
  definite);
* ``solve3_into(A, b, out)`` (Cholesky of an SPD 3 x 3), ``normal_solve_into(S, v, out,
  A, b)`` = ``S^+ v`` (3,): False when singular.

NumPy reference model (:mod:`rapm.kinematics.platform`, :mod:`rapm.dynamics.platform`,
where the derivation is written), on the parameters record ``m.params``:
``kinematics(params, qe) -> PlatformKinematics`` (raises ``PlatformReachError``),
``chain_rates(kin, dqe)`` (n, 2), ``attachment_points(params, qe)`` (n, 2) [m],
``scaled_singular_values(S, L)``, ``chain_bodies(c, theta)`` (each body's mass,
inertia, COM, angle), ``task_terms(params, qe, kin, dqe) -> (Me, Ce, g)``.

And the per-actuator kernels of :mod:`.actuators` (friction on ``T``, distribution).
"""

# ruff: noqa: F401  (this module is the contract: every name is re-exported)

from ...dynamics.platform import chain_bodies, friction_table, task_terms
from ...dynamics.platform_kernels import forward_dynamics_into, friction_into, task_terms_into
from ...kinematics.platform import (
    PlatformKinematics,
    PlatformReachError,
    attachment_points,
    chain_rates,
    h_dot,
    kinematics,
    rotation,
    scaled_singular_values,
)
from ...kinematics.platform_kernels import (
    ALPHA,
    AX,
    AY,
    CX,
    CY,
    HI,
    KIND,
    L1,
    L2,
    LO,
    PRR,
    RPR,
    RRR,
    PlatformWork,
    forward_kinematics_into,
    jacobian_rate_into,
    joint_reference,
    kinematics_into,
    normal_solve_into,
    platform_work,
    solve3_into,
)
from .actuators import *  # noqa: F403  (the per-actuator kernels belong to every set)
