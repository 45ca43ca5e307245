"""A result set is whole or absent: staged, marked by a manifest, switched in one step.

:class:`ResultDir` is the one way rapm writes a folder of results:

1. On construction (before any computation) it checks the output folder
   (:func:`~rapm.results.outpaths.check_output_dir`), takes an exclusive lock
   ``.NAME.lock`` beside it (a second writer to the same folder is refused with
   :class:`~rapm.errors.OutputBusyError` naming the first one's pid; the lock is an
   ``flock``, released by the kernel when its process dies, so it is never stale),
   removes staging folders left by killed runs, and creates the staging folder
   ``.NAME.staging-PID-XXXX`` beside the output folder.
2. The command writes its files into the staging folder (:meth:`path`).
3. :meth:`commit` writes ``MANIFEST.json`` last (every file with its size and
   SHA-256), flushes everything to disk and switches the staging folder into place
   in one step: an atomic ``renameat2(RENAME_EXCHANGE)`` with the previous result
   folder where the system has it, else two renames (the folder is then absent for an
   instant, never mixed). The previous result set is then deleted.
4. Leaving the ``with`` block without a commit (an error, an interrupt) deletes the
   staging folder; ``kill -9`` leaves it behind, hidden, and the next run into the
   same folder deletes it. Readers check :func:`verify_result_set`.
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import hashlib
import json
import os
import secrets
import shutil
import sys
import threading
import time
from pathlib import Path

from .. import __version__, _interrupts
from ..errors import OutputBusyError, OutputPathError, RapmError
from .outpaths import MANIFEST, check_output_dir


class ResultSetError(RapmError, ValueError):
    """A result folder is incomplete or does not match its manifest."""


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:  # pragma: no cover
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - some file systems refuse
        pass
    finally:
        os.close(fd)


class _Lock:
    """An exclusive, non-blocking ``flock`` on ``path`` holding the owner's pid."""

    def __init__(self, path: Path, field: str, shown):
        self.path = path
        while True:
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as exc:
                raise OutputPathError(
                    field, shown, f"cannot create its lock: {exc.strerror}"
                ) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                pid = None
                try:
                    pid = int(os.pread(fd, 32, 0).split()[0])
                except (OSError, ValueError, IndexError):
                    pass
                os.close(fd)
                if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise OutputBusyError(field, shown, pid) from None
                raise OutputPathError(field, shown, f"cannot lock: {exc.strerror}") from None
            try:
                same = os.fstat(fd).st_ino == os.stat(path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)  # the previous owner removed it between our open and flock
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self.fd = fd

    def release(self) -> None:
        if self.fd is None:
            return
        try:
            os.unlink(self.path)
        except OSError:
            pass
        os.close(self.fd)
        self.fd = None


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two paths (Linux ``renameat2(RENAME_EXCHANGE)``); False if the
    system or file system cannot."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    AT_FDCWD, RENAME_EXCHANGE = -100, 2
    if fn(AT_FDCWD, os.fsencode(a), AT_FDCWD, os.fsencode(b), RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EPERM, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(a))


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class ResultDir:
    """Collects one result set and switches it into ``out`` whole (see the module
    docstring). Use as ``with ResultDir(out) as rd: ...; rd.commit()`` around the
    computation, so the folder is checked and locked before the work starts."""

    def __init__(self, out, field: str = "--out"):
        self.field = field
        self.shown = out if isinstance(out, str) else os.fspath(out) if out is not None else out
        self.out, missing = check_output_dir(out, field)
        self._created = []
        self._lock = None
        self.tmp = None
        self.committed = False
        self._closing = threading.Lock()
        try:
            for d in missing:
                d.mkdir()
                self._created.append(d)
        except OSError as exc:
            self._remove_created()
            raise OutputPathError(field, self.shown, f"cannot create {d}: {exc.strerror}") from None
        parent, name = self.out.parent, self.out.name
        try:
            self._lock = _Lock(parent / f".{name}.lock", field, self.shown)
            self._clean_stale(parent, name)
            tmp = parent / f".{name}.staging-{os.getpid()}-{secrets.token_hex(4)}"
            tmp.mkdir()
            self.tmp = tmp
            # if an interrupt's clean-up hangs, the watchdog still removes both
            _interrupts.at_give_up(self.close)
        except OSError as exc:
            self.close()
            raise OutputPathError(field, self.shown, f"cannot stage: {exc.strerror}") from None
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ staging
    def _clean_stale(self, parent: Path, name: str) -> None:
        """Remove what killed runs into this folder left behind (we hold the lock, so
        no live writer owns any of it)."""
        for p in parent.glob(f".{name}.staging-*"):
            shutil.rmtree(p, ignore_errors=True)
        for p in parent.glob(f".{name}.old-*"):
            shutil.rmtree(p, ignore_errors=True)
        if self.out.is_dir():
            for p in self.out.glob(".partial-*"):  # rapm <= 0.1's staging folders
                shutil.rmtree(p, ignore_errors=True)

    def path(self, name: str) -> Path:
        """Where to write the file ``name`` of the result set."""
        if self.tmp is None:
            raise RuntimeError("the result set is closed")
        if not name or "/" in name or name in (".", "..", MANIFEST):
            raise ValueError(f"not a result file name: {name!r}")
        return self.tmp / name

    def _manifest(self) -> dict:
        files = {}
        for p in sorted(self.tmp.rglob("*")):
            if p.is_file():
                rel = p.relative_to(self.tmp).as_posix()
                with open(p, "rb") as fh:
                    os.fsync(fh.fileno())
                files[rel] = {"bytes": p.stat().st_size, "sha256": _sha256(p)}
        return {
            "rapm_result_set": 1,
            "rapm_version": __version__,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "pid": os.getpid(),
            "files": files,
        }

    def commit(self) -> list[str]:
        """Write the manifest and switch the staged set into place; returns the file
        names (the manifest last)."""
        if self.tmp is None or self.committed:
            raise RuntimeError("nothing to commit")
        from .. import _interrupts

        if _interrupts.received is not None:  # a signal swallowed by a C callback
            raise KeyboardInterrupt
        manifest = self._manifest()
        names = sorted(manifest["files"])
        data = (json.dumps(manifest, indent=2) + "\n").encode()
        with open(self.tmp / MANIFEST, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        _fsync_dir(self.tmp)
        parent = self.out.parent
        if not os.path.lexists(self.out):
            os.rename(self.tmp, self.out)
            old = None
        elif _exchange(self.tmp, self.out):
            old = self.tmp
        else:
            old = parent / f".{self.out.name}.old-{os.getpid()}-{secrets.token_hex(4)}"
            os.rename(self.out, old)
            os.rename(self.tmp, self.out)
        _fsync_dir(parent)
        self.tmp = None
        self.committed = True
        self._created = []
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return [*names, MANIFEST]

    # ---------------------------------------------------------------- lifecycle
    def _remove_created(self) -> None:
        for d in reversed(self._created):
            try:
                d.rmdir()
            except OSError:
                break
        self._created = []

    def close(self) -> None:
        """Discard an uncommitted set and release the lock (idempotent; also from the
        interrupt watchdog's thread)."""
        _interrupts.cancel_give_up(self.close)
        if not self._closing.acquire(timeout=2.0):  # another thread is closing it
            return
        try:
            self._close()
        finally:
            self._closing.release()

    def _close(self) -> None:
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self.tmp = None
        if self._lock is not None:
            self._lock.release()
            self._lock = None
        if not self.committed:
            self._remove_created()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close()
        return False

    def __del__(self):  # pragma: no cover - a ResultDir never closed
        try:
            self.close()
        except Exception:
            pass


def verify_result_set(folder) -> dict:
    """The manifest of the complete result set in ``folder``, or a
    :class:`ResultSetError`: no manifest (incomplete or not a result set), a listed file
    missing or of the wrong size or checksum."""
    folder = Path(folder)
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
    except FileNotFoundError:
        raise ResultSetError(f"{folder}: no {MANIFEST}: not a complete result set") from None
    except (OSError, ValueError) as exc:
        raise ResultSetError(f"{folder}: unreadable {MANIFEST}: {exc}") from None
    for rel, info in manifest.get("files", {}).items():
        p = folder / rel
        if not p.is_file():
            raise ResultSetError(f"{folder}: {rel} listed in {MANIFEST} is missing")
        if p.stat().st_size != info["bytes"] or _sha256(p) != info["sha256"]:
            raise ResultSetError(f"{folder}: {rel} does not match {MANIFEST}")
    return manifest


def verify_listed(folder, names) -> dict | None:
    """Check the files ``names`` a reader is about to read from ``folder`` against its
    manifest: ``None`` when the folder has no manifest (a folder assembled by hand, or
    written before result sets had one), else the manifest; a :class:`ResultSetError`
    when one of them is listed and missing or altered, or present and not listed.
    Figures a later ``rapm plot`` redrew into the folder are not checked."""
    folder = Path(folder)
    if not (folder / MANIFEST).exists():
        return None
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
        files = manifest.get("files", {})
        if not isinstance(files, dict):
            raise ValueError("no file list")
    except (OSError, ValueError, AttributeError) as exc:
        raise ResultSetError(f"{folder}: unreadable {MANIFEST}: {exc}") from None
    for rel in names:
        p = folder / rel
        info = files.get(rel)
        if info is None:
            if p.exists():
                raise ResultSetError(
                    f"{folder}: {rel} is not listed in {MANIFEST} (added after the result "
                    "set was written)"
                )
            continue
        if not p.is_file():
            raise ResultSetError(f"{folder}: {rel} listed in {MANIFEST} is missing")
        try:
            same = p.stat().st_size == info["bytes"] and _sha256(p) == info["sha256"]
        except (OSError, KeyError, TypeError) as exc:
            raise ResultSetError(f"{folder}: {rel} cannot be checked: {exc}") from None
        if not same:
            raise ResultSetError(
                f"{folder}: {rel} does not match {MANIFEST} (changed after the result set "
                "was written)"
            )
    return manifest
