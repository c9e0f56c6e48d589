"""The task queue (parallel.queue): every task once, results to rank 0, order, batches, abort.

The MPI tests run a small script under ``mpiexec -n N`` (oversubscribed on
a small machine); they check behaviour, not speed (benchmarks/queue_scale.py
measures that). Nothing here depends on how fast the machine is: which ranks
compute is made certain by a rendezvous (each rank's first task waits until
every rank expected to compute holds one), the order by the coordinator's own
hand-out log, and a hang by the generous cap of the subprocess.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from _sweeputil import MPIEXEC, env

SCRIPT = r"""
import json, os, sys, time
import mpi4py
args = json.loads(sys.argv[1])
if args.get("serialized"):
    mpi4py.rc.thread_level = "serialized"
from mpi4py import MPI
from chaints.parallel import queue

world = MPI.COMM_WORLD
rank = world.Get_rank()


class Logged:
    # the communicator, logging the batches a worker receives
    def __init__(self, comm):
        self.comm, self.batches = comm, []

    def __getattr__(self, name):
        return getattr(self.comm, name)

    def recv(self, *a, **kw):
        batch = self.comm.recv(*a, **kw)
        self.batches.append(batch)
        return batch


handed = []  # rank 0: every batch the queue takes from its pending tasks, in order
if rank == 0:
    take = queue._Pending.take

    def logged_take(self, k):
        batch = take(self, k)
        if batch:
            handed.append(batch)
        return batch

    queue._Pending.take = logged_take

arrived = False


def rendezvous():
    # a rank's first task waits until every rank in args["meet"] holds a task: then each of
    # them computes at least one, whatever the machine's load (cap: RENDEZVOUS_CAP s)
    global arrived
    if arrived or "meet" not in args:
        return
    arrived = True
    folder = args["folder"]
    open(os.path.join(folder, f"rank-{rank}"), "w").close()
    want = {f"rank-{r}" for r in args["meet"]}
    deadline = time.monotonic() + RENDEZVOUS_CAP
    while not want <= set(os.listdir(folder)):
        if time.monotonic() > deadline:
            raise RuntimeError(f"rendezvous: {sorted(os.listdir(folder))} of {sorted(want)}")
        time.sleep(0.01)


def work(task):
    if rank == args.get("fail_rank"):
        raise RuntimeError("injected failure in a task")
    rendezvous()
    time.sleep(args.get("sleep", 0.0))
    return {"task": task, "rank": rank}


got = []


def on_result(rec):
    if len(got) == args.get("fail_result"):
        raise RuntimeError("injected failure in on_result")
    time.sleep(args.get("slow_result", 0.0))
    got.append(rec)


comm = Logged(world) if rank else world
kw = {k: args[k] for k in ("root_computes", "max_batch") if k in args}
tasks = list(range(args["tasks"])) if rank == 0 else []
queue.run_queue(tasks, work, comm, on_result, **kw)
batches = world.gather(comm.batches if rank else [], root=0)
if rank == 0:
    out = {"got": got, "batches": batches, "handed": handed, "spread": queue.SPREAD}
    print("RESULT " + json.dumps(out))
"""

#: seconds a rank waits at the rendezvous before the script fails (a generous cap: the
#: ranks normally meet within milliseconds, oversubscribed and loaded within seconds)
RENDEZVOUS_CAP = 240
#: seconds before a launch counts as hung
LAUNCH_CAP = 600


def launch(tmp_path, ranks: int, meet=None, **args) -> subprocess.CompletedProcess:
    """Run the script on ``ranks`` ranks; ``meet``: the ranks that must each compute a task."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    script = tmp_path / "queue_script.py"
    script.write_text(SCRIPT.replace("RENDEZVOUS_CAP", str(RENDEZVOUS_CAP)))
    if meet is not None:
        folder = tmp_path / "rendezvous"
        folder.mkdir()
        args.update(meet=sorted(meet), folder=str(folder))
    cmd = [MPIEXEC, "-n", str(ranks), sys.executable, str(script), json.dumps(args)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=LAUNCH_CAP, env=env())


def result(proc: subprocess.CompletedProcess) -> dict:
    assert proc.returncode == 0, proc.stdout + proc.stderr
    line = next(x for x in proc.stdout.splitlines() if x.startswith("RESULT "))
    return json.loads(line[len("RESULT ") :])


def assert_each_once(out: dict, tasks: int) -> None:
    assert sorted(r["task"] for r in out["got"]) == list(range(tasks))


@pytest.mark.parametrize("ranks", [1, 2, 3, 8])
@pytest.mark.mpi
@pytest.mark.slow
def test_every_task_runs_once_and_every_result_arrives(tmp_path, ranks):
    # rank 0 computes too on up to ROOT_COMPUTES_MAX ranks: every rank takes a task
    out = result(launch(tmp_path, ranks, meet=range(ranks), tasks=40))
    assert_each_once(out, 40)
    assert {r["rank"] for r in out["got"]} == set(range(ranks))


@pytest.mark.parametrize(("ranks", "tasks"), [(8, 3), (8, 0), (2, 0), (1, 0)])
@pytest.mark.mpi
@pytest.mark.slow
def test_more_ranks_than_tasks_and_no_tasks(tmp_path, ranks, tasks):
    out = result(launch(tmp_path, ranks, tasks=tasks, sleep=0.01))
    assert_each_once(out, tasks)


@pytest.mark.mpi
@pytest.mark.slow
def test_without_thread_multiple_rank_0_only_coordinates(tmp_path):
    out = result(launch(tmp_path, 3, meet={1, 2}, tasks=20, serialized=True))
    assert_each_once(out, 20)
    assert {r["rank"] for r in out["got"]} == {1, 2}


@pytest.mark.mpi
@pytest.mark.slow
def test_rank_0_computes_only_if_asked(tmp_path):
    out = result(launch(tmp_path / "no", 3, meet={1, 2}, tasks=20, root_computes=False))
    assert {r["rank"] for r in out["got"]} == {1, 2}
    out = result(launch(tmp_path / "yes", 3, meet={0, 1, 2}, tasks=20, root_computes=True))
    assert {r["rank"] for r in out["got"]} == {0, 1, 2}


@pytest.mark.mpi
@pytest.mark.slow
def test_tasks_are_handed_out_in_the_given_order(tmp_path):
    """Tasks 0, 1, 2, ... leave the coordinator in that order, each once, whoever takes them."""
    ranks, tasks = 4, 60
    out = result(launch(tmp_path, ranks, tasks=tasks, sleep=0.01))
    assert [t for batch in out["handed"] for t in batch] == list(range(tasks))
    assert_each_once(out, tasks)


@pytest.mark.mpi
@pytest.mark.slow
def test_a_loaded_coordinator_batches_and_ends_with_single_tasks(tmp_path):
    """A slow on_result keeps the coordinator busy: batches grow, all tasks go out once,
    each batch is consecutive tasks within the rule's bounds, the last ones single."""
    ranks, tasks, max_batch = 4, 600, 8
    out = result(launch(tmp_path, ranks, tasks=tasks, slow_result=0.003, max_batch=max_batch))
    assert_each_once(out, tasks)
    batches = [b for worker in out["batches"][1:] for b in worker if b]
    handed = sorted(t for b in batches for t in b)
    from_root = {r["task"] for r in out["got"] if r["rank"] == 0}
    assert sorted(handed + sorted(from_root)) == list(range(tasks))
    share = out["spread"] * ranks  # rank 0 computes too: 4 computing ranks
    for b in batches:
        assert b == list(range(b[0], b[0] + len(b)))
        # +1: rank 0's own thread may take a task between the count and the batch
        assert len(b) <= max(1, min(max_batch, (tasks - b[0] + 1) // share))
    assert max(len(b) for b in batches) > 1
    assert all(len(b) == 1 for b in batches if b[-1] >= tasks - share)


@pytest.mark.parametrize(
    ("args", "where"),
    [
        ({"fail_rank": 2}, "fatal error on rank 2 (task "),
        ({"fail_rank": 0}, "fatal error on rank 0 (task "),
        # rank 0's two threads both pass results on
        ({"fail_result": 5}, "fatal error on rank 0 ("),
        ({"fail_result": 5, "serialized": True}, "fatal error on rank 0 (coordinator)"),
    ],
    ids=["worker", "rank-0-task", "on_result", "on_result-coordinating-only"],
)
@pytest.mark.mpi
@pytest.mark.slow
def test_an_exception_anywhere_aborts_every_rank(tmp_path, args, where):
    # a rank left waiting would hang the job: launch's cap (LAUNCH_CAP) fails the test then
    proc = launch(tmp_path, 4, tasks=200, sleep=0.01, **args)
    assert proc.returncode != 0
    assert where in proc.stderr and "injected failure" in proc.stderr, proc.stderr
    if where.endswith("("):
        assert "(coordinator thread)" in proc.stderr or "(main thread)" in proc.stderr
    assert "RESULT" not in proc.stdout


@pytest.mark.mpi
def test_one_rank_runs_in_order_and_raises_normally():
    from mpi4py import MPI

    from chaints.parallel.queue import run_queue

    got = []
    run_queue(range(5), lambda t: None if t == 3 else t * 10, MPI.COMM_SELF, got.append)
    assert got == [0, 10, 20, 40]  # None results are not passed on
    with pytest.raises(ValueError):
        run_queue([1], lambda t: int("x"), MPI.COMM_SELF, got.append)


@pytest.mark.mpi
def test_batch_size_follows_the_coordinators_load():
    from chaints.parallel.queue import SPREAD, WINDOW, Batcher

    left = 10**6
    light = Batcher(ranks=10, max_batch=8)
    for i in range(5):  # requests of 1 % of a window, two windows apart
        light.served(2 * i * WINDOW, (2 * i + 0.01) * WINDOW)
    assert light.size(left) == 1
    b = Batcher(ranks=10, max_batch=8)
    sizes = []
    for i in range(4):  # busy all the time: doubles each window up to max_batch
        b.served(1.5 * i * WINDOW, 1.5 * (i + 1) * WINDOW)
        sizes.append(b.size(left))
    assert sizes == [2, 4, 8, 8]
    b.served(8 * WINDOW, 8.01 * WINDOW)  # idle again: halves
    assert b.size(left) == 4
    # whatever the load, at most 1/SPREAD of an even share of what is left, at least 1
    assert b.size(3 * SPREAD * 10) == 3
    assert b.size(SPREAD * 10 - 1) == 1
    assert b.size(0) == 1
