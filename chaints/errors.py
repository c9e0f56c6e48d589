"""What can go wrong, as the user sees it: the input error and the exit codes.

Every layer raises :class:`InputError` for input a user can fix; only the
command line turns it (and a simulation's failure) into an exit status. A run
stopped by a signal raises :class:`Interrupted`: exit status 128 + the signal
(130 SIGINT, 143 SIGTERM, 138 SIGUSR1), as a shell reports a process killed by it.
"""

from __future__ import annotations

from typing import Any

#: exit status of every ``chaints`` command: done, a simulation failed, bad input, and
#: (a sweep) stopped with cases left for a rerun
EXIT_OK, EXIT_FAILED, EXIT_INPUT, EXIT_INCOMPLETE = 0, 1, 2, 3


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
