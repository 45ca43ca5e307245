"""Checking output paths before any computation.

Every command that writes calls :func:`check_output_dir` (through
:class:`rapm.results.output.ResultDir`) or :func:`check_output_file` first, so a
path that cannot receive the results is refused in one line before the work starts,
not with a traceback after it. Standard library only.

An output folder holds one result set and is replaced whole by the next run into it
(see :class:`~rapm.results.output.ResultDir`), so it must be new, empty, or a
previous result folder (a ``MANIFEST.json`` written by rapm, or only files that rapm
writes): a folder with other files in it is refused rather than emptied.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

from ..errors import OutputPathError

#: The manifest that marks a complete result set (written last).
MANIFEST = "MANIFEST.json"
#: Files rapm writes into result folders (a folder holding only these, and hidden
#: leftovers of older versions, is a previous result folder).
#: Folders rapm's commands keep inside a result folder (rapm compare's resumable studies).
RESULT_DIRS = frozenset({"studies"})

RESULT_FILES = frozenset(
    {
        MANIFEST,
        "fig3.png",
        "fig4.png",
        "fig5.png",
        "fig6.png",
        "results.npz",
        "metrics.md",
        "metrics.json",
        "stability.png",
        "stability.md",
        "stability.json",
        "sweep.csv",
        "study.jsonl",  # rapm tune's journal (an interrupted tuning resumes from it)
        "sweep.json",
        "sweep.md",
        "runs.csv",
        "identified.json",
        "identified.toml",
        "torques.png",
        "excitation_log.csv",
        "report.json",
    }
)
#: Room kept in a file name for the staging, lock and temporary suffixes.
SUFFIX_ROOM = 48


def _name_max(folder: Path) -> int:
    try:
        return int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError):  # pragma: no cover - unusual file systems
        return 255


def _text(path, field: str) -> str:
    if path is None or isinstance(path, bool) or not isinstance(path, (str, os.PathLike)):
        raise OutputPathError(field, path, "must be a path (a string)")
    text = os.fspath(path)
    if isinstance(text, bytes):
        raise OutputPathError(field, path, "must be a path (a string)")
    if not text.strip():
        raise OutputPathError(field, path, "must not be empty (give a folder or file name)")
    if "\x00" in text:
        raise OutputPathError(field, path, "must not contain a NUL character")
    if len(os.fsencode(text)) > 4000:
        raise OutputPathError(field, path, "path too long (more than 4000 bytes)")
    return text


def _existing_ancestor(p: Path, field: str, shown) -> tuple[Path, list[Path]]:
    """The nearest existing ancestor of ``p`` (a writable folder) and the missing folders
    between it and ``p`` (outermost first)."""
    missing = []
    q = p.parent
    while True:
        try:
            st = os.stat(q)
        except OSError as exc:
            if exc.errno == errno.ENOENT:
                missing.append(q)
                q = q.parent
                continue
            if exc.errno == errno.ENOTDIR:
                raise OutputPathError(field, shown, f"{q} is inside a file, not a folder") from None
            if exc.errno == errno.ELOOP:
                raise OutputPathError(field, shown, f"{q}: symbolic-link loop") from None
            raise OutputPathError(field, shown, f"{q}: {exc.strerror}") from None
        if not stat.S_ISDIR(st.st_mode):
            raise OutputPathError(field, shown, f"{q} is a file, not a folder")
        if not os.access(q, os.W_OK | os.X_OK):
            raise OutputPathError(field, shown, f"folder {q} is not writable")
        return q, missing[::-1]


def _check_names(p: Path, anchor: Path, field: str, shown) -> None:
    limit = _name_max(anchor) - SUFFIX_ROOM
    for part in p.parts[1:]:
        size = len(os.fsencode(part))
        if size > limit:
            raise OutputPathError(
                field, shown, f"a name in it is too long ({size} bytes; at most {limit})"
            )


def _absolute(text: str, field: str, shown) -> Path:
    p = Path(os.path.abspath(text))
    try:
        if os.path.lexists(p):
            p = p.resolve(strict=True)
    except RuntimeError:
        raise OutputPathError(field, shown, "symbolic-link loop") from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise OutputPathError(field, shown, "symbolic-link loop") from None
        if exc.errno == errno.ENOENT:
            raise OutputPathError(field, shown, "broken symbolic link") from None
        raise OutputPathError(field, shown, exc.strerror or str(exc)) from None
    return p


def _rapm_leftover(name: str) -> bool:
    """Hidden files an interrupted older rapm left in a result folder (its staging
    folders ``.partial-*`` and temporary files ``.NAME.*.partial``)."""
    return name.startswith(".partial-") or (name.startswith(".") and name.endswith(".partial"))


def check_output_dir(path, field: str = "--out") -> tuple[Path, list[Path]]:
    """``(folder, missing parents)`` for the result folder ``path``, or an
    :class:`OutputPathError` naming ``field`` and what is wrong."""
    text = _text(path, field)
    p = _absolute(text, field, text)
    if p == Path(p.anchor) or os.path.ismount(p):
        raise OutputPathError(field, text, "is a mount point or the root; give a folder inside it")
    cwd = Path.cwd().resolve()
    if p == cwd or p in cwd.parents:
        raise OutputPathError(
            field, text, "is the current folder or contains it; give a new folder name"
        )
    anchor, missing = _existing_ancestor(p, field, text)
    _check_names(p, anchor, field, text)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        return p, missing
    except OSError as exc:
        raise OutputPathError(field, text, exc.strerror or str(exc)) from None
    if not stat.S_ISDIR(st.st_mode):
        what = "a file" if stat.S_ISREG(st.st_mode) else "a device, FIFO or socket"
        raise OutputPathError(field, text, f"exists and is {what}, not a folder")
    if not os.access(p, os.W_OK | os.X_OK):
        raise OutputPathError(field, text, "folder is not writable")
    try:
        names = os.listdir(p)
    except OSError as exc:
        raise OutputPathError(field, text, f"cannot be listed: {exc.strerror}") from None
    if MANIFEST not in names:
        foreign = sorted(
            n
            for n in names
            if not _rapm_leftover(n)
            and not (n in RESULT_DIRS and (p / n).is_dir())
            and (n not in RESULT_FILES or (p / n).is_dir())
        )
        if foreign:
            raise OutputPathError(
                field,
                text,
                f"is a folder with other files in it (e.g. {foreign[0]!r}); a result folder is "
                "replaced whole, so give a new or empty folder or a previous result folder",
            )
    return p, missing


def check_output_file(path, field: str) -> Path:
    """The absolute path of the output file ``path`` (written atomically later), or an
    :class:`OutputPathError`: a folder, a device such as ``/dev/null``, an unwritable or
    missing-and-uncreatable folder, a name too long."""
    text = _text(path, field)
    if text.endswith(os.sep):
        raise OutputPathError(field, text, "ends with '/': give a file name, not a folder")
    p = _absolute(text, field, text)
    anchor, _ = _existing_ancestor(p, field, text)
    _check_names(p, anchor, field, text)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        return p
    except OSError as exc:
        raise OutputPathError(field, text, exc.strerror or str(exc)) from None
    if stat.S_ISDIR(st.st_mode):
        raise OutputPathError(field, text, "is a folder; give a file name")
    if not stat.S_ISREG(st.st_mode):
        raise OutputPathError(field, text, "is a device, FIFO or socket, not a regular file")
    return p


def check_figure_dir(path, field: str = "--out") -> Path:
    """The absolute path of a folder that figures are added to (``rapm plot --out``; not
    a result set, nothing in it is replaced but the figures' own names), or an
    :class:`OutputPathError`: a file, a device, a read-only folder, a path under a file,
    an uncreatable folder."""
    text = _text(path, field)
    p = _absolute(text, field, text)
    anchor, _ = _existing_ancestor(p, field, text)
    _check_names(p, anchor, field, text)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        return p
    except OSError as exc:
        raise OutputPathError(field, text, exc.strerror or str(exc)) from None
    if not stat.S_ISDIR(st.st_mode):
        what = "a file" if stat.S_ISREG(st.st_mode) else "a device, FIFO or socket"
        raise OutputPathError(field, text, f"exists and is {what}, not a folder")
    if not os.access(p, os.W_OK | os.X_OK):
        raise OutputPathError(field, text, "folder is not writable")
    return p
