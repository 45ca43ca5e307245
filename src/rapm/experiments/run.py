"""One experiment = mechanism + trajectory + controller + scenario + plant + seed.

:class:`Experiment` is the frozen record of every setting; :func:`run` builds the
nominal model, draws the true plant from the scenario and seed, wraps plant and
controller, checks the trajectory, and runs the sampled-data loop.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

from ..control.factory import make_controller
from ..errors import MechanismFileError, ParameterError, RapmError
from ..faults.detect import thresholds_from_dict
from ..faults.records import check_chains, fault_from_dict
from ..mechanism import Mechanism, load_mechanism
from ..simulation.loop import DEFAULT_MAX_TASK_ERROR, simulate
from ..simulation.result import RunResult
from ..simulation.rigid import DEFAULT_SUBSTEPS, RigidPlant
from ..simulation.scenario import Scenario, from_spec
from ..trajectories import Trajectory, check_trajectory, from_dict, paper_circle

PLANTS = ("rigid", "mujoco")

#: Loop engines: ``"fast"`` the compiled loop (:mod:`rapm.simulation.fast_loop`) where it
#: applies (rigid plant, known controller and wrappers), else the Python loop;
#: ``"python"`` always the Python loop (:func:`rapm.simulation.loop.simulate`).
ENGINES = ("fast", "python")


def make_plant(kind: str, true_mechanism: Mechanism, **options):
    """A plant of ``kind`` (``"rigid"`` or ``"mujoco"``) of the true mechanism."""
    if kind == "rigid":
        return RigidPlant(true_mechanism, **options)
    if kind == "mujoco":
        from ..mujoco import MujocoPlant  # raises a RapmError naming the extra if missing

        return MujocoPlant(true_mechanism, **options)
    raise ParameterError("plant", kind, f"must be one of {PLANTS}")


@dataclass(frozen=True)
class Experiment:
    """Every setting of one closed-loop run."""

    mechanism: str = "shang2009"
    trajectory: Trajectory = field(default_factory=paper_circle)
    controller: str = "apd"
    controller_options: dict = field(default_factory=dict)
    scenario: Scenario = field(default_factory=Scenario)
    seed: int = 0
    sample_time: float = 0.002
    duration: float | None = None
    plant: str = "rigid"
    substeps: int = DEFAULT_SUBSTEPS
    max_task_error: float = DEFAULT_MAX_TASK_ERROR
    model: str | None = None  # the controllers' model file, if not the mechanism itself
    engine: str = "fast"  # "fast" (compiled loop where it applies) or "python"

    def __post_init__(self):
        if self.plant not in PLANTS:
            raise ParameterError("experiment.plant", self.plant, f"must be one of {PLANTS}")
        if self.engine not in ENGINES:
            raise ParameterError("experiment.engine", self.engine, f"must be one of {ENGINES}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError("experiment.seed", self.seed, "must be an integer >= 0")
        st = self.sample_time
        if (
            isinstance(st, bool)
            or not isinstance(st, (int, float))
            or not (math.isfinite(st) and 0 < st <= 0.1)
        ):
            raise ParameterError("experiment.sample_time", st, "must be a number in (0, 0.1] [s]")
        if self.duration is not None and not (
            isinstance(self.duration, (int, float))
            and math.isfinite(self.duration)
            and self.duration > 0
        ):
            raise ParameterError("experiment.duration", self.duration, "must be > 0 [s]")
        if (
            isinstance(self.substeps, bool)
            or not isinstance(self.substeps, int)
            or not (1 <= self.substeps <= 10000)
        ):
            raise ParameterError(
                "experiment.substeps", self.substeps, "must be an integer in [1, 10000]"
            )

    def settings(self) -> dict:
        return {
            "mechanism": self.mechanism,
            "model": self.model or self.mechanism,
            "trajectory": self.trajectory.settings(),
            "controller": self.controller,
            "controller_options": dict(self.controller_options),
            "scenario": self.scenario.settings(),
            "seed": self.seed,
            "sample_time": self.sample_time,
            "duration": self.duration or self.trajectory.duration,
            "plant": self.plant,
            "substeps": self.substeps,
            "max_task_error": self.max_task_error,
            "engine": self.engine,
        }


def build(exp: Experiment, model: Mechanism | None = None):
    """``(model, plant, controller)`` for ``exp``, wrapped as its scenario says."""
    nominal = model if model is not None else load_mechanism(exp.model or exp.mechanism)
    check_trajectory(nominal, exp.trajectory, exp.sample_time)
    true = exp.scenario.true_mechanism(load_mechanism(exp.mechanism), exp.seed)
    options = {"substeps": exp.substeps} if exp.plant == "rigid" else {}
    plant = exp.scenario.wrap_plant(make_plant(exp.plant, true, **options))
    ctl = make_controller(
        exp.controller, nominal, exp.trajectory, exp.sample_time, **exp.controller_options
    )
    return nominal, plant, exp.scenario.wrap_controller(ctl)


def run(exp: Experiment, model: Mechanism | None = None, progress=None) -> RunResult:
    """Run ``exp``; the result's ``settings`` record the whole experiment."""
    nominal, plant, ctl = build(exp, model)
    loop = simulate
    if exp.engine == "fast":
        from ..simulation.fast_loop import Unsupported, simulate_fast, unwrap

        try:
            unwrap(plant, ctl)
            loop = simulate_fast
        except Unsupported:
            pass
    r = loop(
        plant,
        ctl,
        exp.trajectory,
        nominal,
        exp.sample_time,
        exp.duration,
        exp.max_task_error,
        progress=progress,
    )
    r.settings = {"experiment": exp.settings(), "controller": r.settings}
    return r


EXPERIMENT_KEYS = (
    "mechanism",
    "model",
    "duration",
    "sample_time",
    "scenario",
    "seed",
    "plant",
    "substeps",
    "max_task_error",
    "engine",
    "fault_tolerance",
    "fault_thresholds",
)


def load_experiment(path: str | Path) -> Experiment:
    """Read an experiment file: ``[experiment]``, ``[trajectory]``, ``[controller]`` and
    any ``[[fault]]`` tables (:func:`rapm.faults.fault_from_dict`; they and
    ``[experiment] fault_tolerance`` go into the scenario)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise MechanismFileError(str(path), "file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise MechanismFileError(str(path), f"not valid TOML: {exc}") from None
    unknown = set(data) - {"experiment", "trajectory", "controller", "fault"}
    if unknown:
        raise MechanismFileError(
            str(path),
            f"unknown table(s) {sorted(unknown)}; allowed: "
            "[experiment], [trajectory], [controller], [[fault]]",
        )
    e = dict(data.get("experiment", {}))
    bad = sorted(set(e) - set(EXPERIMENT_KEYS))
    if bad:
        raise MechanismFileError(
            str(path),
            f"[experiment]: unknown key '{bad[0]}'; allowed: {', '.join(EXPERIMENT_KEYS)}",
        )
    try:
        traj = from_dict(data["trajectory"]) if "trajectory" in data else paper_circle()
        c = dict(data.get("controller", {"kind": "apd"}))
        kind = c.pop("kind", None)
        if kind is None:
            raise ParameterError("controller.kind", None, "is required")
        if "scenario" in e:
            e["scenario"] = from_spec(e["scenario"])
        faults = data.get("fault", [])
        if not isinstance(faults, list):
            raise ParameterError("fault", faults, "must be an array of tables [[fault]]")
        faults = tuple(fault_from_dict(f, f"fault[{j}]") for j, f in enumerate(faults))
        check_chains(faults, load_mechanism(e.get("mechanism", "shang2009")).n)
        tolerance = e.pop("fault_tolerance", "off")
        th = e.pop("fault_thresholds", None)
        if th is not None:
            th = thresholds_from_dict(th)
        if faults or tolerance != "off" or th is not None:
            e["scenario"] = replace(
                e.get("scenario", Scenario()),
                faults=faults,
                fault_tolerance=tolerance,
                fault_thresholds=th,
            )
        exp = Experiment(trajectory=traj, controller=kind, controller_options=c, **e)
        # the trajectory first: its error names the first bad instant
        check_trajectory(load_mechanism(exp.model or exp.mechanism), traj, exp.sample_time)
        make_controller(
            kind, load_mechanism(exp.model or exp.mechanism), traj, exp.sample_time, **c
        )
    except RapmError as exc:
        if isinstance(exc, MechanismFileError):
            raise
        raise MechanismFileError(str(path), str(exc)) from None
    return exp
