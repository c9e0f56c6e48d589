"""What can go wrong, as the user sees it: the input error and the exit codes.

Every layer raises :class:`InputError` for input a user can fix; only the
command line turns it (and a simulation's failure) into an exit status. A run
stopped by a signal raises :class:`Interrupted`: exit status 128 + the signal
(130 SIGINT, 143 SIGTERM, 138 SIGUSR1), as a shell reports a process killed by it.
"""

from __future__ import annotations

from typing import Any

# The exit status of every ``chaints`` command; the docs' table of exit codes is made from
# these comments (docs/_ext/chaints_tables.py), with the signals' 128 + signum after them.
#: done: the case or every case of the sweep ran ok, the fit converged
EXIT_OK = 0
#: a simulation failed (the reason is printed and kept in its file; a sweep still writes its
#: dataset), the disk refused a result, the fit stopped without converging, ``chaints verify``
#: found a damaged case file, or the command needs an extra that is not installed (petsc4py
#: and mpi4py, matplotlib: one line names it)
EXIT_FAILED = 1
#: bad input: one line names the key, the value and what is allowed (case, study, fit or plot
#: input, PETSc options, an output folder that cannot be written); nothing ran
EXIT_INPUT = 2
#: ``chaints sweep``: cases deferred to a rerun (the batch job's time was up); none failed
EXIT_INCOMPLETE = 3


class InputError(ValueError):
    """A bad case, study or plot input: the message is one line naming key, value and rule.

    ``echo=False`` marks the copy raised on MPI ranks other than the one that
    found the error, so that a command prints the line once.
    """

    def __init__(self, message: str, *, echo: bool = True) -> None:
        super().__init__(message)
        self.echo = echo


class OutputError(OSError):
    """Results the disk refused (full, read-only): one line naming the file and what was kept.

    The command exits with :data:`EXIT_FAILED`; ``echo=False`` as for :class:`InputError`.
    ``result``: what was done all the same, when there is something to show (a sweep
    whose dataset alone was refused: its :class:`~chaints.parallel.sweep.SweepResult`).
    """

    def __init__(self, message: str, *, echo: bool = True, result: Any = None) -> None:
        super().__init__(message)
        self.echo = echo
        self.result = result

    def __str__(self) -> str:
        return str(self.args[0])


class Interrupted(KeyboardInterrupt):
    """A run stopped on a signal (:mod:`chaints._util.interrupt`); exit status 128 + ``signum``.

    ``message`` is the one line the command prints (what was kept), or empty
    when the rank that raises it has nothing to say (ranks other than 0).
    """

    def __init__(self, signum: int, message: str = "") -> None:
        super().__init__(message)
        self.signum = signum
        self.message = message

    @property
    def exit_status(self) -> int:
        return 128 + self.signum
