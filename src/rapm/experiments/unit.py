"""The unit of work of every batch and executor: one experiment run to its metrics.

:func:`run_one` is a plain, picklable function of a picklable
:class:`~.run.Experiment`, so threads, processes, Dask and Ray workers run it alike
(:mod:`.batch`, :mod:`.executors`). :class:`_Setup` caches, per batch or per worker
process, what runs share (nominal models, a prototype controller per configuration).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence

from ..control.registry import make_controller
from ..mechanism import Mechanism, load_mechanism
from ..simulation.lockstep import simulate_lockstep
from ..simulation.result import RunResult, metrics
from ..trajectories import check_trajectory
from .run import Experiment, finish, make_plant, plant_options, simulate_built


class _Setup:
    """Per-batch cache of what runs share: nominal models, checked trajectories and a
    prototype controller per configuration (its reference table); each run gets its own
    controller (``prototype.clone()``), plant and wrappers.

    Mirrors :func:`.run.build`; the tests check a batch run equals :func:`.run.run`.
    """

    def __init__(self):
        self._lock = threading.Lock()
        self._models: dict[str, Mechanism] = {}
        self._controllers: dict = {}

    def model(self, name: str) -> Mechanism:
        with self._lock:
            if name not in self._models:
                self._models[name] = load_mechanism(name, task="any")
            return self._models[name]

    def controller(self, exp: Experiment, nominal: Mechanism):
        key = (
            exp.model or exp.mechanism,
            exp.trajectory,
            exp.sample_time,
            exp.controller,
            repr(sorted(exp.controller_options.items())),
        )
        with self._lock:
            proto = self._controllers.get(key)
        if proto is None:
            check_trajectory(nominal, exp.trajectory, exp.sample_time)
            proto = make_controller(
                exp.controller, nominal, exp.trajectory, exp.sample_time, **exp.controller_options
            )
            with self._lock:
                self._controllers[key] = proto
            return proto if not hasattr(proto, "clone") else proto.clone()
        if hasattr(proto, "clone"):
            return proto.clone()
        return make_controller(
            exp.controller, nominal, exp.trajectory, exp.sample_time, **exp.controller_options
        )

    def build(self, exp: Experiment):
        """``(nominal model, plant, controller)`` of ``exp``, wrapped as its scenario says."""
        nominal = self.model(exp.model or exp.mechanism)
        ctl = exp.scenario.wrap_controller(self.controller(exp, nominal))
        true = exp.scenario.true_mechanism(self.model(exp.mechanism), exp.seed)
        plant = exp.scenario.wrap_plant(
            make_plant(exp.plant, true, **plant_options(exp)), seed=exp.seed
        )
        return nominal, plant, ctl

    def run(self, exp: Experiment) -> RunResult:
        nominal, plant, ctl = self.build(exp)
        return finish(exp, simulate_built(exp, nominal, plant, ctl))

    def run_lanes(self, exps: list[Experiment]) -> list[RunResult]:
        """The runs of ``exps``, which share a :func:`lane_key`, through one lock-step
        call (:func:`rapm.simulation.lockstep.simulate_lockstep`; runs it cannot take
        run alone inside it): each result equals :meth:`run` of its experiment."""
        built = [self.build(e) for e in exps]
        e0 = exps[0]
        results = simulate_lockstep(
            [b[1] for b in built],
            [b[2] for b in built],
            e0.trajectory,
            built[0][0],
            e0.sample_time,
            e0.duration,
            e0.max_task_error,
        )
        return [finish(e, r) for e, r in zip(exps, results, strict=True)]


#: Lanes per lock-step call in a batch (docs/performance.md, "Lock-step batches").
LANE_WIDTH = 16


def lane_key(exp: Experiment):
    """What experiments must share to run as lanes of one lock-step call: the nominal
    model, the path, its sample grid and the divergence bound (the law, the plant's
    integrator and the delay are grouped again inside the call); None for an experiment
    that runs alone (the Python engine, a plant other than the rigid one)."""
    if exp.engine != "fast" or exp.plant != "rigid":
        return None
    return (
        exp.model or exp.mechanism,
        exp.trajectory,
        exp.sample_time,
        exp.duration,
        exp.max_task_error,
    )


def lane_groups(exps: Sequence[Experiment], width: int) -> list[list[int]]:
    """The indices of ``exps`` as groups of at most ``width`` experiments sharing a
    :func:`lane_key`, in order of their first member (an experiment without a key is a
    group of its own)."""
    open_groups: dict = {}
    out: list[list[int]] = []
    for i, e in enumerate(exps):
        key = lane_key(e)
        if key is None or width <= 1:
            out.append([i])
            continue
        g = open_groups.get(key)
        if g is None or len(g) >= width:
            g = open_groups[key] = []
            out.append(g)
        g.append(i)
    return out


def _summarise(r: RunResult, exp: Experiment, index, keep_series, model_P, after) -> dict:
    m = {"index": index, "seed": exp.seed, **metrics(r, model_P, after=after)}
    if keep_series:
        m["result"] = r
    return m


#: The cache of a worker process (``backend="processes"``, cluster workers).
_PROCESS_SETUP = _Setup()


def run_one(
    exp: Experiment,
    index: int = 0,
    keep_series: bool = False,
    internal_torque: bool = False,
    after: float = 0.0,
    setup: _Setup | None = None,
) -> dict:
    """One run's metrics dict (the unit of work of :func:`run_batch`, picklable)."""
    setup = _PROCESS_SETUP if setup is None else setup
    r = setup.run(exp)
    P = _table_P(setup.model(exp.model or exp.mechanism)) if internal_torque else None
    return _summarise(r, exp, index, keep_series, P, after)


def run_lanes(
    exps: Sequence[Experiment],
    indices: Sequence[int],
    keep_series: bool = False,
    internal_torque: bool = False,
    after: float = 0.0,
    setup: _Setup | None = None,
) -> list[dict]:
    """The metrics dicts of ``exps`` (one :func:`lane_key`; ``indices`` their indices in
    the batch), run as lanes of one lock-step call: each equals :func:`run_one` of its
    experiment. One experiment runs through :func:`run_one`."""
    setup = _PROCESS_SETUP if setup is None else setup
    if len(exps) == 1 or lane_key(exps[0]) is None:
        return [
            run_one(e, i, keep_series, internal_torque, after, setup)
            for e, i in zip(exps, indices, strict=True)
        ]
    results = setup.run_lanes(list(exps))
    e0 = exps[0]
    P = _table_P(setup.model(e0.model or e0.mechanism)) if internal_torque else None
    return [
        _summarise(r, e, i, keep_series, P, after)
        for r, e, i in zip(results, exps, indices, strict=True)
    ]


def _table_P(model):
    """The point machine's packed parameters for the internal-torque metric (None for a
    platform: that metric is the point machine's so far)."""
    return model.P if getattr(model, "task", "point") == "point" else None
