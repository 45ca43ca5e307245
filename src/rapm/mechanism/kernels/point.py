"""The kernel contract of the point machine (see :mod:`rapm.mechanism.kernels`): n RR
chains meeting at the common joint O, task ``qe = [x, y]`` [m], actuated coordinates
``qa`` (n,) the encoder readings [rad].

Data: ``P`` (n, NCOL), the packed parameters of :mod:`rapm.model.layout` (one row per
chain: ``AX, AY`` base [m], ``L1, L2`` lengths [m], masses [kg], COM distances [m],
inertias [kg m^2], ``JR`` reflected actuator inertia, friction ``FC, FV, FS, VS``,
``MODE`` the working mode +1/-1, ``OFF`` the encoder offset [rad]); ``me`` the end
effector's mass [kg]; ``K = chain_constants(P)`` (:mod:`rapm.model.derived`) for the
``_k`` kernels of the plant's inner loop. A mechanism's are ``m.P`` and ``m.me``.

Kinematics (:mod:`rapm.kinematics.chain`, :mod:`rapm.kinematics.parallel`):

* ``inverse_kinematics(P, qe) -> (qa, phi, bad)``; ``chain_directions(P, i, x, y)`` /
  ``chain_directions_k(K, i, x, y) -> (ok, cos qa, sin qa, cos phi, sin phi,
  sin(phi - qa), cos(phi - qa))`` one chain without angles; ``encoder_reading(P, i, theta)``,
  ``link_angle(P, i, qa_i)``; ``transmission(P, qa, phi)`` (n,) ``|sin(phi - theta)|``;
  ``reach_margin(P, qe)`` (n,) [m]; ``wrap_angle(a)`` to (-pi, pi];
* ``forward_kinematics(P, qa, guess, use_guess, tol, max_iter) -> (qe, r, iterations,
  status)`` least squares over all n encoders (``r = qa - IK(qe)``);
  ``gauss_newton_into(P, qa, x, y, tol, max_iter, r, S, cq, sq)`` its iterations on
  the caller's buffers;
* ``jacobian(P, qe) -> (S, bad, worst)``, ``jacobian_into(P, x, y, S) -> (bad, worst)``,
  ``jacobian_from_angles(P, qa, phi) -> (S, worst)``, ``jacobian_rate_from_angles(P,
  qa, phi, dqe) -> S' dqe`` [rad/s^2]; ``chain_inverse_jacobian(P, i, qa_i, phi_i) ->
  (G_i, sin)``; ``singular_values(S)`` (2,) largest first; ``solve_normal_2_terms(S, r)
  -> (x0, x1) = S^+ r``;
* ``joint_reference(P, qe, dqe) -> (qa_d, dqa_d, bad_row)`` on a grid (N, 2);
  ``check_path(P, qe, min_transmission, max_condition)`` the trajectory check.

Dynamics (:mod:`rapm.dynamics.task`), ``Me ddqe + Ce dqe + S^T f_a = S^T tau``:

* ``task_model(P, me, qe, dqe) -> (Me, Ce, S, Sd_dqe, qa, phi, dqa, bad, singular)``;
  ``task_terms(P, me, qe, dqe)`` without the angles; ``task_terms_into(P, me, qe, dqe,
  S) -> (Me00, Me01, Me10, Me11, Ce00, Ce01, Ce10, Ce11, bad, singular)`` (S into the
  caller's buffer; the laws');
* ``forward_dynamics(P, me, qe, dqe, tau, use_friction, smoothing) -> (ddqe, bad,
  singular)``; ``forward_dynamics_k(K, me, q0, q1, v0, v1, tau, use_friction,
  smoothing) -> (a0, a1, bad, singular)`` on scalars (the plants' integrators);
  ``chain_task_core(...)`` one chain's projected terms on scalars;
* ``kinetic_energy(P, me, qe, dqe)`` [J].

And the per-actuator kernels of :mod:`.actuators` (friction, distribution).
"""

# ruff: noqa: F401  (this module is the contract: every name is re-exported)

from ...dynamics.task import (
    chain_task_core,
    forward_dynamics,
    forward_dynamics_k,
    kinetic_energy,
    task_model,
    task_terms,
    task_terms_into,
)
from ...kinematics.chain import (
    chain_directions,
    chain_directions_k,
    encoder_reading,
    inverse_kinematics,
    link_angle,
    reach_margin,
    transmission,
    wrap_angle,
)
from ...kinematics.parallel import (
    assembly_side,
    chain_inverse_jacobian,
    check_path,
    forward_kinematics,
    gauss_newton_into,
    jacobian,
    jacobian_from_angles,
    jacobian_into,
    jacobian_rate_from_angles,
    joint_reference,
    singular_values,
    solve_normal_2_terms,
)
from .actuators import *  # noqa: F403  (the per-actuator kernels belong to every set)
