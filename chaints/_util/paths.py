"""Output paths checked before anything runs: every problem is one :class:`InputError` line.

The commands write case files, folders and datasets at paths a user gives
(``-o``). :func:`check_output_path` refuses, before any work, what the file
system would refuse only at the end (as a Python traceback): a name longer
than the file system allows, a path through an existing file, a folder where
a file should be written, or a place this process cannot write to.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

from ..errors import InputError

#: when ``os.pathconf`` cannot tell (not POSIX, or the query fails): Linux's limits
DEFAULT_NAME_MAX = 255
DEFAULT_PATH_MAX = 4096


def _limit(where: Path, name: str, default: int) -> int:
    try:
        return int(os.pathconf(where, name))
    except (OSError, ValueError, AttributeError):
        return default


def _short(text: str, keep: int = 60) -> str:
    """``text`` cut in its middle to about ``keep`` characters, for a one-line message."""
    return text if len(text) <= keep else f"{text[: keep // 2]}...{text[-keep // 3 :]}"


def existing_ancestor(path: Path) -> Path:
    """The deepest existing folder (or file) that ``path`` lies in, ``path`` itself excluded."""
    for parent in path.parents:
        if os.path.lexists(parent):
            return parent
    return Path(".")


def check_path_names(path: str | os.PathLike[str]) -> Path:
    """``path`` as a :class:`~pathlib.Path` if the file system can name it (nothing is created).

    Refused, each as one line naming the path and the rule: an empty path or
    one with a NUL character; a component longer than the file system's
    NAME_MAX (``os.pathconf`` of the nearest existing folder) or a path longer
    than PATH_MAX, both in bytes; an existing ancestor that is not a folder.
    """
    text = os.fspath(path)
    if not text:
        raise InputError("output path: value '' is not allowed: give a file or folder path")
    if "\0" in text:
        raise InputError(f"output path {text!r}: is not allowed: contains a NUL character")
    p = Path(text)
    shown = _short(text)
    anchor = existing_ancestor(p.absolute())
    probe = anchor if anchor.is_dir() else Path(".")
    name_max = _limit(probe, "PC_NAME_MAX", DEFAULT_NAME_MAX)
    path_max = _limit(probe, "PC_PATH_MAX", DEFAULT_PATH_MAX)
    for part in p.parts:
        size = len(os.fsencode(part))
        if size > name_max and part != p.anchor:
            raise InputError(
                f"output path {shown}: component {_short(part, 30)!r} is {size} bytes long, "
                f"more than the file system allows ({name_max}): use a shorter name"
            )
    size = len(os.fsencode(str(p.absolute())))
    if size > path_max:
        raise InputError(
            f"output path {shown}: is {size} bytes long (absolute), more than the file system "
            f"allows ({path_max}): use a shorter path"
        )
    if not anchor.is_dir():
        raise InputError(
            f"output path {shown}: {anchor} exists and is not a folder: cannot create "
            f"{p.name} inside it"
        )
    return p


def check_output_path(path: str | os.PathLike[str], *, folder: bool = False) -> Path:
    """``path`` as a :class:`~pathlib.Path` if it can be created (a file, or ``folder``).

    Refused, each as one line naming the path and the rule: what
    :func:`check_path_names` refuses; an existing ``path`` that is a folder
    where a file is wanted (or not a folder where a folder is wanted); a
    nearest existing folder this process cannot write into (when ``path``
    itself does not exist). Nothing is created.
    """
    p = check_path_names(path)
    shown = _short(os.fspath(path))
    anchor = existing_ancestor(p.absolute())
    if os.path.lexists(p):
        if folder and not p.is_dir():
            raise InputError(f"output path {shown}: exists and is not a folder: give a folder")
        if not folder and p.is_dir():
            raise InputError(
                f"output path {shown}: is a folder: give a file name, e.g. {p / 'case.h5'}"
            )
        target = p if folder else p.parent
        if not os.access(target, os.W_OK):
            raise InputError(f"output path {shown}: cannot write to {target}: permission denied")
    elif not os.access(anchor, os.W_OK | os.X_OK):
        raise InputError(
            f"output path {shown}: cannot create it: {os.strerror(errno.EACCES).lower()} "
            f"in {anchor}"
        )
    return p
