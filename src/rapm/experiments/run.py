"""One experiment = mechanism + trajectory + controller + scenario + plant + seed.

:class:`Experiment` is the frozen record of every setting; :func:`run` builds the
nominal model, draws the true plant from the scenario and seed, wraps plant and
controller, checks the trajectory, and runs the sampled-data loop.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from ..control.registry import check_model, make_controller
from ..errors import MechanismFileError, ParameterError, RapmError
from ..faults.detect import thresholds_from_dict
from ..faults.records import check_chains, fault_from_dict
from ..mechanism import Mechanism, load_mechanism
from ..simulation.compliant import COMPLIANT_RK4_SUBSTEPS, CompliantPlant, is_compliant
from ..simulation.integrators import INTEGRATORS
from ..simulation.loop import DEFAULT_MAX_TASK_ERROR, simulate
from ..simulation.result import RunResult
from ..simulation.rigid import DEFAULT_INTEGRATOR, INTEGRATOR_SUBSTEPS, RigidPlant
from ..simulation.scenario import Scenario, from_spec
from ..trajectories import Trajectory, check_trajectory, from_dict, paper_circle
from .budget import check_experiment_work
from .schema import read_experiment_file

#: ``plant``: ``"rigid"`` is rapm's own plant (:class:`RigidPlant`, or the
#: :class:`CompliantPlant` when the mechanism has a transmission, a ``gear_stiffness``);
#: ``"compliant"`` the same plant, demanding a compliant mechanism (what a compliant run
#: records, so its settings read back as the plant it ran); ``"mujoco"`` MuJoCo's.
PLANTS = ("rigid", "compliant", "mujoco")

#: Loop engines (:func:`rapm.simulation.loop.simulate`): ``"fast"`` compiles the loop end
#: to end where the plant and the law supply kernels, else runs it interpreted;
#: ``"python"`` always runs the same loop interpreted (the reference path).
ENGINES = ("fast", "python")


def make_plant(kind: str, true_mechanism: Mechanism, **options):
    """A plant of ``kind`` (one of :data:`PLANTS`) of the true mechanism."""
    if kind in ("rigid", "compliant"):
        if is_compliant(true_mechanism):  # a gear_stiffness in the mechanism file
            return CompliantPlant(true_mechanism, **options)
        if kind == "compliant":
            raise ParameterError(
                "experiment.plant",
                kind,
                "the mechanism has no compliant transmission (no chain sets gear_stiffness): "
                "use plant = 'rigid'",
            )
        return RigidPlant(true_mechanism, **options)
    if kind == "mujoco":
        if is_compliant(true_mechanism):
            raise ParameterError(
                "experiment.plant",
                kind,
                "the MuJoCo plant does not drive compliant transmissions (gear_stiffness) "
                "yet: use plant = 'rigid' (the compliant plant) for this mechanism",
            )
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
    substeps: int | None = None  # the plant integrator's steps per sample; None: its default
    max_task_error: float = DEFAULT_MAX_TASK_ERROR
    model: str | None = None  # the controllers' model file, if not the mechanism itself
    engine: str = "fast"  # "fast" (compiled loop where it applies) or "python"
    integrator: str = DEFAULT_INTEGRATOR  # the rigid plant's (simulation.integrators.INTEGRATORS)

    def __post_init__(self):
        if self.plant not in PLANTS:
            raise ParameterError("experiment.plant", self.plant, f"must be one of {PLANTS}")
        if self.engine not in ENGINES:
            raise ParameterError("experiment.engine", self.engine, f"must be one of {ENGINES}")
        if not isinstance(self.integrator, str) or self.integrator not in INTEGRATORS:
            raise ParameterError(
                "experiment.integrator", self.integrator, f"must be one of {tuple(INTEGRATORS)}"
            )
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
            not isinstance(self.duration, bool)
            and isinstance(self.duration, (int, float))
            and math.isfinite(self.duration)
            and self.duration > 0
        ):
            raise ParameterError("experiment.duration", self.duration, "must be > 0 [s]")
        T = self.duration if self.duration is not None else self.trajectory.duration
        if st > T:
            raise ParameterError(
                "experiment.sample_time",
                st,
                f"must not exceed the duration {T:g} s (a run needs at least one sample period)",
            )
        mte = self.max_task_error
        if (
            isinstance(mte, bool)
            or not isinstance(mte, (int, float))
            or not (math.isfinite(mte) and mte > 0)
        ):
            raise ParameterError(
                "experiment.max_task_error", mte, "must be a finite number > 0 [m]"
            )
        for name in ("mechanism", "model"):
            v = getattr(self, name)
            if not (v is None and name == "model") and not (isinstance(v, str) and v.strip()):
                raise ParameterError(
                    f"experiment.{name}", v, "must be a preset name or a path (a string)"
                )
        if self.substeps is not None and (
            isinstance(self.substeps, bool)
            or not isinstance(self.substeps, int)
            or not (1 <= self.substeps <= 10000)
        ):
            raise ParameterError(
                "experiment.substeps", self.substeps, "must be an integer in [1, 10000]"
            )

    @property
    def steps_per_sample(self) -> int:
        """The plant integrator's steps (or first trial steps, for the error-controlled
        ones) per controller sample that the run actually takes (:func:`plant_used`)."""
        return plant_used(self)[2]

    def settings(self) -> dict:
        """Every setting, with ``plant``, ``integrator`` and ``substeps`` as the plant
        built for this experiment runs them (:func:`plant_used`): ``"compliant"`` for a
        mechanism with a transmission, MuJoCo's own integrator and steps for ``"mujoco"``."""
        plant, integrator, substeps = plant_used(self)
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
            "plant": plant,
            "substeps": substeps,
            "max_task_error": self.max_task_error,
            "engine": self.engine,
            "integrator": integrator,
        }


@functools.lru_cache(maxsize=64)
def _mechanism_is_compliant(name: str, stamp: int | None) -> bool:
    """Whether the mechanism ``name`` has a compliant transmission (``stamp``: the file's
    modification time, so an edited file is read again)."""
    return is_compliant(load_mechanism(name, task="any"))


def plant_used(exp: Experiment) -> tuple[str, str, int]:
    """``(plant, integrator, substeps)`` that :func:`build` gives ``exp``: ``plant`` is
    ``"compliant"`` when ``plant`` is rapm's own and the mechanism has a transmission;
    ``substeps`` is ``exp.substeps`` or the default of the plant that runs
    (:data:`~rapm.simulation.rigid.INTEGRATOR_SUBSTEPS` for the rigid plant,
    :data:`~rapm.simulation.compliant.COMPLIANT_RK4_SUBSTEPS` for the compliant RK4, one
    first trial step for bs3); for ``"mujoco"`` (which takes no integrator options) MuJoCo's
    integrator (``"mujoco:RK4"``) and its steps per sample at the default
    :class:`~rapm.mujoco.mjcf_base.MjcfOptions` timestep. A mechanism that does not load
    counts as rigid here (:func:`build` reports it)."""
    if exp.plant == "mujoco":
        from ..mujoco.mjcf_base import MjcfOptions  # data only: no mujoco import

        o = MjcfOptions()
        return "mujoco", f"mujoco:{o.integrator}", max(1, round(exp.sample_time / o.timestep))
    path = Path(exp.mechanism)
    try:
        stamp = path.stat().st_mtime_ns if path.suffix == ".toml" else None
        compliant = _mechanism_is_compliant(exp.mechanism, stamp)
    except (OSError, RapmError, ValueError):
        compliant = exp.plant == "compliant"
    if compliant:
        default = COMPLIANT_RK4_SUBSTEPS if exp.integrator == "rk4" else 1
        return "compliant", exp.integrator, exp.substeps or default
    return exp.plant, exp.integrator, exp.substeps or INTEGRATOR_SUBSTEPS[exp.integrator]


def plant_options(exp: Experiment) -> dict:
    """The plant's options of ``exp`` (the rigid plant's integrator and substeps;
    ``substeps`` None: the plant's default for its integrator)."""
    if exp.plant in ("rigid", "compliant"):
        return {"substeps": exp.substeps, "integrator": exp.integrator}
    return {}


def build(exp: Experiment, model: Mechanism | None = None):
    """``(model, plant, controller)`` for ``exp``, wrapped as its scenario says."""
    if model is not None:
        check_model(model)
    if not isinstance(exp, Experiment):
        raise ParameterError("exp", type(exp).__name__, "must be a rapm Experiment")
    nominal = model if model is not None else load_mechanism(exp.model or exp.mechanism, task="any")
    check_trajectory(nominal, exp.trajectory, exp.sample_time)
    true = exp.scenario.true_mechanism(load_mechanism(exp.mechanism, task="any"), exp.seed)
    plant = exp.scenario.wrap_plant(
        make_plant(exp.plant, true, **plant_options(exp)), seed=exp.seed
    )
    ctl = make_controller(
        exp.controller, nominal, exp.trajectory, exp.sample_time, **exp.controller_options
    )
    return nominal, plant, exp.scenario.wrap_controller(ctl)


def run(exp: Experiment, model: Mechanism | None = None, progress=None) -> RunResult:
    """Run ``exp``; the result's ``settings`` record the whole experiment."""
    nominal, plant, ctl = build(exp, model)
    return finish(exp, simulate_built(exp, nominal, plant, ctl, progress))


def simulate_built(exp: Experiment, nominal, plant, ctl, progress=None) -> RunResult:
    """The closed loop of ``exp`` on objects already built (:func:`build`)."""
    return simulate(
        plant,
        ctl,
        exp.trajectory,
        nominal,
        exp.sample_time,
        exp.duration,
        exp.max_task_error,
        progress=progress,
        compiled=exp.engine == "fast",
    )


def finish(exp: Experiment, r: RunResult) -> RunResult:
    """``r`` with the whole experiment recorded in its settings."""
    r.settings = {"experiment": exp.settings(), "controller": r.settings}
    return r


def load_experiment(path: str | Path) -> Experiment:
    """Read an experiment file: ``[experiment]``, ``[trajectory]``, ``[controller]`` and
    any ``[[fault]]`` tables (:func:`rapm.faults.fault_from_dict`; they and
    ``[experiment] fault_tolerance`` go into the scenario)."""
    path = Path(path)
    e, traj_table, c_table, fault_tables = read_experiment_file(path)
    data = {"controller": c_table} if c_table is not None else {}
    if traj_table is not None:
        data["trajectory"] = traj_table
    data["fault"] = fault_tables
    try:
        traj = from_dict(data["trajectory"]) if "trajectory" in data else paper_circle()
        c = data.get("controller", {"kind": "apd"})
        if not isinstance(c, dict):
            raise ParameterError(
                "controller", c, "must be a table: [controller] with kind = ... and parameters"
            )
        c = dict(c)
        kind = c.pop("kind", None)
        if kind is None:
            raise ParameterError(
                "controller.kind", None, "is required (a built-in name, or 'package.module:Class')"
            )
        if "scenario" in e:
            e["scenario"] = from_spec(e["scenario"])
        faults = data.get("fault", [])
        if not isinstance(faults, list):
            raise ParameterError("fault", faults, "must be an array of tables [[fault]]")
        for j, f in enumerate(faults):  # a fault hits a chain the file names
            if isinstance(f, dict) and "chain" not in f:
                raise ParameterError(
                    f"fault[{j}].chain", None, "is required: the 1-based chain the fault hits"
                )
        faults = tuple(fault_from_dict(f, f"fault[{j}]") for j, f in enumerate(faults))
        check_chains(faults, load_mechanism(e.get("mechanism", "shang2009"), task="any").n)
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
        T = exp.duration if exp.duration is not None else traj.duration
        for j, f in enumerate(faults):
            if f.start >= T:
                raise ParameterError(
                    f"fault[{j}].start",
                    f.start,
                    f"must be < the run's duration {T:g} s (the fault would never happen)",
                )
        if exp.duration is not None and exp.duration > traj.duration + 1e-12:
            # the trajectory is checked (and defined) only over its own duration
            raise ParameterError(
                "experiment.duration",
                exp.duration,
                f"must be <= trajectory.duration = {traj.duration:g} s (the trajectory is "
                "defined and checked over its own duration; set [trajectory] duration, or "
                "leave [experiment] duration out to use the trajectory's)",
            )
        check_experiment_work(exp)  # before the trajectory check, which evaluates it
        # the trajectory first: its error names the first bad instant
        nominal = load_mechanism(exp.model or exp.mechanism, task="any")
        check_trajectory(nominal, traj, exp.sample_time)
        make_controller(kind, nominal, traj, exp.sample_time, **c)
    except RapmError as exc:
        if isinstance(exc, MechanismFileError) and exc.path == str(path):
            raise
        raise MechanismFileError(str(path), str(exc)) from None
    return exp
