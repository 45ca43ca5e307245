"""The kernel contract: the compiled (and NumPy reference) kernels behind each machine
class, as the layers above the mechanism reach them.

A consumer above :mod:`rapm.mechanism` (control, simulation, faults, studies, identify,
calibration, hardware, mujoco, check, the CLI) never imports :mod:`rapm.kinematics` or
:mod:`rapm.dynamics`. From Python it calls the mechanism's methods
(:class:`~rapm.mechanism.BaseMechanism`); a compiled consumer -- a numba kernel of a law,
a plant, an integrator, the closed loop -- calls these kernels, imported from here at
module level (they are the kernels' own dispatchers re-exported, not wrappers: a caller
compiles, inlines and caches exactly as if it had imported them from their home module,
and nothing is added to a hot loop). ``mechanism.kernels`` hands the set of a machine's
class to Python code that must choose (:func:`kernel_set`).

The sets (one module each; every kernel's own docstring gives its equation):

* :mod:`.point` -- the point machine (n RR chains meeting at O, ``qe = [x, y]`` [m]),
  on the packed parameters ``P`` (n, NCOL) of :mod:`rapm.model.layout` (one row per
  chain: base, lengths, inertias, friction, working mode, encoder offset) and the end
  effector's mass ``me`` [kg]; or on ``K = chain_constants(P)`` for the ``_k`` kernels;
* :mod:`.platform` -- the platform machine (n RRR / PRR / RPR chains carrying a rigid
  platform, ``qe = [px, py, phi]`` (m, m, rad)), on the packed table ``T`` (n, PCOL) and
  platform vector ``pl`` of :mod:`rapm.kinematics.platform_kernels`, writing into a
  ``PlatformWork``; and the NumPy reference model on the parameters record;
* :mod:`.actuators` -- what acts per actuator on either class: the friction ``f_a`` on
  the rows of ``P`` or ``T`` (the friction columns sit at the same places), and the
  distribution of a task force over the actuators for any task dimension m.

:mod:`.point` and :mod:`.platform` re-export :mod:`.actuators`, so a machine's set is
complete on its own.

Conventions (the contract every kernel here keeps):

* Units SI and radians: ``qe, dqe, ddqe`` (m,) task position, rate, acceleration (m,
  rad for a platform's ``phi``); ``qa, dqa`` (n,) actuated coordinates -- the
  *encoder readings*, ``qa_i = theta_i + offset_i`` wrapped to (-pi, pi] for a revolute
  actuator, a length [m] for a slider or leg; ``tau`` (n,) [N m or N]; ``S`` (n, m) with
  ``dqa = S dqe``; ``Me, Ce`` (m, m) in ``Me ddqe + Ce dqe + g + S^T f_a = S^T tau``.
* Reach: a kernel that evaluates a configuration returns the index of the first chain
  that cannot reach it (``bad``, ``chain``; -1 when all do) rather than raising, and
  fills what it could not compute with NaN; the Python methods of the mechanism turn
  that into the error naming the chain.
* ``*_into`` kernels write into the caller's buffers (preallocated once per run) and
  allocate nothing; the others return fresh arrays.
* Statuses of the iterative kernels: 0 converged, 1 the readings do not assemble, 2 not
  converged (forward kinematics); see each kernel.
"""

from __future__ import annotations

from types import ModuleType

from ...errors import ParameterError
from . import actuators, platform, point

#: The kernel set of each machine class, by the mechanism's ``task``.
KERNEL_SETS: dict[str, ModuleType] = {"point": point, "platform": platform}


def kernel_set(task: str) -> ModuleType:
    """The kernel module of the machine class ``task`` (``"point"`` or ``"platform"``):
    :mod:`.point` or :mod:`.platform` (what ``mechanism.kernels`` is)."""
    if task not in KERNEL_SETS:
        raise ParameterError("task", task, f"must be one of {', '.join(KERNEL_SETS)}")
    return KERNEL_SETS[task]


__all__ = ["KERNEL_SETS", "actuators", "kernel_set", "platform", "point"]
