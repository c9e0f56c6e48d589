"""A dynamic task queue over the ranks of an MPI communicator (mpi4py).

Tasks differ in cost by orders of magnitude, so they are handed out in the
order given (most expensive first, by the caller) to whichever rank asks.
Rank 0 coordinates: it answers each worker's request, which carries the
results of the worker's previous tasks, with its next tasks. That is one
task per request unless serving requests keeps the coordinator busy; then
the batches grow (:class:`Batcher`), and they shrink to single tasks again
at the end. The coordinator polls with ``Iprobe`` and sleeps in between, so
it takes no core. On up to :data:`ROOT_COMPUTES_MAX` ranks it does so from
a helper thread while rank 0's main thread computes tasks too (with ``-n 2``
both ranks compute). On more ranks, or without ``MPI_THREAD_MULTIPLE``,
rank 0 only coordinates: there a compute thread, which holds the GIL
(numba kernels, petsc4py calls), would let the coordinator run only at
Python's switch interval. An exception on any rank ends every rank
(``MPI_Abort``): no rank is ever left waiting.

A stop request (:mod:`chaints._util.interrupt`: a signal on any rank) ends the
queue without an abort: no task starts after it, each request carries the
worker's own stop request to the coordinator (which then asks for a stop on
rank 0 too), and the coordinator answers every request with an empty batch,
so every rank leaves :func:`run_queue` once its task in flight has returned
(the caller's work function ends that task early).
:meth:`chaints.parallel.collective.Collective.agreed_stop` then tells every rank
whether any rank was stopped.

Nothing here knows what a task is: :mod:`chaints.parallel.sweep` passes case indices,
:mod:`chaints.calibration.fit` the points of its model runs.
The measurements behind the constants: benchmarks/README.md, "Task queue".
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from mpi4py import MPI

from .._util import interrupt
from .collective import abort

TAG = 77
POLL = 0.001  # seconds between the coordinator's probes while no request waits
# while rank 0 computes too: each wake-up of the coordinator takes the GIL from the
# compute thread (~40 us each), and a shorter switch interval shortens its wait for it
POLL_SHARED = 0.005
SWITCH_INTERVAL = 0.0005
ROOT_COMPUTES_MAX = 16  # largest communicator on which rank 0 computes too
MAX_BATCH = 16  # most tasks handed out per request
SPREAD = 4  # a batch is at most 1/SPREAD of a rank's share of the tasks left
WINDOW = 0.2  # seconds over which the coordinator's load sets the batch size


class Batcher:
    """How many tasks the coordinator hands out per request.

    One while the coordinator is mostly idle: small runs and long tasks keep
    the finest balance and nothing changes for them. After a window of
    :data:`WINDOW` seconds in which serving requests kept it busy more than
    half the time the size doubles (up to ``max_batch``), after one below
    1/8 it halves: large runs of short tasks send fewer, larger messages.
    Whatever the size, a batch is at most 1/:data:`SPREAD` of an even share
    of the tasks left, so the last tasks go out one by one. Times are passed
    in, so benchmarks/queue_sim.py replays the same rule on simulated time.

    Parameters
    ----------
    ranks
        The ranks that compute tasks.
    max_batch
        The largest batch.
    """

    def __init__(self, ranks: int, max_batch: int = MAX_BATCH) -> None:
        self.ranks = ranks
        self.max_batch = max_batch
        self.k = 1
        self.start: float | None = None  # of the current window
        self.busy = 0.0  # serving, in the current window

    def size(self, left: int) -> int:
        """Tasks for the next request, with ``left`` tasks not handed out.

        Parameters
        ----------
        left
            Tasks not handed out yet.

        Returns
        -------
        int
            At least 1, at most ``max_batch`` and 1/:data:`SPREAD` of an even share of ``left``.
        """
        return max(1, min(self.k, left // (SPREAD * self.ranks)))

    def served(self, start: float, end: float) -> None:
        """One request was served from ``start`` to ``end`` (seconds, any clock).

        Parameters
        ----------
        start, end
            When serving the request began and ended.
        """
        if self.start is None:
            self.start = start
        self.busy += end - start
        if end - self.start >= WINDOW:
            load = self.busy / (end - self.start)
            if load > 0.5:
                self.k = min(2 * self.k, self.max_batch)
            elif load < 0.125:
                self.k = max(1, self.k // 2)
            self.start, self.busy = end, 0.0


class _Pending:
    """The tasks not handed out yet, taken from the front by both threads of rank 0."""

    def __init__(self, tasks: Sequence[Any]) -> None:
        self.tasks = list(tasks)
        self.next = 0
        self.lock = threading.Lock()

    def left(self) -> int:
        return len(self.tasks) - self.next

    def take(self, k: int) -> list:
        """The next ``k`` tasks (fewer at the end; none once all are out)."""
        with self.lock:
            batch = self.tasks[self.next : self.next + k]
            self.next += len(batch)
            return batch


def _serve(
    comm: MPI.Comm,
    pending: _Pending,
    batcher: Batcher,
    n_workers: int,
    on_result: Callable[[Any], None],
    poll: float,
) -> None:
    """Answer each request (a worker's last results) with its next batch; [] ends the worker.

    After a stop request (here, or in a worker's request) every batch is [].
    """
    status = MPI.Status()
    active = n_workers
    while active:
        # MPICH's Iprobe reports a message that has just arrived only on the call
        # after the one whose progress took it in: probe twice before sleeping
        if not (
            comm.Iprobe(source=MPI.ANY_SOURCE, tag=TAG, status=status)
            or comm.Iprobe(source=MPI.ANY_SOURCE, tag=TAG, status=status)
        ):
            time.sleep(poll)
            continue
        start = time.perf_counter()
        src = status.Get_source()
        results, signum = comm.recv(source=src, tag=TAG)
        if signum:
            interrupt.request(signum)  # a worker was stopped: so is the whole queue
        batch = [] if interrupt.requested() else pending.take(batcher.size(pending.left()))
        comm.send(batch, dest=src, tag=TAG)  # before on_result: the worker goes on meanwhile
        if not batch:
            active -= 1
        for result in results:
            on_result(result)
        if results:  # not the burst of empty first requests at the start: no steady load
            batcher.served(start, time.perf_counter())


def _call(work: Callable[[Any], Any], task: Any, comm: MPI.Comm) -> Any:
    """``work(task)``, or the end of every rank if it raises."""
    try:
        return work(task)
    except BaseException:
        abort(comm, f"task {task!r}")


def run_queue(
    tasks: Sequence[Any],
    work: Callable[[Any], Any],
    comm: MPI.Comm,
    on_result: Callable[[Any], None],
    *,
    root_computes: bool | None = None,
    max_batch: int = MAX_BATCH,
) -> None:
    """Run ``work(task)`` for every task over the ranks of ``comm`` (collective).

    Tasks are handed out in order; each result that is not None is passed to
    ``on_result`` on rank 0, one at a time. On more than one rank, an
    exception in ``work`` or ``on_result`` aborts every rank
    (:func:`chaints.parallel.collective.abort`). A stop request
    (:func:`chaints._util.interrupt.requested`) on any rank starts no more
    tasks: every rank returns once its task in flight is done (see the module
    docstring), with some tasks not run.

    Parameters
    ----------
    tasks
        The tasks, in the order to hand them out (needed on rank 0 only); each must
        pickle.
    work
        Runs one task on whichever rank it went to; its result must pickle.
    comm
        The ranks that share the tasks.
    on_result
        Rank 0: called with each result that is not None.
    root_computes
        Rank 0 computes tasks too (from its main thread, the coordinator in a helper
        thread); default: on at most :data:`ROOT_COMPUTES_MAX` ranks. Only if MPI
        allows threads (``MPI_THREAD_MULTIPLE``).
    max_batch
        The most tasks handed out per request (:class:`Batcher`).
    """
    rank, size = comm.Get_rank(), comm.Get_size()
    if size == 1:
        for task in tasks:
            if interrupt.requested():
                return
            result = work(task)
            if result is not None:
                on_result(result)
        return
    if rank != 0:
        try:
            _worker(work, comm)
        except BaseException:
            abort(comm, "worker")
        return
    if root_computes is None:
        root_computes = size <= ROOT_COMPUTES_MAX
    root_computes = root_computes and MPI.Query_thread() == MPI.THREAD_MULTIPLE
    pending = _Pending(tasks)
    batcher = Batcher(size - 1 + root_computes, max_batch)
    if not root_computes:
        try:
            _serve(comm, pending, batcher, size - 1, on_result, POLL)
        except BaseException:
            abort(comm, "coordinator")
        return
    result_lock = threading.Lock()

    def report(result: Any) -> None:
        if result is not None:
            with result_lock:
                on_result(result)

    def coordinator() -> None:
        try:
            _serve(comm, pending, batcher, size - 1, report, POLL_SHARED)
        except BaseException:
            abort(comm, "coordinator thread")

    switch = sys.getswitchinterval()
    sys.setswitchinterval(min(switch, SWITCH_INTERVAL))  # the coordinator waits less for the GIL
    try:
        thread = threading.Thread(target=coordinator, name="chaints-coordinator", daemon=True)
        thread.start()
        while not interrupt.requested() and (batch := pending.take(1)):
            report(_call(work, batch[0], comm))
        while thread.is_alive():
            thread.join(0.1)
    except BaseException:
        abort(comm, "main thread")
    finally:
        sys.setswitchinterval(switch)


def _worker(work: Callable[[Any], Any], comm: MPI.Comm) -> None:
    """Ask rank 0 for tasks, with the results of the last ones, until it sends none.

    Each request carries this rank's stop request (a signal number, or 0);
    after one, the rest of the batch is not started.
    """
    results: list = []
    while True:
        comm.send((results, interrupt.requested()), dest=0, tag=TAG)
        batch = comm.recv(source=0, tag=TAG)
        if not batch:
            return
        results = []
        for task in batch:
            if interrupt.requested():
                break
            r = _call(work, task, comm)
            if r is not None:
                results.append(r)
