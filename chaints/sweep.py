"""Run a study on MPI ranks: a dynamic queue, resume, failure records, progress.

``mpiexec -n N chaints sweep study.yaml`` (or without mpiexec: one process).

The queue. Cases differ in cost by orders of magnitude, so they are handed
out one at a time, most expensive first (:func:`chaints.study.estimated_cost`),
to whichever rank is free. Rank 0 coordinates from a helper thread (it
polls for requests with ``Iprobe`` and sleeps 10 ms in between, so it takes
no core) and computes cases in its main thread, so with ``-n 2`` both ranks
compute. Without ``MPI_THREAD_MULTIPLE`` rank 0 only coordinates. Every case
runs on ``PETSc.COMM_SELF``; what a case computes does not depend on the rank
that ran it, so the dataset is the same for any number of ranks.

Failures. ``run_case`` records a failed simulation (TS divergence, SNES
failure, ``max_steps``, ``max_wall``, an exception) as a complete case file
with ``status = "failed"`` and the reason; the sweep goes on. Anything else
that goes wrong on a rank (a bug, a full disk in the driver) aborts the MPI
job (``MPI_Abort``) so that no rank waits forever.

Resume. A case whose file ``case-<hash>.h5`` is complete
(:func:`chaints.casefile.is_complete`) and stores the same resolved
parameters is skipped; failed cases count as done too (``--restart``
recomputes everything). Case files are written to a temporary name and
renamed, so a job killed at any moment loses at most the cases in flight.
"""

from __future__ import annotations

import json
import math
import shlex
import sys
import threading
import time
import traceback
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

from .case import InputError
from .cli import EXIT_FAILED, EXIT_INPUT, EXIT_OK
from .study import Study, StudyCase, by_cost, case_json, load_study, parse_slice

# casefile, metrics and run import petsc4py.PETSc, which initialises PETSc (and MPI,
# without threads) on import: they are imported inside the functions, after
# mpi4py has initialised MPI with MPI_THREAD_MULTIPLE and options.init() has
# put the command line's PETSc options in the database.

TAG = 77
POLL = 0.01          # seconds between the coordinator's probes


# ------------------------------------------------------------ case files

def case_attrs(study: Study, sc: StudyCase, petsc_args: list[str]) -> dict[str, Any]:
    """Root attributes a case file carries so that ``chaints merge`` needs nothing else."""
    return {
        "case_hash": sc.hash,
        "case_json": case_json(sc.case),
        "study_name": study.name,
        "study": study.text,
        "study_definition": study.definition_json(),
        "sweep_index": list(sc.sweep_index),
        "sweep_coords": json.dumps(sc.coords),
        "petsc_options": list(petsc_args),
    }


def case_path(study: Study, sc: StudyCase) -> Path:
    return study.output / sc.filename


def is_done(path: Path, sc: StudyCase) -> bool:
    """A complete case file of exactly this case (same resolved parameters)."""
    from . import casefile

    if not path.exists() or not casefile.is_complete(path):
        return False
    try:
        attrs = casefile.read_summary(path)["attrs"]
    except (OSError, KeyError, ValueError):
        return False
    return attrs.get("case_json") == case_json(sc.case)


STALE_AGE = 120.0    # seconds: a temporary case file untouched this long is a dead writer's


def _clean_stale(study: Study, cases: list[StudyCase]) -> None:
    """Remove temporary files a killed run left for these cases (never another slice's).

    Only files untouched for :data:`STALE_AGE`: a live writer (another sweep
    on the same folder) finishes a file in well under that.
    """
    now = time.time()
    for sc in cases:
        for tmp in study.output.glob(f".{sc.filename}.*.tmp"):
            try:
                if now - tmp.stat().st_mtime > STALE_AGE:
                    tmp.unlink()
            except FileNotFoundError:
                pass


def run_one(study: Study, sc: StudyCase, petsc_args: list[str], rank: int) -> dict[str, Any]:
    """Run one case into its file; a small record of the outcome for rank 0."""
    from . import casefile
    from .metrics import undefined
    from .run import run_case

    path = case_path(study, sc)
    t0 = time.perf_counter()
    metrics = {}
    try:
        res = run_case(sc.case, path, extra_attrs=case_attrs(study, sc, petsc_args))
        status, reason, metrics = res.status, res.reason, res.metrics
    except Exception as err:  # run_case itself failed (e.g. writing): record it, go on
        status = "failed"
        reason = f"{type(err).__name__}: {err}"
        try:
            casefile.write(path, params=sc.case.resolved(), arrays={},
                           metrics=undefined(),
                           solver={"wall_time": time.perf_counter() - t0}, status=status,
                           reason=reason, extra_attrs=case_attrs(study, sc, petsc_args))
        except Exception:
            pass
    return {"index": sc.index, "status": status, "reason": reason, "rank": rank,
            "wall": time.perf_counter() - t0, "skipped": False,
            "fall_ratio": float(metrics.get("fall_ratio", math.nan))}


# ------------------------------------------------------------ progress

def _hms(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


class Progress:
    """Rank 0's view: done/total, failed, elapsed and ETA; tqdm on a terminal, log lines otherwise.

    The ETA weighs the cases by their estimated cost (the longest run first).
    """

    def __init__(self, study: Study, todo: list[StudyCase], mode: str = "auto",
                 stream=None) -> None:
        self.stream = stream or sys.stderr
        if mode == "auto":
            mode = "bar" if getattr(self.stream, "isatty", lambda: False)() else "log"
        self.enabled = mode != "none"
        self.cost = {sc.index: sc.cost for sc in todo}
        self.label = {sc.index: sc.label() for sc in todo}
        self.total = len(todo)
        self.total_cost = sum(self.cost.values()) or 1.0
        self.done = self.failed = 0
        self.done_cost = 0.0
        self.t0 = time.perf_counter()
        self.lock = threading.Lock()
        self.bar = None
        if mode == "bar" and self.total:
            from tqdm import tqdm
            self.bar = tqdm(total=self.total, desc=study.name, unit="case", file=self.stream,
                            dynamic_ncols=True)

    def eta(self) -> float:
        if self.done_cost <= 0:
            return math.nan
        el = time.perf_counter() - self.t0
        return el * (self.total_cost - self.done_cost) / self.done_cost

    def update(self, rec: dict[str, Any]) -> None:
        with self.lock:
            self.done += 1
            self.failed += rec["status"] != "ok"
            self.done_cost += self.cost.get(rec["index"], 0.0)
            if not self.enabled:
                return
            el = time.perf_counter() - self.t0
            if self.bar is not None:
                self.bar.set_postfix(failed=self.failed, eta=_hms(self.eta()), refresh=False)
                self.bar.update(1)
                if rec["status"] != "ok":
                    self.bar.write(f"  failed: {self.label.get(rec['index'], '')}: {rec['reason']}")
            else:
                line = (f"[{self.done}/{self.total}] failed {self.failed}, elapsed {_hms(el)}, "
                        f"ETA {_hms(self.eta())} | {self.label.get(rec['index'], '')}: "
                        f"{rec['status']} in {rec['wall']:.1f} s on rank {rec['rank']}")
                if rec["status"] != "ok":
                    line += f" ({rec['reason']})"
                print(line, file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# ------------------------------------------------------------ the queue

def _abort(comm, where: str) -> None:
    """Print the traceback and end every rank: an error must never leave a rank waiting."""
    sys.stderr.write(f"chaints sweep: fatal error on rank {comm.Get_rank()} ({where}):\n"
                     + traceback.format_exc())
    sys.stderr.flush()
    comm.Abort(1)


def _serve(comm, queue: list[StudyCase], lock: threading.Lock, n_workers: int,
           on_result: Callable[[dict], None]) -> None:
    """Rank 0's coordinator: answer each worker's request (with its last result) by the next case."""
    from mpi4py import MPI

    status = MPI.Status()
    active = n_workers
    while active:
        if not comm.Iprobe(source=MPI.ANY_SOURCE, tag=TAG, status=status):
            time.sleep(POLL)
            continue
        src = status.Get_source()
        rec = comm.recv(source=src, tag=TAG)
        if rec is not None:
            on_result(rec)
        with lock:
            nxt = queue.pop(0).index if queue else None
        comm.send(nxt, dest=src, tag=TAG)
        if nxt is None:
            active -= 1


def execute(study: Study, todo: list[StudyCase], petsc_args: list[str], comm,
            on_result: Callable[[dict], None]) -> None:
    """Run ``todo`` (most expensive first) over the ranks of ``comm``; rank 0 gets every result."""
    from mpi4py import MPI

    rank, size = comm.Get_rank(), comm.Get_size()
    by_index = {sc.index: sc for sc in study.cases}
    if size == 1:
        for sc in by_cost(todo):
            on_result(run_one(study, sc, petsc_args, rank))
        return
    if rank == 0:
        queue = by_cost(todo)
        lock = threading.Lock()
        if MPI.Query_thread() < MPI.THREAD_MULTIPLE:   # coordinate only
            _serve(comm, queue, lock, size - 1, on_result)
            return
        serve_lock = threading.Lock()

        def safe_result(rec):
            with serve_lock:
                on_result(rec)

        def coordinator():
            try:
                _serve(comm, queue, lock, size - 1, safe_result)
            except BaseException:
                _abort(comm, "coordinator thread")

        th = threading.Thread(target=coordinator, name="chaints-coordinator", daemon=True)
        th.start()
        while True:
            with lock:
                sc = queue.pop(0) if queue else None
            if sc is None:
                break
            safe_result(run_one(study, sc, petsc_args, rank))
        while th.is_alive():
            th.join(0.1)
    else:
        rec = None
        while True:
            comm.send(rec, dest=0, tag=TAG)
            idx = comm.recv(source=0, tag=TAG)
            if idx is None:
                break
            rec = run_one(study, by_index[idx], petsc_args, rank)


def _quiet_barrier(comm) -> None:
    """A barrier that sleeps while it waits (MPICH's blocking one spins a core)."""
    req = comm.Ibarrier()
    while not req.Test():
        time.sleep(0.05)


# ------------------------------------------------------------ the command

def history_line(argv: list[str] | None = None, size: int = 1) -> str:
    """``<UTC time>: chaints <args>`` (with the rank count), for the dataset's ``history``."""
    now = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    args = list(sys.argv[1:] if argv is None else argv)
    line = f"{now}: " + shlex.join(["chaints", *args])
    return line + (f" (on {size} MPI ranks)" if size > 1 else "")


def _summary_rows(study: Study, cases: list[StudyCase], records: dict[int, dict]) -> list[dict]:
    from . import casefile

    rows = []
    for sc in cases:
        rec = records.get(sc.index)
        if rec is None:  # skipped: already done
            path = case_path(study, sc)
            try:
                s = casefile.read_summary(path)
                rec = {"status": s["status"], "reason": s["reason"], "rank": "-",
                       "wall": float(s["solver"].get("wall_time", math.nan)), "skipped": True,
                       "fall_ratio": s["metrics"].get("fall_ratio", math.nan)}
            except (OSError, KeyError, ValueError):
                rec = {"status": "missing", "reason": "no case file", "rank": "-",
                       "wall": math.nan, "skipped": True, "fall_ratio": math.nan}
        rows.append({"case": sc.label(), "file": sc.filename, **rec})
    return rows


def format_table(rows: list[dict], limit: int = 60) -> str:
    """The end-of-sweep table: one line a case (only failed ones beyond ``limit`` rows)."""
    shown = rows if len(rows) <= limit else [r for r in rows if r["status"] != "ok"]
    w = max([len("case")] + [len(r["case"]) for r in shown])
    out = [f"{'case':<{w}}  {'status':<7} {'fall_ratio':>10} {'wall s':>7} {'run':>7}  reason"]
    for r in shown:
        fr = r["fall_ratio"]
        fr = "nan" if fr is None or not math.isfinite(fr) else f"{fr:.5f}"
        run = "skipped" if r["skipped"] else f"rank {r['rank']}"
        wall = r["wall"]
        wall = "-" if not math.isfinite(wall) else f"{wall:.1f}"
        out.append(f"{r['case']:<{w}}  {r['status']:<7} {fr:>10} {wall:>7} {run:>7}  {r['reason']}")
    if len(rows) > limit:
        out.append(f"({len(rows) - len(shown)} ok cases not shown)")
    return "\n".join(out)


def main(study_path: str | Path, *, petsc_args: list[str], output: str | Path | None = None,
         restart: bool = False, slice_spec: str | None = None, progress: str = "auto",
         argv: list[str] | None = None) -> int:
    """``chaints sweep``: validate, run the queue, write the dataset (rank 0); the exit status."""
    from mpi4py import MPI

    comm = MPI.COMM_WORLD.Dup()
    rank, size = comm.Get_rank(), comm.Get_size()

    # 1. validate on rank 0, before anything runs; every rank learns the outcome
    payload: Any = None
    if rank == 0:
        try:
            study = load_study(study_path, output=output)
            part = study.cases if slice_spec is None else study.slice(*parse_slice(slice_spec))
            payload = ("ok", study, [sc.index for sc in part])
        except InputError as err:
            payload = ("error", str(err), None)
    payload = comm.bcast(payload, root=0)
    if payload[0] == "error":
        if rank == 0:
            raise InputError(payload[1])
        return EXIT_INPUT
    _, study, part_idx = payload
    part = [study.cases[i] for i in part_idx]

    from .options import init
    init(petsc_args)

    try:
        from .problem import warm_up
        if rank == 0:
            warm_up()
        if size > 1:
            comm.Barrier()
            if rank != 0:
                warm_up()

        # 2. rank 0 decides what is left to do
        todo_idx = None
        if rank == 0:
            study.output.mkdir(parents=True, exist_ok=True)
            _clean_stale(study, part)
            todo_idx = [sc.index for sc in part
                        if restart or not is_done(case_path(study, sc), sc)]
        todo_idx = comm.bcast(todo_idx, root=0)
        todo = [study.cases[i] for i in todo_idx]

        records: dict[int, dict] = {}
        prog = None
        if rank == 0:
            where = "" if slice_spec is None else f" (slice {slice_spec})"
            print(f"chaints sweep {study.name}{where}: {len(part)} cases, "
                  f"{len(part) - len(todo)} already done, {len(todo)} to run on {size} "
                  f"rank{'s' if size > 1 else ''}; output {study.output}",
                  file=sys.stderr, flush=True)
            prog = Progress(study, todo, mode=progress)

        def on_result(rec):
            records[rec["index"]] = rec
            prog.update(rec)

        t0 = time.perf_counter()
        execute(study, todo, petsc_args, comm, on_result)

        code = EXIT_OK
        if rank == 0:
            prog.close()
            wall = time.perf_counter() - t0
            rows = _summary_rows(study, part, records)
            print(format_table(rows))
            failed = sum(r["status"] != "ok" for r in rows)
            print(f"{len(rows)} cases: {len(todo)} run, {len(rows) - len(todo)} skipped, "
                  f"{failed} failed; wall {wall:.1f} s on {size} rank{'s' if size > 1 else ''}")
            if slice_spec is None:
                from .dataset import build
                path = build(study, history=history_line(argv, size), petsc_options=petsc_args)
                print(f"dataset: {path}")
            else:
                print(f"slice {slice_spec} done; when every slice is: chaints merge {study.output}")
            code = EXIT_FAILED if failed else EXIT_OK
        if size > 1:
            _quiet_barrier(comm)
            code = comm.bcast(code, root=0)
        return code
    except BaseException:
        if size == 1:
            raise
        _abort(comm, "sweep")
        return EXIT_FAILED  # not reached
