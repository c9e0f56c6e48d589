"""The MPI side of benchmarks/queue_scale.py: one queue run, its numbers as JSON from rank 0.

    mpiexec -n P python benchmarks/queue_child.py '{"kind": "dispatch", ...}'

``kind`` "dispatch": trivially cheap tasks on the workers, so that the
coordinator's costs show. ``kind`` "replay": tasks that sleep for given
costs (time.sleep takes no core, so 8 ranks on 2 cores behave like 8
cores). ``impl`` is "new" (chaints.parallel.queue) or "baseline"
(benchmarks/queue_baseline.py). ``root`` says what rank 0's own tasks do:
"coord" (rank 0 only coordinates), "sleep", "python" (a pure-Python loop
that holds the GIL) or "numba" (numba kernels of about 0.1 ms, which hold
it too, called from a Python loop like the solver's callbacks).
``min_batch`` forces batches of that size (the load here is too low to grow
them). ``kind`` "sweep": ``chaints sweep`` (``argv``) with the queue of
``impl``.
"""

from __future__ import annotations

import json
import pickle
import sys
import time
from collections.abc import Callable
from pathlib import Path

import mpi4py

CFG = json.loads(sys.argv[1])
if CFG.get("root") == "coord" and CFG["impl"] == "baseline":
    mpi4py.rc.thread_level = "serialized"  # the baseline's only way to keep rank 0 out
import numpy as np  # noqa: E402
from mpi4py import MPI  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
perf = time.perf_counter


class Timed:
    """``comm`` for the queue, timing its messages: the coordinator's service, a worker's wait.

    A service runs from the coordinator's ``recv`` of a request to its next
    ``Iprobe`` (recv, the next batch, send, on_result); a worker's round
    trip from its ``send`` of a request to the end of the ``recv`` of the
    reply; a poll cycle from a probe that found nothing to the next one
    after a sleep (the sleep and, while rank 0 computes, the wait for the
    GIL). The wrapper adds well under a microsecond per call.
    """

    def __init__(self, comm: MPI.Comm) -> None:
        self._comm = comm
        self._root = comm.Get_rank() == 0
        self._t: float | None = None
        self._empty: float | None = None  # when the last probe found nothing
        self.times: list[float] = []
        self.cycles: list[float] = []

    def __getattr__(self, name: str):
        return getattr(self._comm, name)

    def Iprobe(self, *args, **kw):
        now = perf()
        if self._t is not None:
            self.times.append(now - self._t)
            self._t = None
        if self._empty is not None and now - self._empty > 1e-4:  # not the second probe
            self.cycles.append(now - self._empty)
        found = self._comm.Iprobe(*args, **kw)
        self._empty = None if found else perf()
        return found

    def recv(self, *args, **kw):
        if self._root:
            self._t = perf()
        out = self._comm.recv(*args, **kw)
        if not self._root:
            self.times.append(perf() - self._t)
        return out

    def send(self, *args, **kw):
        if not self._root:
            self._t = perf()
        return self._comm.send(*args, **kw)


def record(kind: str, rank: int) -> dict:
    """A result record: the sweep's (~100 B) or one with metrics and two series (~25 KB)."""
    rec = {
        "index": 0,
        "status": "ok",
        "reason": "",
        "rank": rank,
        "wall": 0.5,
        "skipped": False,
        "fall_ratio": 0.9,
    }
    if kind == "25KB":
        rng = np.random.default_rng(rank)
        rec["metrics"] = {f"metric_{j}": float(j) for j in range(40)}
        rec["tip_y"] = rng.random(1401)
        rec["support_tension"] = rng.random(1401)
    return rec


def hold_gil_python(seconds: float) -> None:
    """Busy for ``seconds`` in pure Python (holds the GIL, yields it at the switch interval)."""
    end = perf() + seconds
    x = 0
    while perf() < end:
        x += 1


def hold_gil_numba() -> Callable[[float], None]:
    """``busy(seconds)`` in numba kernels of ~0.1 ms each (no nogil: they hold the GIL)."""
    import numba

    @numba.njit(cache=False)
    def kernel(n):
        s = 0.0
        for i in range(n):
            s += np.sin(i * 1e-3)
        return s

    kernel(10)
    t0 = perf()
    kernel(100_000)
    n = max(1, int(100_000 * 1e-4 / (perf() - t0)))

    def busy(seconds: float) -> None:
        end = perf() + seconds
        while perf() < end:
            kernel(n)

    return busy


def sweep() -> int:
    """``chaints sweep`` with this run's queue."""
    import chaints.parallel.sweep
    from chaints.cli import main as cli

    if CFG["impl"] == "baseline":
        from benchmarks.queue_baseline import run_queue

        chaints.parallel.sweep.run_queue = run_queue
    return cli(["sweep", *CFG["argv"]])


def main() -> None:
    world = MPI.COMM_WORLD
    rank, size = world.Get_rank(), world.Get_size()
    if CFG["impl"] == "new":
        from chaints.parallel import queue

        run_queue = queue.run_queue
        kw = {"root_computes": CFG["root"] != "coord"}
        if "max_batch" in CFG:
            kw["max_batch"] = CFG["max_batch"]
        if "min_batch" in CFG:  # batches of this size whatever the load, to time them
            queue.Batcher.size = lambda self, left: max(1, min(CFG["min_batch"], left))
    else:
        from benchmarks.queue_baseline import run_queue

        kw = {}
    busy = {"python": hold_gil_python, "sleep": time.sleep}.get(CFG["root"])
    if CFG["root"] == "numba":
        busy = hold_gil_numba()
    rec = record(CFG.get("record", "100B"), rank)
    if CFG["kind"] == "dispatch":
        tasks = list(range(CFG["tasks"]))

        def work(i):
            if rank == 0:
                busy(CFG["root_task"])
            return {**rec, "index": i}

    else:
        costs = np.load(CFG["costs"]) * CFG.get("scale", 1.0)
        tasks = [int(i) for i in np.load(CFG["order"])]

        def work(i):
            t0 = perf()
            (busy if rank == 0 else time.sleep)(costs[i])
            return {**rec, "index": i, "t0": t0, "t1": perf()}

    comm = Timed(world)
    got: list[dict] = []
    world.Barrier()
    t0, c0 = perf(), time.process_time()
    run_queue(tasks, work, comm, got.append, **kw)
    wall, cpu = perf() - t0, time.process_time() - c0
    times = world.gather(comm.times, root=0)
    if rank != 0:
        return
    assert sorted(r["index"] for r in got) == sorted(tasks), "a task lost or run twice"
    service = np.array(times[0] or [np.nan])
    rtt = np.array([x for t in times[1:] for x in t] or [np.nan])
    out = {
        **CFG,
        "ranks": size,
        "wall": wall,
        "cpu": cpu,
        "results": len(got),
        "requests": len(rtt),
        "record_bytes": len(pickle.dumps(rec, protocol=5)),
        "service_med": float(np.median(service)),
        "service_mean": float(np.mean(service)),
        "rtt_med": float(np.median(rtt)),
        "rtt_mean": float(np.mean(rtt)),
        "poll_cycle": float(np.median(comm.cycles)) if comm.cycles else float("nan"),
        "rank0_tasks": sum(r["rank"] == 0 for r in got),
    }
    if CFG["kind"] == "replay":
        out["first_start"] = min(r["t0"] for r in got) - t0
        out["overshoot"] = float(np.median([r["t1"] - r["t0"] - costs[r["index"]] for r in got]))
    print("RESULT " + json.dumps(out), flush=True)


if CFG["kind"] == "sweep":
    sys.exit(sweep())
main()
