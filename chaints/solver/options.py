"""PETSc options from the command line: split them from ours, start PETSc with them.

petsc4py reads its start-up options when ``petsc4py.PETSc`` is first
imported, so :func:`init` must run before any module of the PETSc layer
(:mod:`chaints.solver.problem`, :mod:`chaints.solver.equilibrium`, :mod:`chaints.solver.run`,
:mod:`chaints.parallel.sweep`) is imported; the command line does that. Called after
PETSc has started, it adds the options to the database instead.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Sequence

_PETSC_OPT = re.compile(r"^-[A-Za-z][A-Za-z0-9_]+$")
_NUMBER = re.compile(r"^-?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")
#: the options :func:`init` starts PETSc with, whatever the command line (not the user's:
#: :func:`chaints.solver.problem.command_line_options` leaves them out)
STARTUP = ("-no_signal_handler", "-options_left", "0")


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
    """Start MPI and PETSc with ``petsc_args`` in the options database (added, if already started).

    MPI is started by mpi4py first, with ``MPI_THREAD_MULTIPLE``: PETSc would
    start it without threads, and the sweep's coordinator runs in a thread.
    PETSc's signal handler is off (``-no_signal_handler``): it turned SIGTERM
    from ``scancel`` into an MPI_Abort that srun ignored for 30 s, and Python
    reports crashes itself (``faulthandler``, enabled by the command line).
    PETSc's end-of-run list of unused options is off (``-options_left 0``):
    :func:`chaints.solver.check.check_solver_options` refuses them up front,
    and the list would land in the middle of ``--json`` output.
    """
    import petsc4py
    from mpi4py import MPI  # noqa: F401

    if "petsc4py.PETSc" in sys.modules:
        if petsc_args:
            from petsc4py import PETSc

            PETSc.Options().insertString(" ".join(petsc_args))
        return
    petsc4py.init(["chaints", *STARTUP, *petsc_args])
