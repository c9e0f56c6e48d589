"""Provenance: the ``history`` lines of the files chaints writes, and the PETSc options as text.

CF's ``history`` is an audit trail: one line per command that made or changed the file,
newest first, ``<UTC time>: <command> (on N MPI ranks; note)``. A file rewritten keeps
the lines of the one it replaces below its own (:func:`prepend`). The command is the
command line when ``chaints`` runs (:func:`invoked` in ``chaints.cli.main``), else the
Python call (:func:`python_call`): the outermost :func:`invoked` names it, so a
``run_case`` inside ``chaints sweep`` writes the sweep's command line; the rank count is
the innermost one given (the communicator of the sweep or fit).

The PETSc options a case ran with are stored as text, ``-ts_rtol 1e-8 -ts_monitor``
(:func:`options_text`); :func:`parse_options` reads it back, and the JSON list of
arguments that chaints 0.2.0's sweeps stored.
"""

from __future__ import annotations

import json
import shlex
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from datetime import datetime, timezone

#: the commands being run, outermost first: (command or None, rank count or None)
_INVOKED: list[tuple[str | None, int | None]] = []


def command_line(argv: Sequence[str]) -> str:
    """``chaints <args>``, quoted as a shell would need it.

    Parameters
    ----------
    argv
        The arguments after ``chaints``.

    Returns
    -------
    str
        The command line.
    """
    return shlex.join(["chaints", *argv])


def python_call(name: str, *args: object, **kwargs: object) -> str:
    """``name(arg, key=value) from Python``: an API call, as a history line names it.

    Text and paths are quoted, numbers, lists and None shown as Python writes them, any
    other object by its type (and ``name`` attribute): ``run_study(<Study 'n_sweep'>)``.

    Parameters
    ----------
    name
        The function called.
    args, kwargs
        Its arguments that matter (those left at their defaults are better left out).

    Returns
    -------
    str
        The call.
    """
    shown = [_show(a) for a in args] + [f"{k}={_show(v)}" for k, v in kwargs.items()]
    return f"{name}({', '.join(shown)}) from Python"


def _show(value: object) -> str:
    if value is None or isinstance(value, (bool, int, float, str)):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return f"[{', '.join(_show(v) for v in value)}]"
    if hasattr(value, "__fspath__"):
        return repr(str(value))
    name = getattr(value, "name", None)
    return f"<{type(value).__name__}{f' {name!r}' if isinstance(name, str) else ''}>"


@contextmanager
def invoked(command: str | None = None, *, ranks: int | None = None) -> Iterator[None]:
    """While inside, :func:`history_line` names ``command`` on ``ranks`` MPI ranks.

    An outer ``invoked`` that named a command keeps it (the command line over the Python
    call it makes); ``ranks`` replaces an outer one (a sweep knows its communicator).

    Parameters
    ----------
    command
        The command line (:func:`command_line`) or the call (:func:`python_call`).
    ranks
        The ranks the command runs on.
    """
    _INVOKED.append((command, ranks))
    try:
        yield
    finally:
        _INVOKED.pop()


def history_line(default: str = "Python", *, ranks: int | None = None, note: str = "") -> str:
    """``<UTC time>: <command> (on N MPI ranks; note)``, one line of a ``history``.

    Parameters
    ----------
    default
        The command when no :func:`invoked` names one (a library call: its
        :func:`python_call`).
    ranks
        The rank count (default: the innermost :func:`invoked`'s; none: not shown).
    note
        What the command did, when the command line alone would mislead (``0 of 4 cases
        run``).

    Returns
    -------
    str
        The line, without a newline.
    """
    command = next((c for c, _ in _INVOKED if c is not None), default)
    if ranks is None:
        ranks = next((r for _, r in reversed(_INVOKED) if r is not None), None)
    now = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    said = [f"on {ranks} MPI rank{'s' if ranks != 1 else ''}"] if ranks is not None else []
    said += [note] if note else []
    return f"{now}: {command}" + (f" ({'; '.join(said)})" if said else "")


def prepend(line: str, previous: str | None) -> str:
    """A ``history`` with ``line`` on top of ``previous`` (the replaced file's; None: none).

    Parameters
    ----------
    line
        The newest line (:func:`history_line`).
    previous
        The history kept below it.

    Returns
    -------
    str
        The lines, newest first, separated by newlines.
    """
    return line if not previous else f"{line}\n{previous}"


def options_text(options: Mapping[str, str | None]) -> str:
    """PETSc options as a command line: ``{"ts_rtol": "1e-8", "ts_monitor": None}`` ->
    ``-ts_rtol 1e-8 -ts_monitor``.

    Parameters
    ----------
    options
        Option name (with or without its dash) -> value (None: a flag).

    Returns
    -------
    str
        The options, in their order; empty when there are none.
    """
    words: list[str] = []
    for name, value in options.items():
        words.append(f"-{name.lstrip('-')}")
        if value is not None:
            words.append(value)
    return shlex.join(words)


def parse_options(text: str) -> dict[str, str | None]:
    """The inverse of :func:`options_text` (names lower case, without the dash); also takes
    the JSON list of arguments (``["-ts_rtol", "1e-8"]``) that sweeps stored before.

    Parameters
    ----------
    text
        Options as :func:`options_text` writes them, or a JSON list of them.

    Returns
    -------
    dict
        Option name -> value (None: a flag).
    """
    words = json.loads(text) if text.startswith("[") else shlex.split(text)
    out: dict[str, str | None] = {}
    name = None
    for word in map(str, words):
        if word.startswith("-") and not _is_number(word):
            name = word.lstrip("-").lower()
            out[name] = None
        elif name is not None and out[name] is None:
            out[name] = word
    return out


def _is_number(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


def _same_value(a: str | None, b: str | None) -> bool:
    if a is not None and b is not None and _is_number(a) and _is_number(b):
        return float(a) == float(b)
    return a == b


def option_differences(
    now: Mapping[str, str | None], before: Mapping[str, str | None]
) -> dict[str, tuple[str, str]]:
    """Options whose value differs between two sets (:func:`parse_options`); numbers
    compare by value (``1e-8`` is ``1.0e-08``).

    Parameters
    ----------
    now, before
        Option name -> value.

    Returns
    -------
    dict
        Name -> (value now, value before), each the value, ``"given"`` (a flag) or
        ``"not given"``; empty when the two sets are the same.
    """
    out = {}
    for name in dict.fromkeys([*now, *before]):
        if name in now and name in before and _same_value(now[name], before[name]):
            continue
        out[name] = (_said(now, name), _said(before, name))
    return out


def _said(options: Mapping[str, str | None], name: str) -> str:
    if name not in options:
        return "not given"
    value = options[name]
    return "given" if value is None else value
