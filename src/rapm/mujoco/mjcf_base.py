"""What every MJCF export shares, point machine or platform: the optional dependency,
the errors, the simulation options written into the file, number formatting, and
compiling the text with MuJoCo (:func:`compile_mjcf`). The writers are
:mod:`.mjcf` (point machines) and :mod:`.mjcf_platform` (platforms)."""

from __future__ import annotations

import math
import threading
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

from ..errors import ParameterError, RapmError

#: How to install the optional MuJoCo dependency.
INSTALL_HINT = "pip install 'rapm[mujoco]'"

#: MuJoCo integrators by their MJCF names.
INTEGRATORS = ("Euler", "implicit", "implicitfast", "RK4")

#: Joint friction written into the MJCF: none, or MuJoCo's own damping + frictionloss.
JOINT_FRICTION = ("none", "native")

#: Largest tip separation [m] accepted at the keyframe (the frames are written from
#: closed-form kinematics, so this is round-off).
ASSEMBLY_TOLERANCE = 1e-9

#: Rotational inertia floor [kg m^2] of a body whose given inertia is 0 (MuJoCo needs
#: moving bodies to have positive inertia); negligible next to the links'.
MIN_INERTIA = 1e-12


class MujocoNotInstalledError(RapmError, ImportError):
    """The optional dependency ``mujoco`` is not installed."""

    def __init__(self, detail: str = ""):
        msg = f"MuJoCo is not installed; install the optional extra with: {INSTALL_HINT}"
        super().__init__(msg + (f" ({detail})" if detail else ""))


class MujocoAssemblyError(RapmError, ValueError):
    """The mechanism cannot be assembled at the configuration asked for."""


class MujocoModelError(RapmError, ValueError):
    """MuJoCo rejected a generated model (a bug, or parameters MuJoCo cannot take)."""


def require_mujoco():
    """Import and return the ``mujoco`` module, or raise :class:`MujocoNotInstalledError`."""
    try:
        import mujoco
    except ImportError as exc:
        raise MujocoNotInstalledError(str(exc)) from None
    return mujoco


@dataclass(frozen=True)
class MjcfOptions:
    """Simulation options written into the MJCF.

    ``timestep`` [s]: MuJoCo's step (default 0.2 ms, ten per 2 ms controller sample,
    as the rigid plant's RK4). ``integrator``: one of :data:`INTEGRATORS`; the default
    ``implicitfast`` treats joint damping implicitly (the plant's friction is
    linearised into it, see :mod:`rapm.mujoco.plant`).

    Closure stiffness, the connects' ``solref = (closure_timeconst, closure_dampratio)``
    and ``solimp = closure_solimp``: ``closure_timeconst = None`` (default) is
    ``2 * timestep``, the stiffest MuJoCo accepts (it clamps smaller values), and the
    default ``solimp`` (0.9999, 0.9999, 0.001, 0.5, 2) makes the constraint nearly
    hard; MuJoCo's own defaults (0.02, 1) and (0.9, 0.95, 0.001, 0.5, 2) give a
    compliant loop that internal (antagonistic) torques visibly stretch.

    ``solver_iterations``/``solver_tolerance``: MuJoCo's Newton solver (with equality
    constraints only, it converges in a step or two).
    """

    timestep: float = 2e-4
    integrator: str = "RK4"
    closure_timeconst: float | None = None
    closure_dampratio: float = 1.0
    closure_solimp: tuple[float, ...] = (0.9999, 0.9999, 0.001, 0.5, 2.0)
    solver_iterations: int = 100
    solver_tolerance: float = 1e-12
    gravity: tuple[float, float, float] = field(default=(0.0, 0.0, -9.81))

    def __post_init__(self) -> None:
        if not (math.isfinite(self.timestep) and self.timestep > 0):
            raise ParameterError("timestep", self.timestep, "must be a finite number > 0 [s]")
        if self.integrator not in INTEGRATORS:
            raise ParameterError("integrator", self.integrator, f"must be one of {INTEGRATORS}")
        tc = self.timeconst
        if not (math.isfinite(tc) and tc >= 2 * self.timestep * (1 - 1e-12)):
            raise ParameterError(
                "closure_timeconst",
                self.closure_timeconst,
                f"must be >= 2 * timestep = {2 * self.timestep:g} s (MuJoCo would silently "
                "clamp a smaller time constant)",
            )
        if not (math.isfinite(self.closure_dampratio) and self.closure_dampratio > 0):
            raise ParameterError("closure_dampratio", self.closure_dampratio, "must be > 0")
        si = tuple(float(v) for v in self.closure_solimp)
        if len(si) != 5 or not (0 < si[0] < 1 and 0 < si[1] < 1 and si[2] > 0):
            raise ParameterError(
                "closure_solimp",
                self.closure_solimp,
                "must be (dmin, dmax, width, midpoint, power) with 0 < dmin, dmax < 1, width > 0",
            )
        object.__setattr__(self, "closure_solimp", si)
        if int(self.solver_iterations) < 1:
            raise ParameterError("solver_iterations", self.solver_iterations, "must be >= 1")

    @property
    def timeconst(self) -> float:
        """The closure's ``solref[0]`` [s] actually written."""
        tc = self.closure_timeconst
        return 2.0 * self.timestep if tc is None else float(tc)

    def replace(self, **changes) -> MjcfOptions:
        values = {k: getattr(self, k) for k in self.__dataclass_fields__}
        values.update(changes)
        return MjcfOptions(**values)


#: MuJoCo's own default closure (compliant): solref (0.02, 1), solimp (0.9, 0.95, ...).
MUJOCO_DEFAULT_CLOSURE = {
    "closure_timeconst": 0.02,
    "closure_dampratio": 1.0,
    "closure_solimp": (0.9, 0.95, 0.001, 0.5, 2.0),
}


def _f(v: float) -> str:
    return repr(float(v))  # shortest text that reads back to the same double


def _vec(*vs: float) -> str:
    return " ".join(_f(v) for v in vs)


def _preamble(root, options: MjcfOptions, gravity, qe, **joint_default: str):
    """Write what every exported model opens with under ``root``: the compiler (radians,
    explicit inertias), the option (``options``' time step, integrator and solver;
    ``gravity`` (3,) [m/s^2]), contacts off, a top view, the defaults (``joint_default``
    the joints' extra defaults), and the world body lit above ``qe``'s position; returns
    the world body."""
    ET.SubElement(root, "compiler", angle="radian", inertiafromgeom="false", autolimits="true")
    opt = ET.SubElement(
        root,
        "option",
        timestep=_f(options.timestep),
        integrator=options.integrator,
        gravity=_vec(*gravity),
        solver="Newton",
        iterations=str(int(options.solver_iterations)),
        tolerance=_f(options.solver_tolerance),
        jacobian="dense",
    )
    ET.SubElement(opt, "flag", contact="disable", autoreset="disable")
    vis = ET.SubElement(root, "visual")
    ET.SubElement(vis, "global", azimuth="90", elevation="-89")
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "geom", contype="0", conaffinity="0", group="1")
    ET.SubElement(default, "joint", **joint_default, axis="0 0 1")
    ET.SubElement(default, "site", size="0.006", rgba="1 0.3 0.1 1")
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", pos=_vec(qe[0], qe[1], 2.0), dir="0 0 -1", directional="true")
    return world


def _closing(root, options: MjcfOptions, closures, actuated, qpos, extra=None) -> str:
    """Write what every exported model closes with and return the text: the loop
    closures (``closures``: ``(name, site1, site2)`` point constraints, stiffness from
    ``options``), a motor per actuated joint (``actuated``: joint names, chain order)
    and the ``assembled`` keyframe ``qpos``; ``extra(root)``, if given, writes its own
    sections between the closures and the motors."""
    eq = ET.SubElement(root, "equality")
    solref = _vec(options.timeconst, options.closure_dampratio)
    solimp = _vec(*options.closure_solimp)
    for name, site1, site2 in closures:
        ET.SubElement(
            eq, "connect", name=name, site1=site1, site2=site2, solref=solref, solimp=solimp
        )
    if extra is not None:
        extra(root)
    act = ET.SubElement(root, "actuator")
    for i, j in enumerate(actuated, start=1):
        ET.SubElement(act, "motor", name=f"motor{i}", joint=j, gear="1")
    key = ET.SubElement(root, "keyframe")
    ET.SubElement(key, "key", name="assembled", qpos=_vec(*qpos))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


#: Held while MuJoCo compiles a model and while a plant steps with rapm's process-wide
#: passive-force callback installed (rapm.mujoco.plant_platform): MuJoCo's compiler runs
#: the callback on a model that has no Python object yet, and the bindings then fail the
#: compilation ("Python exception raised"), so a compile in one thread must not overlap
#: a step in another.
CALLBACK_LOCK = threading.RLock()


def compile_mjcf(xml: str):
    """Compile MJCF text to an ``mujoco.MjModel`` (errors become :class:`MujocoModelError`)."""
    mujoco = require_mujoco()
    try:
        with CALLBACK_LOCK:
            return mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise MujocoModelError(f"MuJoCo rejected the generated model: {exc}") from None
