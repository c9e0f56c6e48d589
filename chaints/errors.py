"""What can go wrong, as the user sees it: the input error and the exit codes.

Every layer raises :class:`InputError` for input a user can fix; only the
command line turns it (and a simulation's failure) into an exit status.
"""

from __future__ import annotations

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
