"""Run a study: every case into its file over MPI ranks, resume, then the dataset.

``mpiexec -n N chaints sweep study.yaml``, or :func:`run_study` from Python
on any communicator. What is done is decided by the case files alone
(:mod:`chaints.store`): a rerun skips every case whose file is complete,
failed ones included (``restart=True`` recomputes all); files are written
under a temporary name and renamed, so a job killed at any moment loses at
most the cases in flight. Cases run most expensive first
(:func:`chaints.study.estimated_cost`) through :func:`chaints.queue.run_queue`,
each on ``PETSc.COMM_SELF``: what a case computes does not depend on the
rank that ran it, so the dataset is the same for any number of ranks.

A failed simulation (TS divergence, SNES failure, ``max_steps``,
``max_wall``, an exception inside the case) is a complete case file with
``status = "failed"`` and its reason, and the sweep goes on. Anything else
that goes wrong on a rank aborts the MPI job.

PETSc options given as ``petsc_args`` reach every case; for options read at
PETSc's start (``-log_view``) call :func:`chaints.options.init` before
importing this module.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from pathlib import Path
from typing import Any

from mpi4py import MPI

from . import casefile, metrics, options
from .dataset import build
from .errors import InputError
from .progress import Progress, format_table
from .provenance import history_line
from .queue import abort, quiet_barrier, run_queue
from .run import run_case
from .state import warm_up
from .store import case_attrs, case_path, clean_stale, done_summary, is_done
from .study import Study, StudyCase, by_cost, load_study, parse_slice


@dataclasses.dataclass
class SweepResult:
    """Outcome of :func:`run_study`, the same on every rank (``rows`` on rank 0 only).

    ``rows`` has one record per case of the study (or slice): ``case``,
    ``file``, ``status``, ``reason``, ``rank``, ``wall``, ``skipped``,
    ``fall_ratio``.
    """

    cases: int
    ran: int
    failed: int
    dataset: Path | None
    rows: list[dict[str, Any]] = dataclasses.field(default_factory=list)


def run_one(study: Study, sc: StudyCase, petsc_args: list[str], rank: int) -> dict[str, Any]:
    """Run one case into its file; a small record of the outcome for rank 0."""
    path = case_path(study, sc)
    t0 = time.perf_counter()
    values: dict[str, float] = {}
    try:
        res = run_case(sc.case, path, extra_attrs=case_attrs(study, sc, petsc_args))
        status, reason, values = res.status, res.reason, res.metrics
    except Exception as err:  # run_case itself failed (e.g. writing): record it, go on
        status = "failed"
        reason = f"{type(err).__name__}: {err}"
        try:
            casefile.write(
                path,
                params=sc.case.resolved(),
                arrays={},
                metrics=metrics.undefined(),
                solver={"wall_time": time.perf_counter() - t0},
                status=status,
                reason=reason,
                extra_attrs=case_attrs(study, sc, petsc_args),
            )
        except Exception:
            pass
    return {
        "index": sc.index,
        "status": status,
        "reason": reason,
        "rank": rank,
        "wall": time.perf_counter() - t0,
        "skipped": False,
        "fall_ratio": float(values.get("fall_ratio", math.nan)),
    }


def _skipped_row(study: Study, sc: StudyCase) -> dict[str, Any]:
    s = done_summary(study, sc)
    if s is None:
        return {
            "status": "missing",
            "reason": "no case file",
            "rank": "-",
            "wall": math.nan,
            "skipped": True,
            "fall_ratio": math.nan,
        }
    return {
        "status": s["status"],
        "reason": s["reason"],
        "rank": "-",
        "wall": float(s["solver"].get("wall_time", math.nan)),
        "skipped": True,
        "fall_ratio": s["metrics"].get("fall_ratio", math.nan),
    }


def _load(
    study: Study | str | Path, output: str | Path | None, slice_spec: str | None, comm: MPI.Comm
) -> tuple[Study, list[StudyCase]]:
    """The study and this run's part of it, validated on rank 0; an InputError on every rank."""
    payload: Any = None
    if comm.Get_rank() == 0:
        try:
            if not isinstance(study, Study):
                study = load_study(study, output=output)
            elif output is not None:
                study.output = Path(output)
            part = study.cases if slice_spec is None else study.slice(*parse_slice(slice_spec))
            payload = ("ok", study, [sc.index for sc in part])
        except InputError as err:
            payload = ("error", str(err), None)
    payload = comm.bcast(payload, root=0)
    if payload[0] == "error":
        raise InputError(payload[1], echo=comm.Get_rank() == 0)
    _, study, part_idx = payload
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
    """Run every case of ``study`` (a :class:`~chaints.study.Study` or a study file) on ``comm``.

    Collective over ``comm`` (default ``MPI.COMM_WORLD``). Writes the case
    files and, unless ``slice_spec`` ("K/M") asks for one slice only, the
    dataset (:func:`chaints.dataset.build`). A bad study raises
    :class:`~chaints.errors.InputError` on every rank before anything runs.
    """
    comm = (comm or MPI.COMM_WORLD).Dup()
    try:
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
        _warm_up(comm)
        todo = _plan(study, part, restart, slice_spec, comm)
        t0 = time.perf_counter()
        records = _execute(study, todo, petsc_args, comm, progress)
        result = None
        if comm.Get_rank() == 0:
            wall = time.perf_counter() - t0
            result = _finish(
                study, part, todo, records, petsc_args, slice_spec, history, wall, size
            )
        if size > 1:
            quiet_barrier(comm)
            mine = None if result is None else dataclasses.replace(result, rows=[])
            shared = comm.bcast(mine, root=0)
            result = result or shared
        return result
    except BaseException:
        if size == 1:
            raise
        abort(comm, "sweep")
        raise  # not reached


def _warm_up(comm: MPI.Comm) -> None:
    """numba's cache: the kernels compiled once on rank 0, then loaded by the others."""
    if comm.Get_rank() == 0:
        warm_up()
    comm.Barrier()
    if comm.Get_rank() != 0:
        warm_up()


def _plan(
    study: Study, part: list[StudyCase], restart: bool, slice_spec: str | None, comm: MPI.Comm
) -> list[StudyCase]:
    """The cases left to run, most expensive first, decided on rank 0 from the case files."""
    todo_idx = None
    if comm.Get_rank() == 0:
        study.output.mkdir(parents=True, exist_ok=True)
        clean_stale(study, part)
        todo_idx = [sc.index for sc in by_cost(part) if restart or not is_done(study, sc)]
        where = "" if slice_spec is None else f" (slice {slice_spec})"
        size = comm.Get_size()
        print(
            f"chaints sweep {study.name}{where}: {len(part)} cases, "
            f"{len(part) - len(todo_idx)} already done, {len(todo_idx)} to run on {size} "
            f"rank{'s' if size > 1 else ''}; output {study.output}",
            file=sys.stderr,
            flush=True,
        )
    return [study.cases[i] for i in comm.bcast(todo_idx, root=0)]


def _execute(
    study: Study, todo: list[StudyCase], petsc_args: list[str], comm: MPI.Comm, progress: str
) -> dict[int, dict]:
    """Run ``todo`` through the queue; rank 0 returns every case's record by index."""
    rank = comm.Get_rank()
    records: dict[int, dict] = {}
    prog = Progress(study, todo, mode=progress) if rank == 0 else None

    def on_result(rec: dict) -> None:
        records[rec["index"]] = rec
        prog.update(rec)

    by_index = {sc.index: sc for sc in todo}
    run_queue(
        [sc.index for sc in todo],
        lambda i: run_one(study, by_index[i], petsc_args, rank),
        comm,
        on_result,
    )
    if prog is not None:
        prog.close()
    return records


def _finish(
    study: Study,
    part: list[StudyCase],
    todo: list[StudyCase],
    records: dict[int, dict],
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
            **(records.get(sc.index) or _skipped_row(study, sc)),
        }
        for sc in part
    ]
    failed = sum(r["status"] != "ok" for r in rows)
    print(format_table(rows))
    print(
        f"{len(rows)} cases: {len(todo)} run, {len(rows) - len(todo)} skipped, {failed} failed; "
        f"wall {wall:.1f} s on {size} rank{'s' if size > 1 else ''}"
    )
    dataset = None
    if slice_spec is None:
        dataset = build(study, history=history or history_line(size=size), petsc_options=petsc_args)
        print(f"dataset: {dataset}")
    else:
        print(f"slice {slice_spec} done; when every slice is: chaints merge {study.output}")
    return SweepResult(cases=len(rows), ran=len(todo), failed=failed, dataset=dataset, rows=rows)
