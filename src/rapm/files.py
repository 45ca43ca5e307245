"""Reading input files: one place that refuses what is not a readable file of text.

Every file rapm reads from a user (mechanism and experiment TOML, measurement logs)
goes through :func:`read_text` or :func:`read_bytes`. They refuse, each with one line
naming the file (:class:`rapm.errors.InputFileError`): a missing file, a broken
symbolic link, a symbolic-link loop, a directory, a device, FIFO or socket (reading
``/dev/zero`` would never end), a file larger than ``max_bytes``, an unreadable file,
and for text a file that contains NUL bytes (binary) or is not UTF-8. Standard
library only, so the CLI can use it before the numeric stack is imported.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

from .errors import InputFileError, ParameterError

#: Largest text input (TOML) read, in bytes.
MAX_TEXT_BYTES = 16 * 1024**2
#: Largest binary or log input read, in bytes.
MAX_LOG_BYTES = 2 * 1024**3


def check_input_path(path, field: str = "file") -> Path:
    """``path`` as a :class:`Path` if it names an existing regular file we may read."""
    if path is None or isinstance(path, bool) or not isinstance(path, (str, os.PathLike)):
        raise ParameterError(field, path, "must be a path to a file (a string)")
    text = os.fspath(path)
    if isinstance(text, bytes) or not text.strip():
        raise ParameterError(field, path, "must be a non-empty path to a file")
    if "\x00" in text:
        raise ParameterError(field, path, "must not contain a NUL character")
    p = Path(text)
    try:
        st = os.stat(p)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise InputFileError(text, "symbolic-link loop, not a file") from None
        if exc.errno == errno.ENOENT:
            if os.path.lexists(p):
                raise InputFileError(
                    text, f"broken symbolic link (to {os.readlink(p)!r})"
                ) from None
            raise InputFileError(text, "file not found") from None
        if exc.errno == errno.ENOTDIR:
            raise InputFileError(text, "file not found (a parent is not a folder)") from None
        if exc.errno == errno.ENAMETOOLONG:
            raise InputFileError(text[:80] + "...", "file name too long") from None
        raise InputFileError(text, f"cannot be read: {exc.strerror}") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputFileError(text, "is a folder, expected a file")
    if not stat.S_ISREG(st.st_mode):
        raise InputFileError(text, "is not a regular file (a device, FIFO or socket)")
    return p


def read_bytes(path, field: str = "file", max_bytes: int = MAX_LOG_BYTES) -> bytes:
    """The contents of the regular file ``path``, refusing the cases listed above."""
    p = check_input_path(path, field)
    size = p.stat().st_size
    if size > max_bytes:
        raise InputFileError(str(p), f"is {size} bytes, larger than the {max_bytes} allowed")
    try:
        with open(p, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise InputFileError(str(p), f"cannot be read: {exc.strerror}") from None
    if len(data) > max_bytes:
        raise InputFileError(str(p), f"is larger than the {max_bytes} bytes allowed")
    return data


def read_text(path, field: str = "file", max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of ``path`` (a leading byte-order mark is dropped); refuses a
    binary file (NUL bytes) or one that is not UTF-8, naming the first bad byte."""
    data = read_bytes(path, field, max_bytes)
    where = os.fspath(path)
    nul = data.find(b"\x00")
    if nul >= 0:
        raise InputFileError(where, f"binary file (a NUL byte at offset {nul}), expected text")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise InputFileError(
            where,
            f"not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}, line "
            f"{line}); save the file as UTF-8",
        ) from None
    return text.removeprefix("\ufeff")
