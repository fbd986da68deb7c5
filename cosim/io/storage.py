"""Result directories on disk: written aside, swapped into place whole, one writer at a time.

A run never writes into its target directory. It writes into a staging folder beside it
(same file system) and, when it ends -- completed, failed or interrupted, and marked so --
swaps the staging folder into place in one step (``renameat2(RENAME_EXCHANGE)`` on Linux,
two renames elsewhere), then removes the previous result. So a reader sees the previous
result or the new one, never half of one, and a failure to write (a full disk) leaves the
previous result as it was.

Two lock files beside the target serialise access (``fcntl.flock``, released by the
kernel when a process dies, so a killed run never leaves a stale lock):

``.NAME.lock``
    held exclusively by the writer for the whole run: a second run into the same target
    fails at its start with a one-line error instead of mixing its files with the first's.
``.NAME.swap``
    held exclusively by the writer only while it swaps, and shared by readers while they
    read: a reader never reads one file of the old result and another of the new.
"""
from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import os
import shutil
import uuid
from pathlib import Path
from typing import Iterator

from cosim.core.errors import ResultError
from cosim.core.files import writable_directory_problem

__all__ = ["ResultWriter", "reading", "check_target", "is_result_dir", "MARKERS"]

#: a directory holding one of these is a robocosim result (and may be replaced by a new one)
MARKERS = ("resultset.json", "result.json", "sweep.json")
_STAGING = ".partial-"


def is_result_dir(path: Path) -> bool:
    return any((path / marker).is_file() for marker in MARKERS)


def _lock_path(target: Path, kind: str) -> Path:
    return target.parent / f".{target.name}.{kind}"


def check_target(target: Path) -> None:
    """Raise a one-line ResultError unless ``target`` can receive a result.

    It may not exist yet (its parents are then created), or be an empty directory or a
    previous result; anything else -- a file, a directory of other files, an unwritable
    place -- is refused before any work is done.
    """
    target = Path(target)
    if target.exists() or target.is_symlink():
        if not target.is_dir() or target.is_symlink():
            raise ResultError(f"--out {target} exists and is not a directory")
        if any(target.iterdir()) and not is_result_dir(target):
            raise ResultError(
                f"--out {target} is a directory of other files, not a robocosim result; "
                "refusing to replace it (choose a new or empty directory)")
    parent = target.parent
    for ancestor in [parent, *parent.parents]:
        if ancestor.exists():
            if not ancestor.is_dir():
                raise ResultError(f"--out {target}: {ancestor} is not a directory")
            break
    problem = writable_directory_problem(parent)
    if problem:
        raise ResultError(f"--out {target}: {parent} {problem}")


def _flock(path: Path, mode: int, create: bool) -> int | None:
    flags = (os.O_RDWR | os.O_CREAT) if create else os.O_RDONLY
    try:
        fd = os.open(path, flags, 0o644)
    except FileNotFoundError:
        return None
    try:
        fcntl.flock(fd, mode)
    except BaseException:
        os.close(fd)
        raise
    return fd


def _unlock(fd: int | None) -> None:
    if fd is not None:
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


@contextlib.contextmanager
def reading(directory: Path) -> Iterator[None]:
    """Hold the shared read lock of a result directory (if it has one) while reading it."""
    directory = Path(directory)
    fd = None
    if directory.name:
        try:
            fd = _flock(_lock_path(directory, "swap"), fcntl.LOCK_SH, create=False)
        except OSError:
            fd = None  # a read-only place without our lock files: nothing writes there
    try:
        yield
    finally:
        _unlock(fd)


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Atomically exchange two paths (Linux renameat2); False where unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(code, os.strerror(code), str(b))


class ResultWriter:
    """Writes one result directory atomically (see the module docstring).

    Use as a context manager around the whole run::

        with ResultWriter(out) as writer:
            result.save(writer.staging / "case")      # as each case finishes
            writer.commit()                           # swap into place

    Leaving the block without :meth:`commit` discards the staging folder.
    """

    def __init__(self, target: str | Path) -> None:
        self.target = Path(target).absolute()
        self.staging = self.target.parent / f".{self.target.name}{_STAGING}{os.getpid()}-{uuid.uuid4().hex[:8]}"
        self._lock: int | None = None
        self.committed = False

    def __enter__(self) -> "ResultWriter":
        check_target(self.target)
        lock = _lock_path(self.target, "lock")
        try:
            self._lock = _flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB, create=True)
        except BlockingIOError:
            owner = ""
            with contextlib.suppress(OSError, ValueError):
                owner = f" (pid {int(lock.read_text().strip())})"
            raise ResultError(
                f"{self.target} is being written by another robocosim run{owner}; "
                "wait for it to finish or choose another --out") from None
        except OSError as error:
            raise ResultError(f"cannot lock {lock}: {error.strerror}") from None
        os.ftruncate(self._lock, 0)
        os.write(self._lock, f"{os.getpid()}\n".encode())
        for stale in self.target.parent.glob(f".{self.target.name}{_STAGING}*"):
            shutil.rmtree(stale, ignore_errors=True)  # left by a killed run: we hold the lock
        try:
            self.staging.mkdir()
        except OSError as error:
            self._release()
            raise ResultError(f"cannot write results beside {self.target}: {error.strerror}") from None
        return self

    def commit(self) -> Path:
        """Swap the staging folder into place as the target; return the target."""
        swap = _flock(_lock_path(self.target, "swap"), fcntl.LOCK_EX, create=True)
        try:
            previous = None
            if self.target.exists():
                if _exchange(self.staging, self.target):
                    previous = self.staging
                else:
                    previous = self.target.parent / f".{self.target.name}.old-{uuid.uuid4().hex[:8]}"
                    os.rename(self.target, previous)
                    os.rename(self.staging, self.target)
            else:
                os.rename(self.staging, self.target)
            self.committed = True
        finally:
            _unlock(swap)
        if previous is not None:
            shutil.rmtree(previous, ignore_errors=True)
        return self.target

    def _release(self) -> None:
        _unlock(self._lock)
        self._lock = None

    def __exit__(self, *exc: object) -> None:
        if not self.committed:
            shutil.rmtree(self.staging, ignore_errors=True)
        self._release()
