"""An independent plant: the mechanism simulated by MuJoCo (optional extra ``mujoco``).

* :func:`mechanism_to_mjcf` / :func:`compile_mechanism`: the MJCF of any
  :class:`~rapm.Mechanism` (one hinge chain per RR chain, loops closed by site
  ``connect`` equalities, assembled keyframe, one motor per active joint), with the
  closure stiffness, time step and integrator as :class:`MjcfOptions`;
* :class:`MujocoPlant`: the :class:`~rapm.simulation.base.Plant` protocol on it, so
  every controller and scenario runs on it unchanged (of a platform machine it is
  :class:`~rapm.mujoco.plant_platform.PlatformMujocoPlant`, on the export of
  :mod:`.mjcf_platform`);
* :mod:`rapm.mujoco.crossval`: the measurements comparing it with the rigid plant
  (``python -m rapm.mujoco.crossval``).

Importing this package does not import MuJoCo; the functions that need it raise
:class:`MujocoNotInstalledError` (``pip install 'rapm[mujoco]'``) when it is missing.
See docs/mujoco.md.
"""

from .mjcf import assembled_angles, check_assembled, compile_mechanism, mechanism_to_mjcf
from .mjcf_base import (
    INSTALL_HINT,
    MUJOCO_DEFAULT_CLOSURE,
    MjcfOptions,
    MujocoAssemblyError,
    MujocoModelError,
    MujocoNotInstalledError,
    compile_mjcf,
    require_mujoco,
)
from .plant import FRICTION_MODES, MujocoPlant, friction_slope

__all__ = [
    "FRICTION_MODES",
    "INSTALL_HINT",
    "MUJOCO_DEFAULT_CLOSURE",
    "MjcfOptions",
    "MujocoAssemblyError",
    "MujocoModelError",
    "MujocoNotInstalledError",
    "MujocoPlant",
    "assembled_angles",
    "check_assembled",
    "compile_mechanism",
    "compile_mjcf",
    "friction_slope",
    "mechanism_to_mjcf",
    "require_mujoco",
]
