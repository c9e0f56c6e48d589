"""Run a study: every case into its file over MPI ranks, resume, then the dataset.

``mpiexec -n N chaints sweep study.yaml``, or :func:`run_study` from Python
on any communicator. What is done is decided by the output folder
(:class:`chaints.store.folder.Results`: the ranks' ledger, else the case files): a
rerun skips every case whose file is complete,
failed ones included (``restart=True`` recomputes all); files are written
under a temporary name and renamed, so a job killed at any moment loses at
most the cases in flight. Cases run most expensive first
(:func:`chaints.schema.study.estimated_cost`) through :func:`chaints.parallel.queue.run_queue`,
each on ``PETSc.COMM_SELF``: what a case computes does not depend on the
rank that ran it, so the dataset is the same for any number of ranks.

A failed simulation (TS divergence, SNES failure, ``max_steps``,
``max_wall``, an exception inside the case) is a complete case file with
``status = "failed"`` and its reason, and the sweep goes on. Anything else
that goes wrong on a rank aborts the MPI job.

A signal (SIGINT, SIGTERM, SIGUSR1: :mod:`chaints._util.interrupt`) on any rank
stops the sweep within a step of each case in flight: those cases are not
written and not recorded (a rerun computes them), every rank's ledger is
flushed, no dataset is built, and every rank raises
:class:`~chaints.errors.Interrupted` (its ``message`` on rank 0 says what
was kept).

PETSc options given as ``petsc_args`` reach every case; for options read at
PETSc's start (``-log_view``) call :func:`chaints.solver.options.init` before
importing this module.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from mpi4py import MPI

from .._util import interrupt
from .._util.atomicfile import WriteError
from .._util.provenance import history_line
from ..errors import InputError, Interrupted, OutputError
from ..model import metrics
from ..model.state import warm_up
from ..schema.box import box_summary
from ..schema.case import Case
from ..schema.study import Study, StudyCase, by_cost, load_study, parse_slice, seconds_per_cost
from ..solver import options
from ..solver.check import check_solver_options
from ..solver.run import run_case, versions
from ..store import casefile
from ..store.dataset import build
from ..store.folder import (
    Results,
    adopt_flat_layout,
    case_attrs,
    case_path,
    check_output,
    clean_stale,
    estimate_bytes,
    write_study_file,
)
from ..store.ledger import FOLDER as LEDGER_FOLDER
from ..store.ledger import LedgerWriter
from .batchjob import end_time
from .progress import Progress, format_table
from .queue import abort, agreed_stop, decided_on_root, quiet_barrier, run_queue


@dataclasses.dataclass
class SweepResult:
    """Outcome of :func:`run_study`, the same on every rank (``rows`` on rank 0 only).

    ``deferred`` counts the cases not started because the batch job would
    have ended first (:mod:`chaints.parallel.batchjob`): a rerun computes them.
    ``rows`` has one record per case of the study (or slice): ``case``,
    ``file``, ``status``, ``reason``, ``rank``, ``wall``, ``skipped``,
    ``fall_ratio``.
    """

    cases: int
    ran: int
    failed: int
    deferred: int
    dataset: Path | None
    rows: list[dict[str, Any]] = dataclasses.field(default_factory=list)


def run_one(
    study: Study, sc: StudyCase, petsc_args: list[str], rank: int, ledger: LedgerWriter
) -> dict[str, Any]:
    """Run one case into its file and the rank's ledger; a small record of it for rank 0.

    A case stopped by a signal (``"interrupted"``) is neither written nor recorded.
    """
    path = case_path(study, sc)
    t0 = time.perf_counter()
    try:
        res = run_case(sc.case, path, extra_attrs=case_attrs(study, sc, petsc_args))
        if res.status == "interrupted":
            return _record(res.status, res.reason, index=sc.index, rank=rank, wall=0.0)
        status, reason, values, solver, series = (
            res.status,
            res.reason,
            res.metrics,
            res.solver,
            res.series,
        )
    except WriteError as err:  # the disk refused the case file: stop, nothing to record
        interrupt.request(interrupt.WRITE_REFUSED)
        return _record("unwritten", str(err), index=sc.index, rank=rank, wall=0.0)
    except Exception as err:  # run_case itself failed: record it, go on
        if interrupt.requested():
            return _record("interrupted", str(err), index=sc.index, rank=rank, wall=0.0)
        status, reason, values, series = "failed", f"{type(err).__name__}: {err}", {}, {}
        solver = {"wall_time": time.perf_counter() - t0}
        try:
            casefile.write(
                path,
                params=sc.case.resolved(),
                arrays={},
                metrics=metrics.undefined(),
                solver=solver,
                status=status,
                reason=reason,
                extra_attrs=case_attrs(study, sc, petsc_args),
            )
        except Exception:
            pass
    try:
        ledger.add(sc.hash, path, status, reason, values, solver, series)
    except WriteError as err:  # the case file is on disk (a rerun finds it); the disk is full
        interrupt.request(interrupt.WRITE_REFUSED)
        return _record("unwritten", str(err), index=sc.index, rank=rank, wall=0.0)
    return _record(
        status,
        reason,
        index=sc.index,
        rank=rank,
        wall=time.perf_counter() - t0,
        fall_ratio=float(values.get("fall_ratio", math.nan)),
    )


def _record(
    status: str,
    reason: str,
    *,
    index: int | None = None,
    rank: int | str = "-",
    wall: float = math.nan,
    skipped: bool = False,
    fall_ratio: float = math.nan,
) -> dict[str, Any]:
    """One case's line of the sweep: what a rank reports, and the end-of-sweep table's row."""
    return {
        "index": index,
        "status": status,
        "reason": reason,
        "rank": rank,
        "wall": wall,
        "skipped": skipped,
        "fall_ratio": fall_ratio,
    }


class CaseRunner:
    """One rank's worker: runs the cases the queue hands it, none that would outlast the job.

    Before a case it predicts the case's wall time from its estimated cost
    and the 90th percentile of this rank's seconds per cost so far; a case
    that would end after the job's end time (:func:`chaints.parallel.batchjob.end_time`)
    is deferred, not started: nothing is written and a rerun computes it.
    """

    def __init__(self, study: Study, petsc_args: list[str], rank: int, end: float | None) -> None:
        self.study = study
        self.petsc_args = petsc_args
        self.rank = rank
        self.end = end
        self.ledger = LedgerWriter(study.output / LEDGER_FOLDER, versions())
        self.samples: list[tuple[float, float]] = []

    def __call__(self, sc: StudyCase) -> dict[str, Any]:
        if self.end is not None:
            need = sc.cost * seconds_per_cost(self.samples, quantile=0.9)
            left = self.end - time.time()
            if need > left:
                why = f"not started: needs about {need:.0f} s, the job has {left:.0f} s"
                return _record("deferred", why, index=sc.index, rank=self.rank, wall=0.0)
        rec = run_one(self.study, sc, self.petsc_args, self.rank, self.ledger)
        if rec["status"] != "interrupted":
            self.samples.append((sc.cost, rec["wall"]))
        return rec


def _skipped_row(summary: dict[str, Any] | None) -> dict[str, Any]:
    if summary is None:
        return _record("missing", "no case file", skipped=True)
    return _record(
        summary["status"],
        summary["reason"],
        wall=float(summary["solver"].get("wall_time", math.nan)),
        skipped=True,
        fall_ratio=summary["metrics"].get("fall_ratio", math.nan),
    )


def _load(
    study: Study | str | Path, output: str | Path | None, slice_spec: str | None, comm: MPI.Comm
) -> tuple[Study, list[StudyCase]]:
    """The study and this run's part of it, validated on rank 0; an InputError on every rank."""

    def decide() -> tuple[Study, list[int]]:
        nonlocal study
        if not isinstance(study, Study):
            study = load_study(study, output=output)
        elif output is not None:
            study.output = Path(output)
        part = study.cases if slice_spec is None else study.slice(*parse_slice(slice_spec))
        return study, [sc.index for sc in part]

    study, part_idx = decided_on_root(comm, decide)
    return study, [study.cases[i] for i in part_idx]


def run_study(
    study: Study | str | Path,
    *,
    comm: MPI.Comm | None = None,
    petsc_args: list[str] | tuple[str, ...] = (),
    output: str | Path | None = None,
    restart: bool = False,
    slice_spec: str | None = None,
    progress: str = "auto",
    history: str | None = None,
) -> SweepResult:
    """Run every case of ``study`` (a :class:`~chaints.schema.study.Study` or a study file).

    Collective over ``comm`` (default ``MPI.COMM_WORLD``). Writes the case
    files and, unless ``slice_spec`` ("K/M") asks for one slice only, the
    dataset (:func:`chaints.store.dataset.build`). A bad study raises
    :class:`~chaints.errors.InputError` on every rank before anything runs.
    SIGINT, SIGTERM and SIGUSR1 stop it (from the main thread: the handlers
    of :func:`chaints._util.interrupt.handling`): :class:`~chaints.errors.Interrupted`
    on every rank, the cases in flight left for a rerun.
    """
    comm = (comm or MPI.COMM_WORLD).Dup()
    try:
        with interrupt.handling():
            study, part = _load(study, output, slice_spec, comm)
            options.init(list(petsc_args))
            return _run(study, part, list(petsc_args), comm, restart, slice_spec, progress, history)
    finally:
        comm.Free()


def _run(
    study: Study,
    part: list[StudyCase],
    petsc_args: list[str],
    comm: MPI.Comm,
    restart: bool,
    slice_spec: str | None,
    progress: str,
    history: str | None,
) -> SweepResult:
    size = comm.Get_size()
    try:
        warm_up_ranks(comm)
        todo, results = _plan(study, part, restart, slice_spec, petsc_args, comm)
        t0 = time.perf_counter()
        records, signum, ledger_refused = _execute(study, todo, petsc_args, comm, progress)
        if signum and signum != interrupt.WRITE_REFUSED:  # every rank's ledger is flushed
            line = ""
            if comm.Get_rank() == 0:
                line = _stopped_line(study, part, todo, records, results, restart, signum)
            raise Interrupted(signum, line)
        quiet_barrier(comm)  # every rank's ledger is flushed before rank 0 reads it
        result = refused = None
        if comm.Get_rank() == 0:
            refused = _unwritten_line(study, part, records, ledger_refused)
            if refused is None:
                wall = time.perf_counter() - t0
                try:
                    result = _finish(
                        study,
                        part,
                        todo,
                        records,
                        results,
                        petsc_args,
                        slice_spec,
                        history,
                        wall,
                        size,
                    )
                except WriteError as err:
                    refused = f"{err}; every case file is kept: free space and run chaints merge"
        if size > 1:
            quiet_barrier(comm)
            mine = None if result is None else dataclasses.replace(result, rows=[])
            refused, shared = comm.bcast((refused, mine), root=0)
            result = result or shared
        if refused is not None:
            raise OutputError(refused, echo=comm.Get_rank() == 0)
        return result
    except (Interrupted, InputError, OutputError):
        raise
    except BaseException:
        if size == 1:
            raise
        abort(comm, "sweep")
        raise  # not reached


def _stopped_line(
    study: Study,
    part: list[StudyCase],
    todo: list[StudyCase],
    records: dict[int, dict],
    results: Results,
    restart: bool,
    signum: int,
) -> str:
    """Rank 0: the one line of an interrupted sweep, what it kept and what a rerun does."""
    in_flight = sum(r["status"] == "interrupted" for r in records.values())
    run = {sc.index for sc in todo}
    done = {sc.index for sc in part if sc.index not in run or (restart and results.done(sc))}
    done |= {i for i, r in records.items() if r["status"] in ("ok", "failed")}
    rest = "compute the rest" if len(done) < len(part) else "build the dataset"
    again = "the same command without --restart" if restart else "the same command"
    return (
        f"interrupted ({interrupt.name(signum)}): {len(done)} of {len(part)} cases done and kept "
        f"in {study.output}; {in_flight} in flight not recorded; rerun {again} to {rest}"
    )


def _unwritten_line(
    study: Study, part: list[StudyCase], records: dict[int, dict], ledger_refused: str | None
) -> str | None:
    """Rank 0: the one line of a sweep whose results the disk refused (None: it took all)."""
    refused = [r["reason"] for r in records.values() if r["status"] == "unwritten"]
    if ledger_refused:
        refused.append(ledger_refused)
    if not refused:
        return None
    kept = Results(study, verify=False, warn=lambda line: None)
    done = sum(kept.done(sc) for sc in part)
    return (
        f"{refused[0]}; {done} of {len(part)} cases kept in {study.output}: free space "
        "(or make the folder writable) and rerun the same command"
    )


def warm_up_ranks(comm: MPI.Comm) -> None:
    """numba's cache: the kernels compiled once on rank 0, then loaded by the others.

    The queue starts once every rank is ready: otherwise rank 0 takes the
    first cases while the others still load the cache, and a short study may
    run on rank 0 alone.
    """
    if comm.Get_rank() == 0:
        warm_up()
    quiet_barrier(comm)
    if comm.Get_rank() != 0:
        warm_up()
    quiet_barrier(comm)


def _plan(
    study: Study,
    part: list[StudyCase],
    restart: bool,
    slice_spec: str | None,
    petsc_args: list[str],
    comm: MPI.Comm,
) -> tuple[list[StudyCase], Results | None]:
    """The cases left to run, most expensive first, decided on rank 0 from the output folder.

    Before anything is written, rank 0 checks the output folder (writable, room
    for the cases left: :func:`chaints.store.folder.check_output`) and the solver
    options of each distinct solver set-up (:func:`check_solver_options`); a
    problem is an :class:`InputError` on every rank. Rank 0 also gets the
    folder's :class:`~chaints.store.folder.Results` as they were.
    """
    results = None

    def decide() -> list[int]:
        nonlocal results
        check_output(study.output)
        for case in _solver_variants(part):
            check_solver_options(case, petsc_args)
        study.output.mkdir(parents=True, exist_ok=True)
        adopt_flat_layout(study.output)
        write_study_file(study)
        clean_stale(study, part)
        results = Results(study)
        todo = [sc for sc in by_cost(part) if restart or not results.done(sc)]
        check_output(study.output, estimate_bytes(study, todo))
        return [sc.index for sc in todo]

    todo_idx = decided_on_root(comm, decide, errors=(InputError, WriteError))
    if comm.Get_rank() == 0:
        where = "" if slice_spec is None else f" (slice {slice_spec})"
        size = comm.Get_size()
        print(
            f"chaints sweep {study.name}{where}: {len(part)} cases, "
            f"{len(part) - len(todo_idx)} already done, {len(todo_idx)} to run on {size} "
            f"rank{'s' if size > 1 else ''}; output {study.output}",
            file=sys.stderr,
            flush=True,
        )
        for line in box_summary(part, study.sweep):  # run anyway: the user is told
            print(f"chaints: warning: {study.name}: {line}", file=sys.stderr, flush=True)
    return [study.cases[i] for i in todo_idx], results


def _solver_variants(part: list[StudyCase]) -> list[Case]:
    """One case per distinct solver set-up (ts_type and petsc: mapping) among ``part``."""
    seen: dict[str, Case] = {}
    for sc in part:
        key = json.dumps([sc.case.ts_type, sc.case.petsc], sort_keys=True)
        seen.setdefault(key, sc.case)
    return list(seen.values())


def _execute(
    study: Study, todo: list[StudyCase], petsc_args: list[str], comm: MPI.Comm, progress: str
) -> tuple[dict[int, dict], int, str | None]:
    """Run ``todo`` through the queue: rank 0 gets every case's record by index; every rank
    the signal that stopped the queue on some rank (0: none did; or
    :data:`~chaints._util.interrupt.WRITE_REFUSED`) and a ledger write some rank's disk refused."""
    rank = comm.Get_rank()
    end = comm.bcast(end_time() if rank == 0 else None, root=0)
    records: dict[int, dict] = {}
    prog = Progress(study, todo, mode=progress) if rank == 0 else None

    def on_result(rec: dict) -> None:
        records[rec["index"]] = rec
        if rec["status"] != "interrupted":
            prog.update(rec)

    by_index = {sc.index: sc for sc in todo}
    runner = CaseRunner(study, petsc_args, rank, end)
    run_queue([sc.index for sc in todo], lambda i: runner(by_index[i]), comm, on_result)
    refused = None
    try:
        runner.ledger.flush()
    except WriteError as err:  # the cases' files are on disk: a rerun finds them
        refused = str(err)
        interrupt.request(interrupt.WRITE_REFUSED)
    if prog is not None:
        prog.close()
    signum = agreed_stop(comm)
    if comm.Get_size() > 1:
        refused = next((r for r in comm.allgather(refused) if r), None)
    return records, signum, refused


def _finish(
    study: Study,
    part: list[StudyCase],
    todo: list[StudyCase],
    records: dict[int, dict],
    results: Results,
    petsc_args: list[str],
    slice_spec: str | None,
    history: str | None,
    wall: float,
    size: int,
) -> SweepResult:
    """Rank 0: the table of cases, then the dataset (unless this was one slice)."""
    rows = [
        {
            "case": sc.label(),
            "file": sc.filename,
            **(records.get(sc.index) or _skipped_row(results.summary(sc))),
        }
        for sc in part
    ]
    failed = sum(r["status"] == "failed" for r in rows)
    deferred = sum(r["status"] == "deferred" for r in rows)
    print(format_table(rows))
    ran = len(todo) - deferred
    print(
        f"{len(rows)} cases: {ran} run, {len(rows) - len(todo)} skipped, {failed} failed"
        + (f", {deferred} deferred to a rerun (the job's time is up)" if deferred else "")
        + f"; wall {wall:.1f} s on {size} rank{'s' if size > 1 else ''}"
    )
    dataset = None
    if slice_spec is None:
        t0 = time.perf_counter()
        dataset = build(study, history=history or history_line(size=size), petsc_options=petsc_args)
        print(f"dataset: {dataset} ({len(rows)} cases in {time.perf_counter() - t0:.1f} s)")
    else:
        print(f"slice {slice_spec} done; when every slice is: chaints merge {study.output}")
    return SweepResult(
        cases=len(rows), ran=ran, failed=failed, deferred=deferred, dataset=dataset, rows=rows
    )
