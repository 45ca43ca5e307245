"""Exceptions raised by rapm.

Every error a user can cause (a bad file, an argument out of range, a point the
machine cannot reach) derives from :class:`RapmError`, so the command-line
interface can turn it into one clear message and a non-zero exit status.
"""

from __future__ import annotations


class RapmError(Exception):
    """Base class of every error rapm raises on purpose."""


class ParameterError(RapmError, ValueError):
    """A parameter is missing, has the wrong type or lies outside its range.

    ``field`` names the offending field, e.g. ``"chain[2].active_mass"``.
    """

    def __init__(self, field: str, value: object, allowed: str):
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {value!r}: {allowed}")


class MechanismFileError(RapmError, ValueError):
    """A mechanism (or experiment) file cannot be read or is invalid."""

    def __init__(self, path: str, message: str):
        self.path = str(path)
        super().__init__(f"{path}: {message}")


class WorkspaceError(RapmError, ValueError):
    """A task-space point lies outside the reach of at least one chain."""

    def __init__(self, message: str, chain: int | None = None):
        self.chain = chain
        super().__init__(message)


class SingularityError(RapmError, ValueError):
    """A configuration is at (or too close to) a singularity."""

    def __init__(self, message: str, chain: int | None = None):
        self.chain = chain
        super().__init__(message)


class MechanismCheckError(RapmError, AssertionError):
    """A physics identity checked by :func:`rapm.check_mechanism` failed."""

    def __init__(self, identity: str, detail: str):
        self.identity = identity
        super().__init__(f"identity '{identity}' failed: {detail}")


class TrajectoryError(RapmError, ValueError):
    """A desired trajectory leaves the workspace or comes too close to a singularity."""

    def __init__(self, message: str, time: float | None = None, chain: int | None = None):
        self.time = time
        self.chain = chain
        super().__init__(message)
