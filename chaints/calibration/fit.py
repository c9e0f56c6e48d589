"""Calibrate the model to a filmed tip track: least squares with PETSc TAO, over MPI ranks.

``chaints fit FIT.yaml`` (:mod:`chaints.calibration.spec`), or :func:`run_fit` on any
communicator. The residuals are (model - film) / sigma at every frame of the
track's window (:func:`chaints.calibration.track.residuals`); TAO works in unit
coordinates, each parameter's bounds mapped onto [0, 1] (log parameters
linearly in log), with those bounds as its variable bounds.

1. A Latin hypercube of ``design: n`` points runs through the sweep's queue
   (:func:`chaints.parallel.queue.run_queue`, every rank computing);
2. TAO starts from its best point: POUNDERS by default (derivative-free,
   one model run per evaluation), any type by ``-tao_type``. Types that
   need derivatives get forward differences whose perturbed runs go to
   different ranks (BRGN: ``-tao_type brgn``);
3. at TAO's solution, central differences give the Jacobian, and from it
   the parameters' covariance (:mod:`chaints.calibration.uncertainty`); the run at the
   solution writes the best-fit case file meanwhile.

Rank 0 runs TAO; every model run is a task of the queue, so the other ranks
compute whenever TAO asks for more than one run at once. Each run is on
``PETSc.COMM_SELF`` and does not depend on the rank that computed it, so the
fit is the same on any number of ranks. A run that fails (TS divergence,
``max_steps``, ``max_wall``, an invalid parameter mix) costs as if the tip
were :data:`FAILED_MISS` off at every frame, its reason kept in the report;
the fit goes on.

A signal (SIGINT, SIGTERM, SIGUSR1: :mod:`chaints._util.interrupt`) ends the fit
once the model runs in flight have stopped (within a step): no report is
written, and every rank raises :class:`~chaints.errors.Interrupted`
(:class:`chaints.parallel.collective.Collective` ends the run on every rank).

Nothing here prints: rank 0's progress lines (the design's best, each TAO
iteration) go to this module's logger (INFO), which ``chaints fit`` shows on stderr.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from .._util import interrupt
from .._util.atomicfile import WriteError
from ..errors import InputError, Interrupted, OutputError
from ..parallel.collective import Collective
from ..parallel.queue import run_queue
from ..schema.study import unit_sample
from ..solver import options
from ..solver.check import check_solver_options
from ..solver.reasons import code_of
from ..solver.run import run_case, versions
from ..store.folder import check_output
from . import report, uncertainty
from .report import BEST_FILE, REPORT_FILE
from .runs import Evaluation, Solution
from .spec import FitSpec, load_fit
from .track import Track, residuals, tip_at

log = logging.getLogger(__name__)

#: metres: a failed run's residual at every frame (the chain is 1.5 m long)
FAILED_MISS = 10.0
#: unit coordinates: the forward-difference step of the derivatives TAO asks for and
#: the central-difference step of the Jacobian for the uncertainties. Large against the
#: runs' noise (adaptive steps: ~1e-6 m in the tip), small against the curvature
FD_STEP = 1e-3
JACOBIAN_STEP = 5e-3
#: TAO's default limit on function evaluations (``-tao_max_funcs`` overrides it)
MAX_FUNCS = 200
DEFAULT_TYPE = "pounders"
#: the fit has converged (CONVERGED_USER) when the best cost improved by less than
#: STALL_RTOL of itself over the last STALL_ITERATIONS iterations: TAO's gradient
#: tolerances lie below the runs' noise for the forward differences of BRGN and others
#: (which then wander until -tao_max_funcs), and a relative 1e-7 is far below what
#: moves a parameter by a fraction of its sigma
STALL_RTOL = 1e-7
STALL_ITERATIONS = 5


@dataclasses.dataclass
class FitResult:
    """Outcome of :func:`run_fit`, the same on every rank.

    Attributes
    ----------
    status
        TAO's converged reason by name (``CONVERGED_*`` or ``DIVERGED_*``).
    converged
        TAO converged and the run at the solution is ok.
    parameters
        Each fitted name -> its value at the solution.
    sigma
        Each fitted name -> its 1-sigma uncertainty (:mod:`chaints.calibration.uncertainty`).
    correlation
        Name -> name -> correlation coefficient.
    cost
        1/2 ``|r|^2`` at the solution.
    chi2_reduced
        The reduced chi-square of the residuals at the solution.
    evaluations
        Model runs in all (design, TAO, derivatives, Jacobian).
    failed
        Model runs that failed (their reasons are in the report).
    iterations
        TAO's iterations.
    tao_type
        The TAO type that ran (``pounders``, ``brgn``...).
    wall
        Seconds the fit took on rank 0.
    output
        The output folder.
    report
        The report (:data:`REPORT_FILE`).
    case_file
        The best-fit case file (:data:`BEST_FILE`), None if it could not be written.
    notes
        What to know before trusting the numbers (a bound reached, a poor fit...).
    """

    status: str
    converged: bool
    parameters: dict[str, float]
    sigma: dict[str, float]
    correlation: dict[str, dict[str, float]]
    cost: float
    chi2_reduced: float
    evaluations: int
    failed: int
    iterations: int
    tao_type: str
    wall: float
    output: Path
    report: Path
    case_file: Path | None
    notes: list[str] = dataclasses.field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        """The ``--json`` object of ``chaints fit``: the fields, paths as strings."""
        return {
            "status": self.status,
            "converged": self.converged,
            "parameters": self.parameters,
            "sigma": self.sigma,
            "correlation": self.correlation,
            "cost": self.cost,
            "chi2_reduced": self.chi2_reduced,
            "evaluations": self.evaluations,
            "failed_evaluations": self.failed,
            "iterations": self.iterations,
            "tao_type": self.tao_type,
            "wall": self.wall,
            "report": str(self.report),
            "case_file": None if self.case_file is None else str(self.case_file),
            "notes": self.notes,
        }


def evaluate(
    spec: FitSpec, u: np.ndarray, index: int, stage: str, output: Path | None = None
) -> Evaluation:
    """Run the model at unit coordinates ``u`` and compare it with the track (any rank).

    A failed run is not an error: it comes back with its reason and the
    :data:`FAILED_MISS` residuals. ``output``: write the run's case file there.
    """
    t0 = time.perf_counter()
    values = spec.values(u)
    m = len(spec.track) * len(spec.track.components)
    r = np.full(m, FAILED_MISS / spec.scale)
    try:
        case = spec.case(values)
    except InputError as err:
        status, reason = "failed", f"invalid case: {err}"
    else:
        try:
            res = run_case(case, output)
            status, reason = res.status, res.reason
        except WriteError as err:  # the best-fit case file: the report says why it is missing
            res, status, reason = None, "failed", str(err)
        if status == "ok" and res is not None:
            tip = res.tip
            got = residuals(
                spec.track,
                tip["t"],
                tip["position"],
                tip["velocity"],
                spec.offset(values),
                spec.scale,
            )
            if np.isfinite(got).all():
                r = got
            else:
                status = "failed"
                reason = f"the run ended at t = {tip['t'][-1]:.6g} s, before the window's end"
    return Evaluation(
        index=index,
        stage=stage,
        u=np.asarray(u, dtype=float),
        values=values,
        status=status,
        reason=reason,
        cost=0.5 * float(r @ r),
        residual=r,
        wall=time.perf_counter() - t0,
    )


class Evaluator:
    """Model runs for rank 0's TAO, in batches through the queue over every rank of ``group``.

    Rank 0 calls :meth:`map`; the other ranks :meth:`serve` until rank 0
    calls :meth:`close`. Every run is kept (:attr:`history`, by index), and
    a point asked for again (TAO does) is not run again. After a stop
    request on any rank (:mod:`chaints._util.interrupt`) :attr:`stopped` holds its
    signal on every rank, and :meth:`map` raises
    :class:`~chaints.errors.Interrupted` on rank 0 (inside TAO, petsc4py
    turns that into a ``PETSc.Error``: the :class:`~chaints.parallel.collective.Collective`
    of :func:`run_fit` ends it as an Interrupted all the same).

    Parameters
    ----------
    spec
        The fit.
    group
        The fit's ranks (:class:`~chaints.parallel.collective.Collective`).
    """

    def __init__(self, spec: FitSpec, group: Collective) -> None:
        self.spec = spec
        self.group = group
        self.runs = 0  # model runs completed (rank 0), an interrupted batch's included
        self.history: list[Evaluation] = []
        self._seen: dict[bytes, Evaluation] = {}

    @property
    def stopped(self) -> int:
        """The signal the ranks agreed to stop on, 0 while none."""
        return self.group.stopped

    def map(
        self, points: list[np.ndarray], stage: str, outputs: dict[int, Path] | None = None
    ) -> list[Evaluation]:
        """Evaluate ``points`` (``outputs``: point index -> case file to write); rank 0 only.

        Parameters
        ----------
        points
            Unit coordinates, each clipped to [0, 1].
        stage
            What the runs are for (``design``, ``tao``, ``derivative``, ``jacobian``).
        outputs
            Point index -> the case file its run writes (such a point is always run).

        Returns
        -------
        list of Evaluation
            One per point, in order.

        Raises
        ------
        Interrupted
            After a stop request on any rank.
        """
        outputs = outputs or {}
        out: list[Evaluation | None] = [None] * len(points)
        tasks: list[tuple] = []
        for j, u in enumerate(points):
            u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
            known = self._seen.get(u.tobytes())
            if known is not None and j not in outputs:
                out[j] = known
            else:
                tasks.append((len(self.history) + len(tasks), stage, u, outputs.get(j), j))
        if tasks:
            if self.stopped:
                raise Interrupted(self.stopped)
            if self.group.size > 1:
                self.group.share(tasks)
            ran = self._run(tasks)
            if self.stopped:
                raise Interrupted(self.stopped)
            for ev, j in ran:
                out[j] = ev
                self.history.append(ev)
                self._seen[ev.u.tobytes()] = ev
        return out  # type: ignore[return-value]

    def _run(self, tasks: list[tuple]) -> list[tuple[Evaluation, int]]:
        """Run ``tasks`` through the queue (collective); rank 0 gets them back in order."""
        done: dict[int, tuple[Evaluation, int]] = {}

        def work(task: tuple) -> tuple[Evaluation, int]:
            index, stage, u, output, j = task
            return evaluate(self.spec, u, index, stage, output), j

        def on_result(result: tuple[Evaluation, int]) -> None:
            done[result[0].index] = result
            self.runs += result[0].status != "interrupted"

        run_queue(tasks, work, self.group.comm, on_result)
        self.group.agreed_stop()
        return [done[i] for i in sorted(done)]

    def serve(self) -> None:
        """On ranks other than 0: compute the batches rank 0 sends, until it closes."""
        while (tasks := self.group.share(None)) is not None:
            self._run(tasks)

    def close(self) -> None:
        """Rank 0: the other ranks leave :meth:`serve`."""
        if self.group.size > 1:
            self.group.share(None)


def run_fit(
    spec: FitSpec | str | Path,
    *,
    comm: MPI.Comm | None = None,
    petsc_args: list[str] | tuple[str, ...] = (),
    output: str | Path | None = None,
    progress: bool = True,
) -> FitResult:
    """Fit ``spec``: the design, TAO, the uncertainties; collective over ``comm``.

    Writes the report (:data:`REPORT_FILE`, :mod:`chaints.calibration.report`) and the
    best-fit case file (:data:`BEST_FILE`) into the output folder. Prints
    nothing: the progress lines go to this module's logger (INFO). SIGINT,
    SIGTERM and SIGUSR1 stop it (the handlers of
    :func:`chaints._util.interrupt.handling`, from the main thread).

    Parameters
    ----------
    spec
        A :class:`~chaints.calibration.spec.FitSpec`, or a fit file.
    comm
        The ranks that share the model runs (default ``MPI.COMM_WORLD``); every one calls.
    petsc_args
        PETSc options: TAO's (``-tao_type brgn``, ``-tao_max_funcs``) and the runs' TS options.
    output
        The output folder, instead of the fit file's.
    progress
        Log rank 0's progress lines (the design's best, each TAO iteration).

    Returns
    -------
    FitResult
        The fitted values, their uncertainties, TAO's reason; the same on every rank.

    Raises
    ------
    InputError
        On every rank, before any run: a bad fit file, an output folder that cannot
        be written, a solver option PETSc does not know.
    OutputError
        On every rank: the disk refused the report or the best-fit case file.
    Interrupted
        On every rank, after a signal: nothing written; its ``message`` (rank 0) says
        how many runs were done.
    """
    with Collective(comm, where="fit") as group:
        options.init(list(petsc_args))
        spec = group.decide(lambda: _checked(spec, output, list(petsc_args)))
        evaluator = Evaluator(spec, group)
        group.stopped_line = lambda signum: (
            f"interrupted ({interrupt.name(signum)}): fit stopped after {evaluator.runs} model "
            "runs; no report written; rerun the same command to fit again"
        )
        group.warm_up()
        result: FitResult | None = None
        refused: str | None = None
        if group.rank == 0:
            try:
                result = _fit(spec, evaluator, list(petsc_args), progress)
            except WriteError as err:
                refused = f"{err}: the fit's results were not written"
            finally:
                evaluator.close()
        else:
            evaluator.serve()
        if group.stopped:
            raise Interrupted(group.stopped)
        result, refused = group.share((result, refused))
        if result is None:  # the disk refused the report or the case file
            raise OutputError(str(refused), echo=group.rank == 0)
        return result


def _checked(
    spec: FitSpec | str | Path, output: str | Path | None, petsc_args: list[str]
) -> FitSpec:
    """Rank 0: the fit (``output`` instead of its own folder), its output folder and solver
    options checked."""
    loaded = spec if isinstance(spec, FitSpec) else load_fit(spec, output=output)
    if isinstance(spec, FitSpec) and output is not None:
        loaded = dataclasses.replace(spec, output=Path(output))
    check_output(loaded.output)
    check_solver_options(loaded.base, petsc_args)
    return loaded


def _say(progress: bool, text: str) -> None:
    if progress:
        log.info("%s", text)


def _fit(spec: FitSpec, ev: Evaluator, petsc_args: list[str], progress: bool) -> FitResult:
    """Rank 0's part: design, TAO, Jacobian, files."""
    t0 = time.perf_counter()
    k = len(spec.parameters)
    ranks = ev.group.size
    _say(
        progress,
        f"chaints fit {spec.name}: {', '.join(spec.names)} against {len(spec.track)} frames "
        f"of {spec.track.source} on {ranks} rank{'s' if ranks > 1 else ''}; output {spec.output}",
    )
    design = ev.map(list(unit_sample("lhs", spec.design_n, k, spec.design_seed)), "design")
    start = min(design, key=lambda e: (e.cost, e.index))
    failed = sum(e.status != "ok" for e in design)
    _say(
        progress,
        f"design: {len(design)} runs ({failed} failed), best cost {start.cost:.6g} at "
        + _fmt_values(start.values),
    )
    solved = _solve(ev, start, progress)
    best, jac = _at_solution(spec, ev, solved.u)
    cov = uncertainty.covariance(jac, best.residual, absolute=spec.sigma is not None)
    chi2 = uncertainty.reduced_chi2(best.residual, k)
    notes = _notes(spec, best, np.sqrt(np.diag(cov)), chi2)
    if solved.stalled is not None:
        notes.insert(
            0,
            f"stopped at TAO iteration {solved.stalled}: the best cost improved by less than "
            f"{STALL_RTOL:g} of itself over {STALL_ITERATIONS} iterations (CONVERGED_USER)",
        )
    solution = Solution(
        best=best,
        jacobian=jac,
        covariance=cov,
        correlation=uncertainty.correlation(cov),
        status=_reason_name(solved.reason),
        converged=solved.reason > 0 and best.status == "ok",
        tao_type=solved.tao_type,
        iterations=solved.iterations,
        wall=time.perf_counter() - t0,
        notes=notes,
    )
    case_file = spec.output / BEST_FILE if (spec.output / BEST_FILE).exists() else None
    report_file = report.write(
        spec.output / REPORT_FILE,
        spec,
        ev.history,
        solution,
        petsc_args=petsc_args,
        versions=versions(),
        ranks=ranks,
    )
    names = spec.names
    corr = solution.correlation
    return FitResult(
        status=solution.status,
        converged=solution.converged,
        parameters=dict(best.values),
        sigma={n: float(s) for n, s in zip(names, solution.sigma, strict=True)},
        correlation={
            a: {b: float(corr[i, j]) for j, b in enumerate(names)} for i, a in enumerate(names)
        },
        cost=best.cost,
        chi2_reduced=chi2,
        evaluations=len(ev.history),
        failed=sum(e.status != "ok" for e in ev.history),
        iterations=solution.iterations,
        tao_type=solution.tao_type,
        wall=solution.wall,
        output=spec.output,
        report=report_file,
        case_file=case_file,
        notes=notes,
    )


@dataclasses.dataclass
class _Solved:
    """Where TAO ended, and why."""

    u: np.ndarray  # the solution, unit coordinates
    reason: int  # TAO's converged reason (> 0: converged)
    tao_type: str
    iterations: int
    stalled: int | None  # the iteration at which the best cost stalled (CONVERGED_USER)


def _solve(ev: Evaluator, start: Evaluation, progress: bool) -> _Solved:
    """TAO from the design's best point, every evaluation a model run of ``ev``."""
    k, m = len(start.u), len(start.residual)
    tao = PETSc.TAO().create(PETSc.COMM_SELF)
    tao.setType(DEFAULT_TYPE)
    tao.setMaximumFunctionEvaluations(MAX_FUNCS)
    x = PETSc.Vec().createSeq(k, comm=PETSc.COMM_SELF)
    x.setArray(start.u)  # type: ignore[arg-type]  # petsc4py's stubs: a Sequence, not an array
    lower, upper = x.duplicate(), x.duplicate()
    lower.set(0.0)
    upper.set(1.0)
    tao.setVariableBounds((lower, upper))
    R = PETSc.Vec().createSeq(m, comm=PETSc.COMM_SELF)
    J = PETSc.Mat().createDense((m, k), comm=PETSc.COMM_SELF)
    J.setUp()

    def at(X: PETSc.Vec) -> Evaluation:
        return ev.map([X.getArray(readonly=True).copy()], "tao")[0]

    def derivative(X: PETSc.Vec) -> tuple[Evaluation, np.ndarray]:
        """Forward differences, one run per parameter, on as many ranks (steps inward at 1)."""
        u = X.getArray(readonly=True).copy()
        centre = at(X)
        steps = np.where(u + FD_STEP <= 1.0, FD_STEP, -FD_STEP)
        points = [u + steps[j] * np.eye(k)[j] for j in range(k)]
        runs = ev.map(points, "derivative")
        cols = [(e.residual - centre.residual) / steps[j] for j, e in enumerate(runs)]
        return centre, np.column_stack(cols)

    def residual_cb(tao: PETSc.TAO, X: PETSc.Vec, F: PETSc.Vec) -> None:
        F.setArray(at(X).residual)  # type: ignore[arg-type]  # stubs: a Sequence, not an array

    def jacobian_cb(tao: PETSc.TAO, X: PETSc.Vec, Jm: PETSc.Mat, P: PETSc.Mat) -> None:
        _, jac = derivative(X)
        Jm.setValues(range(m), range(k), jac.ravel())  # type: ignore[arg-type]  # as above
        Jm.assemble()

    def objective_cb(tao: PETSc.TAO, X: PETSc.Vec) -> float:
        return at(X).cost

    def gradient_cb(tao: PETSc.TAO, X: PETSc.Vec, G: PETSc.Vec) -> None:
        centre, jac = derivative(X)
        G.setArray(jac.T @ centre.residual)

    best_costs: list[float] = []
    stalled: list[int] = []

    def monitor(tao: PETSc.TAO) -> None:
        it = tao.getIterationNumber()
        best = min(e.cost for e in ev.history)
        best_costs.append(best)
        _say(progress, f"tao {it}: {len(ev.history)} runs, best cost {best:.6g}")
        if len(best_costs) > STALL_ITERATIONS and best_costs[-1 - STALL_ITERATIONS] - best <= (
            STALL_RTOL * best
        ):
            stalled.append(it)
            # the stubs type the named reasons as int, setConvergedReason as their class
            tao.setConvergedReason(PETSc.TAO.ConvergedReason.CONVERGED_USER)  # type: ignore[arg-type]

    tao.setResidual(residual_cb, R)
    tao.setJacobianResidual(jacobian_cb, J, J)
    tao.setObjective(objective_cb)
    tao.setGradient(gradient_cb, x.duplicate())
    tao.setFromOptions()
    # BRGN iterates in its subsolver, which alone calls monitors
    (tao.getBRGNSubsolver() if tao.getType() == "brgn" else tao).setMonitor(monitor)
    tao.solve(x)
    solved = _Solved(
        u=x.getArray(readonly=True).copy(),
        reason=code_of(tao),
        tao_type=tao.getType(),
        iterations=tao.getIterationNumber(),
        stalled=stalled[0] if stalled else None,
    )
    tao.destroy()
    return solved


def _at_solution(spec: FitSpec, ev: Evaluator, u_best: np.ndarray) -> tuple[Evaluation, np.ndarray]:
    """The run at the solution (it writes the best-fit case file) and, from central
    differences around it, the Jacobian d residual / d parameter, for the uncertainties."""
    k = len(u_best)
    spec.output.mkdir(parents=True, exist_ok=True)
    points, h = [u_best], np.zeros((k, 2))
    for j in range(k):
        lo, hi = max(u_best[j] - JACOBIAN_STEP, 0.0), min(u_best[j] + JACOBIAN_STEP, 1.0)
        h[j] = lo - u_best[j], hi - u_best[j]
        for s in (lo, hi):
            p = u_best.copy()
            p[j] = s
            points.append(p)
    runs = ev.map(points, "jacobian", outputs={0: spec.output / BEST_FILE})
    best = runs[0]
    jac_u = np.column_stack(
        [
            (runs[2 + 2 * j].residual - runs[1 + 2 * j].residual) / (h[j, 1] - h[j, 0])
            for j in range(k)
        ]
    )
    dvalue = np.array([p.derivative(best.values[p.name]) for p in spec.parameters])
    return best, jac_u / dvalue


#: reduced chi2 above which a fit with a given sigma is reported as poor
POOR_FIT = 2.0


def _notes(spec: FitSpec, best: Evaluation, sigma: np.ndarray, chi2: float) -> list[str]:
    """What a user should know before trusting the numbers."""
    notes = []
    if best.status != "ok":
        notes.append(f"the run at the solution failed: {best.reason}")
    for p, u, s in zip(spec.parameters, best.u, sigma, strict=True):
        if min(u, 1.0 - u) < 1e-6:
            side = "lower" if u < 0.5 else "upper"
            notes.append(
                f"{p.name} is at its {side} bound ({best.values[p.name]:.6g}): the best value "
                "may lie beyond it, and its sigma is one-sided at best"
            )
        if not np.isfinite(s):
            notes.append(f"the track does not determine {p.name} (its sigma is infinite)")
    if spec.sigma is not None and chi2 > POOR_FIT:
        notes.append(
            f"reduced chi2 is {chi2:.3g}: the misses are larger than sigma; a wrong sigma, a "
            "model that cannot follow the film, or a local minimum (a larger design: n tests that)"
        )
    return notes


def _fmt_values(values: dict[str, float]) -> str:
    return ", ".join(f"{k} = {v:.6g}" for k, v in values.items())


def synthetic_track(
    spec_case: Any,
    times: np.ndarray,
    *,
    sigma: float = 0.0,
    seed: int = 0,
    t_offset: float = 0.0,
    with_x: bool = True,
) -> Track:
    """A film made from the model: ``spec_case``'s tip at film ``times``, Gaussian noise ``sigma``.

    For testing fits against known parameters and for the demo's track. The
    case must reach ``max(times) - t_offset``.
    """
    res = run_case(spec_case)
    if res.status != "ok":
        raise RuntimeError(f"synthetic track: the case failed: {res.reason}")
    tip = tip_at(
        np.asarray(times) - t_offset, res.tip["t"], res.tip["position"], res.tip["velocity"]
    )
    if not np.isfinite(tip).all():
        raise ValueError("synthetic track: the case ends before the last time; raise its t_end")
    rng = np.random.default_rng(seed)
    noise = rng.normal(0.0, sigma, size=tip.shape) if sigma > 0 else np.zeros_like(tip)
    tip = tip + noise
    return Track(t=np.asarray(times, dtype=float), y=tip[:, 1], x=tip[:, 0] if with_x else None)


def _reason_name(code: int) -> str:
    """TAO's converged reason by name (CONVERGED_GATOL, DIVERGED_MAXFCN, ...)."""
    R = PETSc.TAO.ConvergedReason
    for name in dir(R):
        if name.startswith(("CONVERGED_", "DIVERGED_")) and int(getattr(R, name)) == code:
            return name
    return str(code)
