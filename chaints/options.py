"""PETSc options from the command line: split them from ours, start PETSc with them."""

from __future__ import annotations

import re
from typing import Sequence

_PETSC_OPT = re.compile(r"^-[A-Za-z][A-Za-z0-9_]+$")
_NUMBER = re.compile(r"^-?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def split_petsc_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """(our arguments, PETSc options): ``-name [value]`` with a single dash is PETSc's."""
    ours: list[str] = []
    petsc: list[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        if _PETSC_OPT.match(tok) and not _NUMBER.match(tok):
            petsc.append(tok)
            nxt = argv[i + 1] if i + 1 < len(argv) else None
            if nxt is not None and (not nxt.startswith("-") or _NUMBER.match(nxt)):
                petsc.append(nxt)
                i += 1
        else:
            ours.append(tok)
        i += 1
    return ours, petsc


def init(petsc_args: Sequence[str] = ()) -> None:
    """Initialise petsc4py with ``petsc_args`` in its options database (once per process)."""
    import petsc4py

    petsc4py.init(["chaints", *petsc_args])
