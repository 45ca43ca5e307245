"""The unit of work of every batch and executor: one experiment run to its metrics.

:func:`run_one` is a plain, picklable function of a picklable
:class:`~.run.Experiment`, so threads, processes, Dask and Ray workers run it alike
(:mod:`.batch`, :mod:`.executors`). :class:`_Setup` caches, per batch or per worker
process, what runs share (nominal models, a prototype controller per configuration).
"""

from __future__ import annotations

import threading

from ..control.registry import make_controller
from ..mechanism import Mechanism, load_mechanism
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
                self._models[name] = load_mechanism(name)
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

    def run(self, exp: Experiment) -> RunResult:
        nominal = self.model(exp.model or exp.mechanism)
        ctl = exp.scenario.wrap_controller(self.controller(exp, nominal))
        true = exp.scenario.true_mechanism(self.model(exp.mechanism), exp.seed)
        plant = exp.scenario.wrap_plant(make_plant(exp.plant, true, **plant_options(exp)))
        return finish(exp, simulate_built(exp, nominal, plant, ctl))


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
    P = setup.model(exp.model or exp.mechanism).P if internal_torque else None
    return _summarise(r, exp, index, keep_series, P, after)
