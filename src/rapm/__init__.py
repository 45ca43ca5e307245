"""rapm: model, simulate, identify and control redundantly actuated parallel manipulators.

The error classes are imported eagerly (standard library only); everything else on
first access (PEP 562), so that ``import rapm`` -- and ``rapm --help`` -- loads neither
NumPy nor numba nor a compiled kernel.
"""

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

__version__ = "0.1.0"

__all__ = [
    "BaseMechanism",
    "ChainParameters",
    "ForwardKinematicsSolution",
    "Mechanism",
    "MechanismCheckError",
    "MechanismFileError",
    "MechanismParameters",
    "ParameterError",
    "PlatformMechanism",
    "RapmError",
    "SingularityError",
    "TrajectoryError",
    "WorkspaceError",
    "__version__",
    "check_mechanism",
    "load_mechanism",
    "platform_preset_names",
    "preset_names",
    "preset_path",
]

#: Public names imported on first access: name -> submodule.
_LAZY = {
    "ForwardKinematicsSolution": ".mechanism",
    "Mechanism": ".mechanism",
    "BaseMechanism": ".mechanism",
    "PlatformMechanism": ".mechanism",
    "platform_preset_names": ".model.loading",
    "load_mechanism": ".mechanism",
    "ChainParameters": ".model",
    "MechanismParameters": ".model",
    "preset_names": ".model",
    "preset_path": ".model",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))


def check_mechanism(m, **kwargs):
    """Run the physics identities on ``m``; see :func:`rapm.check.check_mechanism`."""
    from .check import check_mechanism as _check

    return _check(m, **kwargs)
