"""The desired trajectory on the controller's sample grid, with the nominal joint
references every encoder law reads."""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from typing import NamedTuple

import numpy as np

from ..mechanism import Mechanism
from ..mechanism.kernels.point import joint_reference
from ..trajectories import Trajectory


def reference_table(qe, dqe, ddqe, qa, dqa) -> np.ndarray:
    """Reference rows packed as ``[qe_d, dqe_d, ddqe_d, qa_d, dqa_d]`` (N, 3 m + 2 n)."""
    return np.ascontiguousarray(np.hstack([qe, dqe, ddqe, qa, dqa]), dtype=float)


class Grid(NamedTuple):
    """A trajectory on the grid ``t_k = k T_s``, ``k = 0 .. len - 1``, with the nominal
    model's joint references (each (N, m) or (N, n)); ``bad`` the first row out of the
    model's reach (-1 if none; rows from there on are NaN)."""

    qe: np.ndarray
    dqe: np.ndarray
    ddqe: np.ndarray
    qa: np.ndarray
    dqa: np.ndarray
    table: np.ndarray
    bad: int


#: How many (model, trajectory, sample time) grids a process keeps.
GRID_CACHE_SIZE = 32
_GRIDS: OrderedDict = OrderedDict()
_GRIDS_LOCK = threading.Lock()


def _grid_key(model: Mechanism, trajectory: Trajectory, sample_time: float):
    try:
        hash(trajectory)
    except TypeError:  # a trajectory that cannot be a key is evaluated every time
        return None
    if getattr(model, "task", "point") == "platform":
        T = np.ascontiguousarray(model.T)
        pose = (T.shape, T.tobytes(), model.pl.tobytes())
        return ("platform", *pose, type(trajectory), trajectory, sample_time)
    P = np.ascontiguousarray(model.P)
    return (P.shape, P.tobytes(), float(model.me), type(trajectory), trajectory, sample_time)


def _compute_grid(model: Mechanism, trajectory: Trajectory, sample_time: float, steps: int):
    t = np.arange(steps) * sample_time
    qe, dqe, ddqe = (np.ascontiguousarray(a) for a in trajectory.evaluate(t))
    if (
        getattr(model, "task", "point") == "platform"
    ):  # IK and S of the platform kernels, row by row
        from ..mechanism.kernels.platform import joint_reference as platform_reference

        qa, dqa, bad = platform_reference(model.T, qe, dqe, model.kernel_work())
    else:
        qa, dqa, bad = joint_reference(model.P, qe, dqe)
    return Grid(qe, dqe, ddqe, qa, dqa, reference_table(qe, dqe, ddqe, qa, dqa), int(bad))


def grid_reference(
    model: Mechanism, trajectory: Trajectory, sample_time: float, steps: int
) -> Grid:
    """The :class:`Grid` of ``trajectory`` over at least ``steps`` samples of
    ``sample_time`` [s] for the nominal ``model``, computed once per process for each
    (model parameters, trajectory, sample time) and shared: the controller's reference
    and the loop's desired path of one run are the same rows, and the runs of a batch
    or a sweep share them. The arrays are shared: read them, never write them.

    A row is a pure function of ``t_k``, so the grid of more samples has the grid of
    fewer as its first rows (the trajectories evaluate elementwise); a trajectory that
    cannot be hashed is evaluated on every call."""
    key = _grid_key(model, trajectory, float(sample_time))
    if key is None:
        return _compute_grid(model, trajectory, float(sample_time), steps)
    with _GRIDS_LOCK:
        hit = _GRIDS.get(key)
        if hit is not None and len(hit.table) >= steps:
            _GRIDS.move_to_end(key)
            return hit
    rows = steps if hit is None else max(steps, 2 * len(hit.table))
    grid = _compute_grid(model, trajectory, float(sample_time), rows)
    with _GRIDS_LOCK:
        _GRIDS[key] = grid
        _GRIDS.move_to_end(key)
        while len(_GRIDS) > GRID_CACHE_SIZE:
            _GRIDS.popitem(last=False)
    return grid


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
        g = grid_reference(self.model, self.trajectory, self.sample_time, steps)
        if 0 <= g.bad < steps:
            self.model.inverse_kinematics(g.qe[g.bad])  # raises WorkspaceError naming the chain
        self.qe, self.dqe, self.ddqe, self.qa, self.dqa = g.qe, g.dqe, g.ddqe, g.qa, g.dqa
        self.table = g.table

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
