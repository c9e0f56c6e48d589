"""One case end to end: rest shape, release, metrics, case file.

A simulation failure never raises: it comes back as ``status = "failed"``
with a reason a user can act on, and the case file records it too. A case
stopped by a signal (:mod:`chaints._util.interrupt`) comes back as
``status = "interrupted"`` and writes nothing: it is not a result, and a
rerun computes it.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mpi4py
import numpy as np
import petsc4py
from mpi4py import MPI
from petsc4py import PETSc

from .._util import interrupt
from .._util.provenance import history_line, python_call
from .._version import __version__
from ..model import metrics
from ..schema.case import Case
from ..store import casefile
from .equilibrium import EquilibriumError, solve_equilibrium
from .problem import command_line_options, integrate


@dataclass
class CaseResult:
    """Outcome of one case: ``status`` is "ok", "failed" or "interrupted", ``reason`` says why.

    Attributes
    ----------
    status : str
        ``"ok"``; ``"failed"`` (the run or its rest shape failed: a result, recorded);
        ``"interrupted"`` (stopped by a signal: not a result, nothing written).
    reason : str
        Why it failed or stopped, one line a user can act on (PETSc's converged reason,
        ``max_steps``, ``max_wall``, a bend through pi, ...); empty when ok.
    metrics : dict of str to float
        Every metric of :data:`chaints.schema.quantities.METRICS`, NaN for a phase the run
        did not reach (and for all of them when it failed before any frame).
    solver : dict
        Solver statistics: steps, rejected steps, SNES and KSP iterations, evaluations,
        the converged reason, ``t_reached``, ``wall_time``, the rest shape's residual and
        method.
    path : pathlib.Path or None
        The case file written, None without ``output``.
    digest : str
        The sha256 (hex) of the case file's bytes, from its image in memory; empty without
        ``output``.
    notes : list of str
        The phases the run did not reach (their metrics are NaN).
    series : dict of str to numpy.ndarray
        The frame times and the tip height and support tension at them (``time``,
        ``tip_y``, ``support_tension``), the time series a sweep's dataset carries;
        empty when the run produced no frames.
    tip : dict of str to numpy.ndarray
        The tip's frames (``t``, ``position``, ``velocity``, shape (frames, 2)) that a fit
        compares with a film; empty when the run produced no frames.
    """

    status: str
    reason: str
    metrics: dict[str, float]
    solver: dict[str, Any]
    path: Path | None = None
    digest: str = ""
    notes: list[str] = field(default_factory=list)
    series: dict[str, np.ndarray] = field(default_factory=dict)
    tip: dict[str, np.ndarray] = field(default_factory=dict)


def run_case(
    case: Case, output: str | Path | None = None, extra_attrs: dict[str, Any] | None = None
) -> CaseResult:
    """Solve ``case``: its rest shape, the release, the metrics; write its file if asked.

    PETSc options must already be in the options database
    (:func:`chaints.solver.options.init`); they apply to the TS, its SNES, KSP and PC. The
    case file records them (the root attribute ``petsc_options``, :func:`provenance`), the
    tolerances the TS ran with (``/solver``: ``rtol_effective``, ...) and, on top of the
    replaced file's ``history``, the command that ran
    (:func:`chaints._util.provenance.history_line`; from Python: ``run_case(...)``).
    A simulation failure never raises: it comes back as ``status = "failed"`` with its
    reason, and the case file records it too, with the frames computed so far. On a stop
    request (:mod:`chaints._util.interrupt`) the run ends at its next step and comes back
    ``"interrupted"``, with nothing written; so does any error raised while a stop request
    is pending (a KeyboardInterrupt inside a PETSc callback surfaces as ``PETSc.Error``).

    Parameters
    ----------
    case
        The case (:func:`chaints.schema.case.load_case`, ``chaints.Case(...)``).
    output
        The case file to write (netCDF-4, docs/case.md); None writes nothing.
    extra_attrs
        More root attributes for the case file, after :func:`provenance`; a sweep adds its
        bookkeeping.

    Returns
    -------
    CaseResult
        Status, reason, metrics, solver statistics, the file written and the time series.

    Raises
    ------
    chaints._util.atomicfile.WriteError
        The disk refused the case file (full, read-only); nothing is left under ``output``.
    """
    wall0 = time.perf_counter()
    arrays: dict[str, np.ndarray] = {}
    solver: dict[str, Any] = {}
    notes: list[str] = []
    values = metrics.undefined()
    ran_with = provenance()  # before the case's own options are pushed
    try:
        if interrupt.requested():
            return _interrupted(solver, wall0)
        X0, eq = solve_equilibrium(case)
        solver["equilibrium_residual"] = eq["full"]["residual"]
        solver["equilibrium_method"] = "+".join(f"{k}:{v['method']}" for k, v in eq.items())
        if interrupt.requested():
            return _interrupted(solver, wall0)
        traj = integrate(case, X0)
        solver.update(traj.solver)
        status, reason = traj.status, traj.reason
        if status == "interrupted":
            return _interrupted(solver, wall0, reason)
        energy = metrics.frame_energies(case, traj)
        front = metrics.wave_front(traj)
        values = metrics.compute(case, traj, energy, front)
        arrays = {
            "t": traj.time,
            "nodes/position": traj.position,
            "nodes/velocity": traj.velocity,
            "tip/position": traj.position[:, -1],
            "tip/velocity": traj.velocity[:, -1],
            "tip/acceleration": traj.tip_acceleration,
            "support/force": traj.support_force,
            **{f"energy/{k}": v for k, v in energy.items()},
            "elements/tension": traj.tension,
            "wave/front": front[0],
        }
        notes = metrics.notes(traj)
    except Exception as err:  # a failed case is recorded, never fatal to a sweep
        if interrupt.requested():  # e.g. a KeyboardInterrupt come back as PETSc.Error
            return _interrupted(solver, wall0)
        if isinstance(err, EquilibriumError):
            status, reason = "failed", f"equilibrium: {err}"
        else:
            status = "failed"
            last = traceback.extract_tb(err.__traceback__)[-1]
            reason = f"{type(err).__name__}: {err} ({Path(last.filename).name}:{last.lineno})"
    solver["wall_time"] = time.perf_counter() - wall0
    written = None
    if output is not None:
        attrs = {**ran_with, **(extra_attrs or {})}
        written = casefile.write(
            output,
            params=case.resolved(),
            arrays=arrays,
            metrics=values,
            solver=solver,
            status=status,
            reason=reason,
            extra_attrs=attrs,
            effective=case.model_params(),
            notes=notes,
            history=history_line(python_call("run_case", case, output)),
        )
    return CaseResult(
        status=status,
        reason=reason,
        metrics=values,
        solver=solver,
        path=None if written is None else written.path,
        digest="" if written is None else written.digest,
        series=casefile.series(arrays) if arrays else {},
        tip={k: arrays[f"tip/{k}"] for k in ("position", "velocity")} | {"t": arrays["t"]}
        if arrays
        else {},
        notes=notes,
    )


def _interrupted(solver: dict[str, Any], wall0: float, reason: str = "") -> CaseResult:
    """The result of a case stopped by a signal: nothing computed is kept, nothing written."""
    solver["wall_time"] = time.perf_counter() - wall0
    why = reason or f"interrupted ({interrupt.name(interrupt.requested())})"
    return CaseResult(status="interrupted", reason=why, metrics=metrics.undefined(), solver=solver)


def versions() -> dict[str, str]:
    """chaints, PETSc, petsc4py, MPI library and mpi4py versions of this process.

    Returns
    -------
    dict of str to str
        ``chaints_version``, ``petsc_version``, ``petsc4py_version``, ``mpi_library`` (the
        first line of MPI's own) and ``mpi4py_version``: root attributes of a case file.
    """
    major, minor, sub = PETSc.Sys.getVersion()
    return {
        "chaints_version": __version__,
        "petsc_version": f"{major}.{minor}.{sub}",
        "petsc4py_version": petsc4py.__version__,
        "mpi_library": MPI.Get_library_version().splitlines()[0].strip(),
        "mpi4py_version": mpi4py.__version__,
    }


def provenance() -> dict[str, str]:
    """How this process runs a case: :func:`versions` and ``petsc_options``, the PETSc
    options of its command line (:func:`chaints.solver.problem.command_line_options`).

    Returns
    -------
    dict of str to str
        The root attributes of a case file that say what ran it (a sweep's ledger records
        them too).
    """
    return {**versions(), "petsc_options": command_line_options()}
