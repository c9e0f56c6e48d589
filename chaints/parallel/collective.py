"""The collective scaffold of a run over MPI ranks: what the sweep and the fit share.

A :class:`Collective` is a ``with`` block around a whole run
(:func:`chaints.parallel.sweep.run_study`, :func:`chaints.calibration.fit.run_fit`).
It owns a duplicate of the caller's communicator (the run's messages never meet the
caller's) and the stop handlers (:func:`chaints._util.interrupt.handling`), and it
gives the steps every rank takes together: a decision made on rank 0
(:meth:`~Collective.decide`), numba's cache warmed up rank after rank
(:meth:`~Collective.warm_up`), the agreement on a stop (:meth:`~Collective.agreed_stop`),
a barrier that sleeps (:meth:`~Collective.barrier`) and rank 0's value on every rank
(:meth:`~Collective.share`).

How the block ends is the same for every run, so that no rank is ever left waiting:

- :class:`~chaints.errors.InputError` and :class:`~chaints.errors.OutputError` are
  raised on every rank at once (by :meth:`~Collective.decide`, or after a
  :meth:`~Collective.share`) and pass through;
- once the ranks have agreed on a stop by a signal, whatever ends the block (the
  run's own :class:`~chaints.errors.Interrupted`, or petsc4py's error for the one
  raised inside a TAO callback) becomes one :class:`~chaints.errors.Interrupted` on
  every rank, carrying the run's line on rank 0 (:attr:`~Collective.stopped_line`);
- any other exception ends every rank of a communicator of more than one rank
  (:func:`abort`); on one rank it is raised as it is.
"""

from __future__ import annotations

import sys
import time
import traceback
from collections.abc import Callable
from types import TracebackType
from typing import Any

import numpy as np
from mpi4py import MPI

from .._util import interrupt
from ..errors import InputError, Interrupted, OutputError
from ..model.state import warm_up

#: the exceptions every rank raises together: they end the run without an abort
COLLECTIVE_ERRORS = (InputError, OutputError)


def abort(comm: MPI.Comm, where: str, exc: BaseException | None = None) -> None:
    """Print a traceback and end every rank of ``comm`` (``MPI_Abort``).

    Parameters
    ----------
    comm
        The communicator whose ranks all end.
    where
        What this rank was doing, for the first line (``fatal error on rank R (WHERE):``).
    exc
        The exception to print; default: the one being handled.
    """
    trace = traceback.format_exc() if exc is None else "".join(traceback.format_exception(exc))
    sys.stderr.write(f"chaints: fatal error on rank {comm.Get_rank()} ({where}):\n" + trace)
    sys.stderr.flush()
    time.sleep(0.2)  # MPICH's mpiexec, ending the job, may drop what it has not forwarded yet
    comm.Abort(1)


class Collective:
    """A run over the ranks of ``comm``: its communicator, its stop handlers, its collective steps.

    Use it as a ``with`` block, entered and left by every rank of ``comm``;
    the steps (the methods) are collective too: every rank calls them, in the
    same order.

    Parameters
    ----------
    comm
        The caller's communicator (default ``MPI.COMM_WORLD``); the block works on
        a duplicate of it, :attr:`comm`, freed at its end.
    where
        The run's name in an abort's first line (``sweep``, ``fit``).

    Attributes
    ----------
    comm
        The duplicate communicator (inside the block).
    stopped
        The signal the ranks agreed to stop on (:meth:`agreed_stop`), 0 while none.
    stopped_line
        Rank 0's one line for a stop, from the signal (what was kept, what a rerun
        does); set by the run. Without it the :class:`~chaints.errors.Interrupted`
        carries no line.
    """

    def __init__(self, comm: MPI.Comm | None = None, *, where: str) -> None:
        self.parent = comm or MPI.COMM_WORLD
        self.where = where
        self.comm: MPI.Comm = MPI.COMM_NULL
        self.stopped = 0
        self.stopped_line: Callable[[int], str] | None = None
        self._handling = interrupt.handling()

    @property
    def rank(self) -> int:
        """This rank in :attr:`comm`."""
        return self.comm.Get_rank()

    @property
    def size(self) -> int:
        """The number of ranks of :attr:`comm`."""
        return self.comm.Get_size()

    def __enter__(self) -> Collective:
        self.comm = self.parent.Dup()
        try:
            self._handling.__enter__()
        except BaseException:
            self.comm.Free()
            raise
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        try:
            if exc is not None:
                self._end(exc)
        finally:
            try:
                self._handling.__exit__(None, None, None)
            finally:
                self.comm.Free()

    def _end(self, exc: BaseException) -> None:
        """The block ended with ``exc``: pass it on, turn it into Interrupted, or abort."""
        if isinstance(exc, COLLECTIVE_ERRORS):
            return
        if self.stopped:  # every rank knows: end without an abort
            line = ""
            if self.rank == 0 and self.stopped_line is not None:
                line = self.stopped_line(self.stopped)
            raise Interrupted(self.stopped, line) from None
        if isinstance(exc, Interrupted) or self.size == 1:
            return
        abort(self.comm, self.where, exc)

    def decide(
        self,
        decide: Callable[[], Any],
        errors: tuple[type[BaseException], ...] = (InputError,),
    ) -> Any:
        """``decide()`` run on rank 0, its value on every rank.

        Parameters
        ----------
        decide
            What rank 0 runs (reads the input, checks the output folder...); its
            value must pickle.
        errors
            The exceptions of ``decide`` a user can act on (the input, a folder
            refused).

        Returns
        -------
        Any
            The value of ``decide()``, on every rank.

        Raises
        ------
        InputError
            On every rank, with the line of the error in ``errors`` that
            ``decide`` raised; ``echo`` only on rank 0, which prints it.
        """
        payload: Any = None
        if self.rank == 0:
            try:
                payload = ("ok", decide())
            except errors as err:
                payload = ("error", str(err))
        payload = self.comm.bcast(payload, root=0)
        if payload[0] == "error":
            raise InputError(payload[1], echo=self.rank == 0)
        return payload[1]

    def share(self, value: Any) -> Any:
        """Rank 0's ``value`` on every rank (the others' ``value`` is ignored)."""
        return self.comm.bcast(value, root=0)

    def barrier(self) -> None:
        """A barrier that sleeps while it waits (MPICH's blocking one spins a core)."""
        req = self.comm.Ibarrier()
        while not req.Test():
            time.sleep(0.05)

    def warm_up(self) -> None:
        """numba's cache: the kernels compiled once on rank 0, then loaded by the others.

        The run's work starts once every rank is ready: otherwise rank 0 takes
        the first tasks while the others still load the cache, and a short run
        may run on rank 0 alone.
        """
        if self.rank == 0:
            warm_up()
        self.barrier()
        if self.rank != 0:
            warm_up()
        self.barrier()

    def agreed_stop(self) -> int:
        """The stop request of any rank (the largest signal number), 0 when none has one.

        Waits sleeping (like :meth:`barrier`), so ranks still ending a task cost
        the others no core. A signal (not
        :data:`~chaints._util.interrupt.WRITE_REFUSED`) is kept in
        :attr:`stopped`: the block then ends with
        :class:`~chaints.errors.Interrupted`.

        Returns
        -------
        int
            The signal number, :data:`~chaints._util.interrupt.WRITE_REFUSED`
            (a rank's disk refused a result) or 0; the same on every rank.
        """
        if self.size == 1:
            signum = interrupt.requested()
        else:
            mine = np.array([interrupt.requested()], dtype=np.int64)
            out = np.zeros_like(mine)
            req = self.comm.Iallreduce(mine, out, op=MPI.MAX)
            while not req.Test():
                time.sleep(0.01)
            signum = int(out[0])
        if signum and signum != interrupt.WRITE_REFUSED:
            self.stopped = self.stopped or signum
        return signum
