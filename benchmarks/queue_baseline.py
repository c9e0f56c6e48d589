"""The task queue as it was before issue 8 (chaints/parallel/queue.py at 90ff42c), kept unchanged.

benchmarks/queue_scale.py measures it as the "before" of the change.

A dynamic task queue over the ranks of an MPI communicator (mpi4py).

Tasks differ in cost by orders of magnitude, so they are handed out one at
a time, in the order given (most expensive first, by the caller), to
whichever rank asks. Rank 0 coordinates from a helper thread that polls for
requests with ``Iprobe`` and sleeps :data:`POLL` in between (so it takes no
core) while its main thread computes tasks too; with ``-n 2`` both ranks
compute. Without ``MPI_THREAD_MULTIPLE`` rank 0 only coordinates. A worker's
request carries its previous result, so results reach rank 0 without extra
messages. An exception on any rank ends every rank (``MPI_Abort``): no rank
is ever left waiting.

Nothing here knows what a task is: :mod:`chaints.parallel.sweep` passes case indices.
"""

from __future__ import annotations

import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from typing import Any

from mpi4py import MPI

TAG = 77
POLL = 0.01  # seconds between the coordinator's probes


def abort(comm: MPI.Comm, where: str) -> None:
    """Print the current traceback and end every rank of ``comm``."""
    sys.stderr.write(
        f"chaints: fatal error on rank {comm.Get_rank()} ({where}):\n" + traceback.format_exc()
    )
    sys.stderr.flush()
    comm.Abort(1)


def _serve(
    comm: MPI.Comm,
    pending: list,
    lock: threading.Lock,
    n_workers: int,
    on_result: Callable[[Any], None],
) -> None:
    """Answer each worker's request (carrying its last result) with the next task, or None."""
    status = MPI.Status()
    active = n_workers
    while active:
        if not comm.Iprobe(source=MPI.ANY_SOURCE, tag=TAG, status=status):
            time.sleep(POLL)
            continue
        src = status.Get_source()
        result = comm.recv(source=src, tag=TAG)
        if result is not None:
            on_result(result)
        with lock:
            task = pending.pop(0) if pending else None
        comm.send(task, dest=src, tag=TAG)
        if task is None:
            active -= 1


def run_queue(
    tasks: Sequence[Any],
    work: Callable[[Any], Any],
    comm: MPI.Comm,
    on_result: Callable[[Any], None],
) -> None:
    """Run ``work(task)`` for every task over the ranks of ``comm``.

    ``tasks`` (needed on rank 0 only) are handed out in order; each result
    (not None) is passed to ``on_result`` on rank 0, one at a time.
    """
    rank, size = comm.Get_rank(), comm.Get_size()
    if size == 1:
        for task in tasks:
            on_result(work(task))
        return
    if rank != 0:
        result = None
        while True:
            comm.send(result, dest=0, tag=TAG)
            task = comm.recv(source=0, tag=TAG)
            if task is None:
                return
            result = work(task)
    pending = list(tasks)
    lock = threading.Lock()
    if MPI.Query_thread() < MPI.THREAD_MULTIPLE:  # coordinate only
        _serve(comm, pending, lock, size - 1, on_result)
        return
    result_lock = threading.Lock()

    def report(result: Any) -> None:
        with result_lock:
            on_result(result)

    def coordinator() -> None:
        try:
            _serve(comm, pending, lock, size - 1, report)
        except BaseException:
            abort(comm, "coordinator thread")

    thread = threading.Thread(target=coordinator, name="chaints-coordinator", daemon=True)
    thread.start()
    while True:
        with lock:
            task = pending.pop(0) if pending else None
        if task is None:
            break
        report(work(task))
    while thread.is_alive():
        thread.join(0.1)


def quiet_barrier(comm: MPI.Comm) -> None:
    """A barrier that sleeps while it waits (MPICH's blocking one spins a core)."""
    req = comm.Ibarrier()
    while not req.Test():
        time.sleep(0.05)
