"""The desired trajectory on the controller's sample grid, with the nominal joint
references every encoder law reads."""

from __future__ import annotations

import math

import numpy as np

from ..kinematics.parallel import joint_reference
from ..mechanism import Mechanism
from ..trajectories import Trajectory


def reference_table(qe, dqe, ddqe, qa, dqa) -> np.ndarray:
    """Reference rows packed as ``[qe_d, dqe_d, ddqe_d, qa_d, dqa_d]`` (N, 3 m + 2 n)."""
    return np.ascontiguousarray(np.hstack([qe, dqe, ddqe, qa, dqa]), dtype=float)


class Reference:
    """``qe_d, dqe_d, ddqe_d`` (N, m) on the grid ``t_k = k T_s`` and the nominal model's
    ``qa_d = IK(qe_d)``, ``dqa_d = S(qe_d) dqe_d`` (N, n), for ``k = 0 ..
    ceil(duration / T_s) + 1``; :meth:`extend` adds rows past the trajectory's end.

    Raises :class:`~rapm.errors.WorkspaceError` naming the chain if a desired point is
    out of the nominal model's reach.
    """

    def __init__(self, model: Mechanism, trajectory: Trajectory, sample_time: float):
        self.model = model
        self.trajectory = trajectory
        self.sample_time = float(sample_time)
        self._build(math.ceil(trajectory.duration / sample_time) + 2)

    def _build(self, steps: int) -> None:
        t = np.arange(steps) * self.sample_time
        self.qe, self.dqe, self.ddqe = (
            np.ascontiguousarray(a) for a in self.trajectory.evaluate(t)
        )
        self.qa, self.dqa, bad = joint_reference(self.model.P, self.qe, self.dqe)
        if bad >= 0:
            self.model.inverse_kinematics(self.qe[bad])  # raises WorkspaceError naming the chain
        self.table = reference_table(self.qe, self.dqe, self.ddqe, self.qa, self.dqa)

    def __len__(self) -> int:
        return len(self.table)

    def extend(self, steps: int) -> bool:
        """Make the table cover samples ``0 .. steps - 1``; True if it grew."""
        if steps <= len(self.table):
            return False
        self._build(max(steps, 2 * len(self.table)))
        return True

    def at(self, k: int):
        """``(qe_d, dqe_d, ddqe_d, qa_d, dqa_d)`` at sample ``k``."""
        self.extend(k + 1)
        return self.qe[k], self.dqe[k], self.ddqe[k], self.qa[k], self.dqa[k]
