"""The solver options of a case checked before any work: unknown names, bad values, bad types.

PETSc ignores an option nobody asks for (``-ts_typo 3``) and reports a bad
type name (``-ts_adapt_type bogus``) only once the TS is set up, in the
middle of a run. :func:`check_solver_options` builds the case's TS the way
:func:`chaints.solver.problem.integrate` does (its :func:`~chaints.solver.problem.push_options`,
:func:`~chaints.solver.problem.ChainProblem` and :func:`~chaints.solver.problem.create_ts`, on
the same case with :data:`CHECK_ELEMENTS` elements), plus the rest-shape
solvers' SNES and TSPSEUDO under the prefix ``eq_``, calls setFromOptions and
setUp, and then asks the options database which of the options given (the
case's ``petsc:`` mapping and the command line) were never read
(``PetscOptionsUsed``). Nothing is integrated.

Some options are read at other times than setting up the solvers, and so
are never flagged: see :data:`READ_ELSEWHERE`.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from petsc4py import PETSc

from ..errors import InputError
from ..schema.case import Case
from .equilibrium import newton_solver, pseudo_solver
from .options import split_petsc_args
from .problem import ChainProblem, create_ts, push_options, restore_options

#: elements of the small copy of the case whose solvers are set up (the least a case allows)
CHECK_ELEMENTS = 3

#: options read at other times than TS/SNES/KSP set-up, never flagged as unused; a name is
#: matched from its start (prefixes) or anywhere (the patterns of READ_ELSEWHERE_PATTERN):
#:
#: - ``tao_``: ``chaints fit``'s optimiser (TAO), set up by the fit, not per case;
#: - ``log_``, ``options_``, ``malloc``, ``memory_``, ``objects_``, ``info``, ``help``,
#:   ``version``, ``no_signal_handler``, ``on_error_``, ``fp_trap``, ``check_``,
#:   ``skip_petscrc``, ``start_in_debugger``, ``debugger``, ``stop_for_debugger``,
#:   ``display``, ``nox``, ``mpi_``, ``use_gpu_aware_mpi``, ``device_``, ``history``,
#:   ``viewer_``, ``draw_``, ``petsc``: PETSc's own, read by PetscInitialize (before any
#:   check) or PetscFinalize (after every run): -log_view, -options_left, -malloc_dump ...;
#: - ``*_view*``, ``*_converged_reason``, ``*_monitor_cancel``: viewers that TSSolve,
#:   SNESSolve and KSPSolve read when they finish (-ts_view, -ksp_converged_reason).
READ_ELSEWHERE = (
    "tao_",
    "log_",
    "options_",
    "malloc",
    "memory_",
    "objects_",
    "info",
    "help",
    "version",
    "no_signal_handler",
    "on_error_",
    "fp_trap",
    "check_",
    "skip_petscrc",
    "start_in_debugger",
    "debugger",
    "stop_for_debugger",
    "display",
    "nox",
    "mpi_",
    "use_gpu_aware_mpi",
    "device_",
    "history",
    "viewer_",
    "draw_",
    "petsc",
)
READ_ELSEWHERE_PATTERN = re.compile(r"_view|_converged_reason|_monitor_cancel")


def read_elsewhere(name: str) -> bool:
    """Whether option ``name`` (without its dash) is one :data:`READ_ELSEWHERE` allows."""
    name = name.lstrip("-")
    return name.startswith(READ_ELSEWHERE) or bool(READ_ELSEWHERE_PATTERN.search(name))


def _given(case: Case, petsc_args: Sequence[str]) -> dict[str, tuple[str, str]]:
    """Option name (no dash) -> (value, where it was given), the command line's winning."""
    out: dict[str, tuple[str, str]] = {}
    for key, value in case.petsc.items():
        text = "true" if value is True else "false" if value is False else str(value)
        out[key.lstrip("-")] = (text, "in the case's petsc: mapping")
    _, args = split_petsc_args(list(petsc_args))
    for i, tok in enumerate(args):
        if tok.startswith("-") and not _is_value(args, i):
            value = args[i + 1] if i + 1 < len(args) and _is_value(args, i + 1) else ""
            out[tok.lstrip("-")] = (value, "on the command line")
    return out


def _is_value(args: Sequence[str], i: int) -> bool:
    """Whether ``args[i]`` is the value of the option before it (split_petsc_args' pairing)."""
    return i > 0 and (not args[i].startswith("-") or not args[i].lstrip("-")[:1].isalpha())


def _petsc_message(err: PETSc.Error) -> str:
    """PETSc's own last line of an error (``Unknown TS type: nonsense``), without the rank."""
    lines = [ln.split("]", 1)[-1].strip() for ln in str(err).splitlines()[1:]]
    lines = [ln for ln in lines if ln and "()" not in ln.split(" at ")[0]]
    # PETSc.Error sets ierr in its __init__; petsc4py's stub does not declare it
    return lines[-1] if lines else f"PETSc error code {err.ierr}"  # type: ignore[attr-defined]


def _set_up(case: Case) -> None:
    """The case's TS and the rest shape's solvers, set up from the options; nothing solved."""
    prob = ChainProblem(case)
    ts = create_ts(case, prob)
    # integrate() adds TS events (TSSetEventHandler reads the -ts_event_* options)
    ts.setEventHandler([0], [False], lambda ts_, t, U, fvalue: None, None)
    ts.setFromOptions()
    ts.setSolution(PETSc.Vec().createSeq(prob.size, comm=PETSc.COMM_SELF))
    ts.setUp()
    # the rest shape (chaints.solver.equilibrium): a Newton SNES and a TSPSEUDO, prefix eq_
    snes = newton_solver()
    snes.setFromOptions()
    pseudo = pseudo_solver()
    pseudo.setFromOptions()
    for obj in (ts, snes, pseudo):
        obj.destroy()


def _ts_types() -> list[str]:
    return sorted({v for k, v in vars(PETSc.TS.Type).items() if not k.startswith("_")})


def check_solver_options(case: Case, petsc_args: Sequence[str] = ()) -> None:
    """Refuse, as one :class:`InputError` line, solver options PETSc would ignore or reject.

    ``petsc_args`` are the command line's PETSc options (``["-ts_type",
    "arkimex"]``), already in the options database (:func:`chaints.solver.options.init`);
    the case's ``petsc:`` mapping is pushed under them and taken out again, so
    the database is left as it was. Raised for: the case's ``ts_type`` not a TS
    type; an option whose value PETSc rejects (a type name, a number); an option
    given that no solver read (unless :func:`read_elsewhere`). Collective only
    over ``PETSc.COMM_SELF``: call it on every rank, or on one and broadcast.
    """
    given = _given(case, petsc_args)
    try:
        small = case.replace(n_elements=CHECK_ELEMENTS)
    except InputError:
        small = case
    opts = PETSc.Options()
    before = push_options(small)
    try:
        try:
            _set_up(small)
        except PETSc.Error as err:
            raise _input_error(case, given, err) from None
        unused = [n for n in given if not read_elsewhere(n) and not opts.used(n)]
    finally:
        restore_options(before)
    if unused:
        name = unused[0]
        raise InputError(
            f"unknown PETSc option -{name} (given {given[name][1]}); PETSc did not use it"
        )


def _input_error(case: Case, given: dict[str, tuple[str, str]], err: PETSc.Error) -> InputError:
    """The one line for a PETSc error in set-up: the option whose value PETSc rejected."""
    why = _petsc_message(err)
    words = set(re.findall(r"[^\s\"':,]+", why))
    for name, (value, where) in given.items():
        if value and value in words:
            return InputError(
                f"PETSc option -{name} (given {where}): value {value!r} is not allowed: "
                f"PETSc says: {why}"
            )
    if case.ts_type in words and "ts_type" not in given:
        return InputError(
            f"key 'ts_type': value {case.ts_type!r} is not allowed: PETSc has no such TS type; "
            "known: " + ", ".join(_ts_types())
        )
    return InputError(f"the solver options were refused by PETSc: {why}")
