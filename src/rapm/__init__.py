"""rapm: model, simulate, identify and control redundantly actuated parallel manipulators."""

from . import _interrupts

if _interrupts.is_cli_process():  # the `rapm` command: a signal while importing exits cleanly
    _interrupts.install_early()

from .errors import (
    MechanismCheckError,
    MechanismFileError,
    ParameterError,
    RapmError,
    SingularityError,
    TrajectoryError,
    WorkspaceError,
)
from .mechanism import ForwardKinematicsSolution, Mechanism, load_mechanism
from .model import ChainParameters, MechanismParameters, preset_names, preset_path

__version__ = "0.1.0"

__all__ = [
    "ChainParameters",
    "ForwardKinematicsSolution",
    "Mechanism",
    "MechanismCheckError",
    "MechanismFileError",
    "MechanismParameters",
    "ParameterError",
    "RapmError",
    "SingularityError",
    "TrajectoryError",
    "WorkspaceError",
    "__version__",
    "check_mechanism",
    "load_mechanism",
    "preset_names",
    "preset_path",
]


def check_mechanism(m, **kwargs):
    """Run the physics identities on ``m``; see :func:`rapm.check.check_mechanism`."""
    from .check import check_mechanism as _check

    return _check(m, **kwargs)
