"""Exceptions raised by rapm.

Every error a user can cause (a bad file, an argument out of range, a point the
machine cannot reach) derives from :class:`RapmError`, so the command-line
interface can turn it into one clear message and a non-zero exit status.
"""

from __future__ import annotations


class RapmError(Exception):
    """Base class of every error rapm raises on purpose."""


def short_repr(value: object, limit: int = 120) -> str:
    """A one-line ``repr`` of ``value`` (arrays as lists), cut to about ``limit`` characters."""
    tolist = getattr(value, "tolist", None)
    try:
        text = repr(tolist() if callable(tolist) else value)
    except Exception:  # pragma: no cover - a repr that fails
        text = f"<{type(value).__name__}>"
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


class ParameterError(RapmError, ValueError):
    """A parameter is missing, has the wrong type or lies outside its range.

    ``field`` names the offending field, e.g. ``"chain[2].active_mass"``.
    """

    def __init__(self, field: str, value: object, allowed: str):
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {short_repr(value)}: {allowed}")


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


class InputFileError(RapmError, ValueError):
    """An input file is missing, is not a regular file, or is not readable text.

    The message is one line: ``"<path>: <what is wrong>"``.
    """

    def __init__(self, path: str, message: str):
        self.path = str(path)
        super().__init__(f"{path}: {message}")


class OutputPathError(RapmError, ValueError):
    """An output path (``--out``, ``-o``, ``--json``) cannot receive the results.

    Raised before any computation, naming the option, the path and the reason.
    """

    def __init__(self, field: str, path: object, message: str):
        self.field = field
        self.path = path
        super().__init__(f"{field} = {short_repr(path)}: {message}")


class OutputBusyError(OutputPathError):
    """Another live rapm process is writing the same result folder (``pid`` is its id)."""

    def __init__(self, field: str, path: object, pid: int | None):
        self.pid = pid
        who = f"process {pid}" if pid else "another process"
        super().__init__(
            field, path, f"is being written by {who}; wait for it or choose another folder"
        )


class WorkLimitError(RapmError, ValueError):
    """The work a command would do (estimated from its arguments) exceeds a stated limit.

    ``estimate`` and ``limit`` are in the unit of ``quantity`` (seconds or bytes).
    """

    def __init__(self, field: str, value: object, quantity: str, estimate, limit, how: str):
        self.field = field
        self.value = value
        self.quantity = quantity
        self.estimate = estimate
        self.limit = limit
        super().__init__(
            f"{field} = {short_repr(value)}: the estimated {quantity} {estimate} exceeds the limit "
            f"{limit}; {how}"
        )
