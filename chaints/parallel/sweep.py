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
that goes wrong on a rank aborts the MPI job (:mod:`chaints.parallel.collective`).

A signal (SIGINT, SIGTERM, SIGUSR1: :mod:`chaints._util.interrupt`) on any rank
stops the sweep within a step of each case in flight: those cases are not
written and not recorded (a rerun computes them), every rank's ledger is
flushed, no dataset is built, and every rank raises
:class:`~chaints.errors.Interrupted` (its ``message`` on rank 0 says what
was kept).

Nothing here prints: rank 0 logs the sweep's first line (INFO) and the
parameter-box warnings (WARNING) to this module's logger, the progress lines
to :mod:`chaints.parallel.progress`'s, and :meth:`SweepResult.report` is the
end-of-sweep table that ``chaints sweep`` prints.

PETSc options given as ``petsc_args`` reach every case; for options read at
PETSc's start (``-log_view``) call :func:`chaints.solver.options.init` before
importing this module. Each case file records the command-line options it ran with
(:func:`chaints.solver.run.provenance`); a rerun whose options differ from those of the
cases it skips says so (:meth:`SweepRun.announce`). The dataset's ``history`` gets the
command on top, with how many cases it ran (:func:`chaints._util.provenance.history_line`).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import time
from pathlib import Path
from typing import Any

from mpi4py import MPI

from .._util import interrupt
from .._util.atomicfile import WriteError
from .._util.provenance import (
    history_line,
    invoked,
    option_differences,
    parse_options,
    python_call,
)
from ..errors import InputError, Interrupted, OutputError
from ..model import metrics
from ..schema.box import box_summary
from ..schema.case import Case
from ..schema.study import Study, StudyCase, by_cost, load_study, parse_slice, seconds_per_cost
from ..solver import options
from ..solver.check import check_solver_options
from ..solver.problem import command_line_options
from ..solver.run import provenance, run_case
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
from .collective import Collective
from .progress import Progress, format_table
from .queue import run_queue

log = logging.getLogger(__name__)


def _ranks(size: int) -> str:
    return f"{size} rank{'s' if size > 1 else ''}"


@dataclasses.dataclass
class SweepResult:
    """Outcome of :func:`run_study`, the same on every rank (``rows`` on rank 0 only).

    Attributes
    ----------
    cases
        Cases of the study (or of the slice).
    ran
        Cases run by this call (the deferred ones not counted).
    failed
        Cases whose status is ``"failed"``, run now or before.
    deferred
        Cases not started because the batch job would have ended first
        (:mod:`chaints.parallel.batchjob`): a rerun computes them.
    dataset
        The dataset written (:func:`chaints.store.dataset.build`), None for a slice.
    rows
        One record per case of the study (or slice), in study order: ``case``,
        ``file``, ``status``, ``reason``, ``rank``, ``wall``, ``skipped``,
        ``fall_ratio`` (and ``index`` of the cases run now).
    skipped
        Cases done before, not run again.
    wall
        Seconds from the first case handed out to the end of the last.
    ranks
        Ranks of the communicator that ran the sweep.
    dataset_wall
        Seconds the dataset took to build (NaN: none was built).
    slice_spec
        The slice run ("K/M"), None for the whole study.
    output
        The study's output folder.
    """

    cases: int
    ran: int
    failed: int
    deferred: int
    dataset: Path | None
    rows: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    skipped: int = 0
    wall: float = math.nan
    ranks: int = 1
    dataset_wall: float = math.nan
    slice_spec: str | None = None
    output: Path | None = None

    def summary_line(self) -> str:
        """The line under the table: cases run, skipped, failed, deferred; wall time."""
        deferred = self.deferred
        return (
            f"{self.cases} cases: {self.ran} run, {self.skipped} skipped, {self.failed} failed"
            + (f", {deferred} deferred to a rerun (the job's time is up)" if deferred else "")
            + f"; wall {self.wall:.1f} s on {_ranks(self.ranks)}"
        )

    def report(self) -> str:
        """What ``chaints sweep`` prints on stdout (rank 0): the table of cases
        (:func:`~chaints.parallel.progress.format_table`), :meth:`summary_line`, and the
        dataset's line (a slice: how to merge the slices)."""
        lines = [format_table(self.rows), self.summary_line()]
        if self.dataset is not None:
            lines.append(
                f"dataset: {self.dataset} ({self.cases} cases in {self.dataset_wall:.1f} s)"
            )
        elif self.slice_spec is not None:
            lines.append(
                f"slice {self.slice_spec} done; when every slice is: chaints merge {self.output}"
            )
        return "\n".join(lines)


def run_one(study: Study, sc: StudyCase, rank: int, ledger: LedgerWriter) -> dict[str, Any]:
    """Run one case into its file and the rank's ledger; a small record of it for rank 0.

    A case stopped by a signal (``"interrupted"``) is neither written nor
    recorded. A case file or ledger record the disk refuses (``"unwritten"``)
    asks the sweep to stop (:data:`~chaints._util.interrupt.WRITE_REFUSED`).

    Parameters
    ----------
    study
        The study (its output folder, its attributes for the case file).
    sc
        The case (it runs under the PETSc options in the database,
        :func:`chaints.solver.options.init`).
    rank
        This rank, for the record.
    ledger
        This rank's ledger.

    Returns
    -------
    dict
        The case's record: ``index``, ``status``, ``reason``, ``rank``, ``wall``,
        ``skipped``, ``fall_ratio``.
    """
    path = case_path(study, sc)
    t0 = time.perf_counter()
    try:
        res = run_case(sc.case, path, extra_attrs=case_attrs(study, sc))
        if res.status == "interrupted":
            return _record(res.status, res.reason, index=sc.index, rank=rank, wall=0.0)
        status, reason, values, solver, series, digest = (
            res.status,
            res.reason,
            res.metrics,
            res.solver,
            res.series,
            res.digest,
        )
    except WriteError as err:  # the disk refused the case file: stop, nothing to record
        interrupt.request(interrupt.WRITE_REFUSED)
        return _record("unwritten", str(err), index=sc.index, rank=rank, wall=0.0)
    except Exception as err:  # run_case itself failed: record it, go on
        if interrupt.requested():
            return _record("interrupted", str(err), index=sc.index, rank=rank, wall=0.0)
        status, reason, values, series = "failed", f"{type(err).__name__}: {err}", {}, {}
        solver = {"wall_time": time.perf_counter() - t0}
        digest = ""
        try:
            digest = casefile.write(
                path,
                params=sc.case.resolved(),
                arrays={},
                metrics=metrics.undefined(),
                solver=solver,
                status=status,
                reason=reason,
                extra_attrs={**provenance(), **case_attrs(study, sc)},
            ).digest
        except Exception:
            pass
    try:
        ledger.add(sc.hash, path, status, reason, values, solver, series, digest)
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

    Parameters
    ----------
    study
        The study.
    rank
        This rank.
    end
        The job's end time (seconds since the epoch), None: no limit.
    """

    def __init__(self, study: Study, rank: int, end: float | None) -> None:
        self.study = study
        self.rank = rank
        self.end = end
        # the ledger's records say what ran them, as the case files do (provenance)
        self.ledger = LedgerWriter(study.output / LEDGER_FOLDER, provenance())
        self.samples: list[tuple[float, float]] = []

    def __call__(self, sc: StudyCase) -> dict[str, Any]:
        if self.end is not None:
            need = sc.cost * seconds_per_cost(self.samples, quantile=0.9)
            left = self.end - time.time()
            if need > left:
                why = f"not started: needs about {need:.0f} s, the job has {left:.0f} s"
                return _record("deferred", why, index=sc.index, rank=self.rank, wall=0.0)
        rec = run_one(self.study, sc, self.rank, self.ledger)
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
    group: Collective, study: Study | str | Path, output: str | Path | None, slice_spec: str | None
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

    loaded, part_idx = group.decide(decide)
    return loaded, [loaded.cases[i] for i in part_idx]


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
    """Run every case of ``study`` not done yet, then build its dataset; collective over ``comm``.

    Writes the case files and, unless ``slice_spec`` asks for one slice
    only, the dataset (:func:`chaints.store.dataset.build`). Prints nothing:
    rank 0 logs the first line and the parameter-box warnings (this module's
    logger), and the progress lines in ``"log"`` mode; the table is
    :meth:`SweepResult.report`. SIGINT, SIGTERM and SIGUSR1 stop it (from the
    main thread: the handlers of :func:`chaints._util.interrupt.handling`).

    Parameters
    ----------
    study
        A :class:`~chaints.schema.study.Study`, or a study file.
    comm
        The ranks that share the cases (default ``MPI.COMM_WORLD``); every one calls.
    petsc_args
        PETSc options for every case (``["-ts_type", "arkimex"]``).
    output
        The output folder, instead of the study's.
    restart
        Recompute every case, those already done (or failed) too.
    slice_spec
        ``"K/M"``: only slice K of M (:meth:`~chaints.schema.study.Study.slice`); no
        dataset (``chaints merge`` builds it).
    progress
        Rank 0's progress: ``"bar"`` (tqdm on stderr), ``"log"`` (lines through the
        logger of :mod:`chaints.parallel.progress`, INFO), ``"none"``, or ``"auto"``: a
        bar when stderr is a terminal, else log lines.
    history
        The newest line of the dataset's ``history``, above those of the dataset it
        replaces (default: ``<UTC time>: <command> (on N MPI ranks; K of M cases run, ...)``,
        the command ``chaints sweep ...`` or ``run_study(...) from Python``:
        :func:`chaints._util.provenance.history_line`). The case files name the command.

    Returns
    -------
    SweepResult
        The counts, on every rank; the table's rows on rank 0.

    Raises
    ------
    InputError
        On every rank, before any case runs: a bad study or slice, an output folder
        that cannot be written or is too small, a solver option PETSc does not know.
    OutputError
        On every rank: the disk refused a case file, the ledger or the dataset; its
        line (rank 0) says what was kept. When only the dataset was refused, its
        ``result`` is the :class:`SweepResult` of the cases (no dataset).
    Interrupted
        On every rank, after a signal: the cases in flight are left for a rerun; its
        ``message`` (rank 0) says what was kept.
    """
    call = python_call(
        "run_study",
        study,
        **{"petsc_args": list(petsc_args)} if petsc_args else {},
        **{"output": output} if output is not None else {},
        **{"restart": True} if restart else {},
        **{"slice_spec": slice_spec} if slice_spec is not None else {},
    )
    with Collective(comm, where="sweep") as group, invoked(call, ranks=group.size):
        loaded, part = _load(group, study, output, slice_spec)
        options.init(list(petsc_args))
        run = SweepRun(
            group,
            loaded,
            part,
            list(petsc_args),
            restart=restart,
            slice_spec=slice_spec,
            progress=progress,
            history=history,
        )
        return run.run()


@dataclasses.dataclass
class SweepRun:
    """One rank's part of a :func:`run_study` call: what it was asked, then what it learns.

    :meth:`run` takes the steps in order: plan (rank 0 checks the inputs,
    prepares the folder, chooses the cases, announces them), execute (the
    queue), then rank 0's tally and dataset. The fields after ``history`` are
    filled in on the way.
    """

    group: Collective
    study: Study
    part: list[StudyCase]
    petsc_args: list[str]
    restart: bool = False
    slice_spec: str | None = None
    progress: str = "auto"
    history: str | None = None
    #: the cases to run, most expensive first (every rank)
    todo: list[StudyCase] = dataclasses.field(default_factory=list)
    #: rank 0: the output folder's results as they were before this run
    results: Results | None = None
    #: rank 0: the record of every case run now (or stopped, deferred), by index
    records: dict[int, dict[str, Any]] = dataclasses.field(default_factory=dict)

    def run(self) -> SweepResult:
        """Plan, execute, tally: the whole sweep on this rank (collective)."""
        group = self.group
        group.stopped_line = self.stopped_line
        self.plan()
        if self.todo:  # a resume with nothing to run needs no kernel (every rank knows todo)
            group.warm_up()
        t0 = time.perf_counter()
        ledger_refused = self.execute()
        if group.stopped:  # every rank's ledger is flushed; the line is stopped_line's
            raise Interrupted(group.stopped)
        group.barrier()  # every rank's ledger is flushed before rank 0 reads it
        result = None
        refused = None
        if group.rank == 0:
            refused = self.unwritten_line(ledger_refused)
            if refused is None:
                result = self.tally(time.perf_counter() - t0)
                refused = self.build_dataset(result)
        if group.size > 1:
            group.barrier()
            mine = None if result is None else dataclasses.replace(result, rows=[])
            refused, shared = group.share((refused, mine))
            result = result or shared
        if refused is not None:
            raise OutputError(refused, echo=group.rank == 0, result=result)
        assert result is not None  # no refusal: rank 0 tallied, and shared it
        return result

    # ---------------------------------------------------------------- the plan

    def plan(self) -> None:
        """The cases left to run (:attr:`todo`), most expensive first, decided on rank 0.

        Before anything is written, rank 0 checks the output folder and the solver
        options (:meth:`check_inputs`); a problem, or a folder that cannot take the
        cases left (:meth:`choose_cases`), is an :class:`InputError` on every rank.
        Rank 0 then announces them (:meth:`announce`).
        """

        def decide() -> list[int]:
            self.check_inputs()
            self.prepare_folder()
            return [sc.index for sc in self.choose_cases()]

        todo = self.group.decide(decide, errors=(InputError, WriteError))
        self.todo = [self.study.cases[i] for i in todo]
        if self.group.rank == 0:
            self.announce()

    def check_inputs(self) -> None:
        """Rank 0: the output folder can be written
        (:func:`chaints.store.folder.check_output`), and PETSc knows the solver options
        of each distinct solver set-up (:func:`check_solver_options`)."""
        check_output(self.study.output)
        for case in _solver_variants(self.part):
            check_solver_options(case, self.petsc_args)

    def prepare_folder(self) -> None:
        """Rank 0: the output folder made, an old flat layout adopted, ``study.json``
        written, the temporary files a killed run left for these cases removed."""
        self.study.output.mkdir(parents=True, exist_ok=True)
        adopt_flat_layout(self.study.output)
        write_study_file(self.study)
        clean_stale(self.study, self.part)

    def choose_cases(self) -> list[StudyCase]:
        """Rank 0: the cases not done (all with ``restart``), most expensive first, once
        the folder is known to have room for them; keeps the folder's :attr:`results`."""
        self.results = results = Results(self.study)
        todo = [sc for sc in by_cost(self.part) if self.restart or not results.done(sc)]
        check_output(self.study.output, estimate_bytes(self.study, todo))
        return todo

    def announce(self) -> None:
        """Rank 0: the sweep's first line (INFO), then the parameter-box warnings and the
        one of :meth:`other_options_line`."""
        study, part, todo = self.study, self.part, self.todo
        where = "" if self.slice_spec is None else f" (slice {self.slice_spec})"
        log.info(
            "chaints sweep %s%s: %d cases, %d already done, %d to run on %s; output %s",
            study.name,
            where,
            len(part),
            len(part) - len(todo),
            len(todo),
            _ranks(self.group.size),
            study.output,
        )
        for line in box_summary(part, study.sweep):  # run anyway: the user is told
            log.warning("%s: %s", study.name, line)
        other = self.other_options_line()
        if other is not None:
            log.warning("%s: %s", study.name, other)

    def other_options_line(self) -> str | None:
        """Rank 0: the line saying how many of the cases skipped as done ran with other
        command-line PETSc options than this run's, and which (None: none did).

        Their results stay as they are (a rerun completes a study, it does not redo it);
        ``--restart`` recomputes them. Cases whose record does not say are not counted.
        """
        results = self.results
        if self.restart or results is None:
            return None
        now = parse_options(command_line_options())
        skipped = {sc.index for sc in self.part} - {sc.index for sc in self.todo}
        differ: dict[str, tuple[str, set[str]]] = {}
        count = 0
        for sc in self.part:
            summary = results.summary(sc) if sc.index in skipped else None
            stored = None if summary is None else summary["versions"].get("petsc_options")
            if not isinstance(stored, str):
                continue
            diff = option_differences(now, parse_options(stored))
            count += bool(diff)
            for name, (value_now, value_then) in diff.items():
                differ.setdefault(name, (value_now, set()))[1].add(value_then)
        if not count:
            return None
        said = "; ".join(
            f"-{name}: {now_} now, {' or '.join(sorted(then))} before"
            for name, (now_, then) in differ.items()
        )
        return (
            f"{count} of {len(skipped)} cases done before ran with other command-line solver "
            f"options ({said}): skipped, not recomputed; --restart (restart=True) recomputes "
            "them"
        )

    # ---------------------------------------------------------------- the queue

    def execute(self) -> str | None:
        """Run :attr:`todo` through the queue; rank 0 gets every case's :attr:`records`.

        Ends with the ranks' agreement on a stop (a signal is then in the
        group's :attr:`~Collective.stopped`); returns, on every rank, the line of a
        ledger write some rank's disk refused (None: none was).
        """
        group = self.group
        rank = group.rank
        end = group.share(end_time() if rank == 0 else None)
        prog = Progress(self.study, self.todo, mode=self.progress) if rank == 0 else None

        def on_result(rec: dict[str, Any]) -> None:
            self.records[rec["index"]] = rec
            if prog is not None and rec["status"] != "interrupted":
                prog.update(rec)

        by_index = {sc.index: sc for sc in self.todo}
        runner = CaseRunner(self.study, rank, end)
        run_queue(
            [sc.index for sc in self.todo], lambda i: runner(by_index[i]), group.comm, on_result
        )
        refused = None
        try:
            runner.ledger.flush()
        except WriteError as err:  # the cases' files are on disk: a rerun finds them
            refused = str(err)
            interrupt.request(interrupt.WRITE_REFUSED)
        if prog is not None:
            prog.close()
        group.agreed_stop()
        if group.size > 1:
            refused = next((r for r in group.comm.allgather(refused) if r), None)
        return refused

    # ---------------------------------------------------------------- the end

    def tally(self, wall: float) -> SweepResult:
        """Rank 0: the table of cases and the counts (``wall``: the seconds the cases took)."""
        results = self.results
        assert results is not None  # rank 0 planned
        rows = [
            {
                "case": sc.label(),
                "file": sc.filename,
                **(self.records.get(sc.index) or _skipped_row(results.summary(sc))),
            }
            for sc in self.part
        ]
        deferred = sum(r["status"] == "deferred" for r in rows)
        return SweepResult(
            cases=len(rows),
            ran=len(self.todo) - deferred,
            failed=sum(r["status"] == "failed" for r in rows),
            deferred=deferred,
            dataset=None,
            rows=rows,
            skipped=len(rows) - len(self.todo),
            wall=wall,
            ranks=self.group.size,
            slice_spec=self.slice_spec,
            output=self.study.output,
        )

    def build_dataset(self, result: SweepResult) -> str | None:
        """Rank 0: the dataset into ``result`` (not for a slice); the line of a refusal."""
        if self.slice_spec is not None:
            return None
        t0 = time.perf_counter()
        ran = f"{result.ran} of {result.cases} cases run"
        line = self.history or history_line(
            note=f"{ran}, {result.skipped} done before" if result.skipped else ran
        )
        # nothing ran: the folder is as the plan read it, and its Results still hold
        known = self.results if result.ran == 0 else None
        try:
            result.dataset = build(self.study, history=line, results=known)
        except WriteError as err:
            return f"{err}; every case file is kept: free space and run chaints merge"
        result.dataset_wall = time.perf_counter() - t0
        return None

    def stopped_line(self, signum: int) -> str:
        """Rank 0: the one line of an interrupted sweep, what it kept and what a rerun does."""
        records, part, results = self.records, self.part, self.results
        in_flight = sum(r["status"] == "interrupted" for r in records.values())
        run = {sc.index for sc in self.todo}
        done = {
            sc.index
            for sc in part
            if sc.index not in run or (self.restart and results is not None and results.done(sc))
        }
        done |= {i for i, r in records.items() if r["status"] in ("ok", "failed")}
        rest = "compute the rest" if len(done) < len(part) else "build the dataset"
        again = "the same command without --restart" if self.restart else "the same command"
        return (
            f"interrupted ({interrupt.name(signum)}): {len(done)} of {len(part)} cases done and "
            f"kept in {self.study.output}; {in_flight} in flight not recorded; rerun {again} to "
            f"{rest}"
        )

    def unwritten_line(self, ledger_refused: str | None) -> str | None:
        """Rank 0: the one line of a sweep whose results the disk refused (None: it took all)."""
        refused = [r["reason"] for r in self.records.values() if r["status"] == "unwritten"]
        if ledger_refused:
            refused.append(ledger_refused)
        if not refused:
            return None
        kept = Results(self.study, verify=False, warn=lambda line: None)
        done = sum(kept.done(sc) for sc in self.part)
        return (
            f"{refused[0]}; {done} of {len(self.part)} cases kept in {self.study.output}: free "
            "space (or make the folder writable) and rerun the same command"
        )


def _solver_variants(part: list[StudyCase]) -> list[Case]:
    """One case per distinct solver set-up (ts_type and petsc: mapping) among ``part``."""
    seen: dict[str, Case] = {}
    for sc in part:
        key = json.dumps([sc.case.ts_type, sc.case.petsc], sort_keys=True)
        seen.setdefault(key, sc.case)
    return list(seen.values())
