"""Write a file so that it appears under its final name only when complete.

The content is written to a temporary name in the same folder (same file
system, so the rename is atomic) and renamed into place once closed; on any
error, an interrupt included, the temporary file is removed.

A write the disk refuses (full, read-only, no permission, quota) is one
:class:`WriteError` naming the file and the operating system's reason; the
writers above turn the errors of their libraries (HDF5, netCDF-C) into it
with :func:`write_error`.
"""

from __future__ import annotations

import errno
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

#: errno values that say the disk, not the program, refused the write
DISK_ERRNOS = frozenset(
    {errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EPERM, errno.EDQUOT, errno.EFBIG, errno.EIO}
)


class WriteError(OSError):
    """A file could not be written (disk full, read-only, no permission): one line,
    ``cannot write <file>: <reason>``. Nothing was left under the file's final name."""

    def __init__(self, path: str | Path, reason: str, err_no: int | None = None) -> None:
        super().__init__(err_no, f"cannot write {path}: {reason}")
        self.path = Path(path)
        self.reason = reason
        self.message = f"cannot write {path}: {reason}"

    def __str__(self) -> str:
        return self.message

    def __reduce__(self) -> tuple[type[WriteError], tuple[Path, str, int | None]]:
        # pickled to other MPI ranks whole
        return WriteError, (self.path, self.reason, self.errno)


def write_error(path: str | Path, err: BaseException) -> WriteError | None:
    """The :class:`WriteError` of ``err`` when the disk refused the write, else None.

    An ``OSError`` with an errno of :data:`DISK_ERRNOS` says so itself; a library's
    error without one (HDF5's ``RuntimeError``, netCDF-C's "HDF error") is put down
    to the disk when the folder refuses a small probe write (:func:`probe`).
    """
    if isinstance(err, WriteError):
        return err
    if isinstance(err, OSError) and err.errno in DISK_ERRNOS:
        return WriteError(path, os.strerror(err.errno), err.errno)
    if isinstance(err, (OSError, RuntimeError)):
        found = probe(Path(path).parent)
        if found is not None:
            # an OSError raised without an errno (by hand, not by the OS) has only its text
            reason = os.strerror(found.errno) if found.errno is not None else str(found)
            return WriteError(path, reason, found.errno)
    return None


def probe(folder: Path, size: int = 1 << 16) -> OSError | None:
    """The error writing ``size`` bytes to a temporary file in ``folder`` raises, if any.

    Writing (not ``os.access``) is the test: permissions do not stop root, and a
    full or read-only file system only shows when written to.
    """
    fd = None
    name = None
    try:
        fd, name = tempfile.mkstemp(prefix=".chaints-probe.", suffix=".tmp", dir=folder)
        os.write(fd, b"\0" * size)
        os.fsync(fd)
    except OSError as err:
        return err
    finally:
        if fd is not None:
            os.close(fd)
        if name is not None:
            Path(name).unlink(missing_ok=True)
    return None


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it to ``path`` when the block ends cleanly.

    Temporary names are ``.<name>.<random>.tmp``, so that stale ones can be
    found (:func:`chaints.store.folder.clean_stale`) and never look like results.
    A refused write (in the block or here) is raised as :class:`WriteError`.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.close(fd)
    except OSError as err:
        raise (write_error(path, err) or err) from None
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o644)  # mkstemp's 0600 would hide results from a shared project folder
        os.replace(tmp, path)
    except BaseException as err:
        Path(tmp).unlink(missing_ok=True)
        found = write_error(path, err) if isinstance(err, Exception) else None
        if found is not None and found is not err:
            raise found from None
        raise


def write_bytes(path: str | Path, data: bytes | memoryview) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_path`); returns ``path``."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(data)
    return Path(path)
