"""The ``chaints`` command: argument parsing, what it prints, and exit codes.

Exit status (:mod:`chaints.errors`): 0 success, 1 a simulation failed (reason
printed) or an extra a command needs is not installed, 2 bad input; stopped by
SIGINT, SIGTERM or SIGUSR1 (:mod:`chaints._util.interrupt`): 128 + the signal
(130, 143, 138), one line on stderr saying what was kept. Single-dash options
(``-ts_type arkimex``) go to PETSc's options database. The files a command writes
name its command line in their ``history`` (:func:`chaints._util.provenance.invoked`).
Each command imports the layer it drives when it runs: the PETSc layer must be imported after
:func:`chaints.solver.options.init` has put the options in place, ``--help``
stays fast, and without the ``petsc`` extra ``sweep`` and ``fit`` still check
their input file first.

The library prints nothing: while a command runs, the ``chaints`` loggers' records
of INFO and above go to stderr, INFO as they are (a sweep's first line, progress
lines), warnings as ``chaints: warning: ...``.
"""

from __future__ import annotations

import argparse
import faulthandler
import json
import logging
import math
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn, TextIO

from ._util import interrupt
from ._util.atomicfile import WriteError
from ._util.provenance import command_line, history_line, invoked
from .errors import (
    EXIT_FAILED,
    EXIT_INCOMPLETE,
    EXIT_INPUT,
    EXIT_OK,
    InputError,
    Interrupted,
    OutputError,
)
from .solver.options import init, split_petsc_args

if TYPE_CHECKING:  # the layers a command drives are imported when it runs (the module doc)
    from .calibration.fit import FitResult
    from .solver.run import CaseResult

_Commands = argparse._SubParsersAction  # what add_subparsers returns: each command adds its parser

#: the optional modules a command may miss, and the extra that installs each
EXTRAS = {"petsc4py": "petsc", "mpi4py": "petsc", "matplotlib": "plot", "PIL": "plot"}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # argparse's own exit status is 2 as well
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message}\n")


def _add_run(sub: _Commands) -> None:
    p = sub.add_parser(
        "run",
        help="simulate one case file",
        description="Simulate one case into its case file (netCDF-4). PETSc options (e.g. "
        "-ts_type arkimex -ts_rtol 1e-8) may follow; the case file records them. An existing "
        "output file is refused unless --force is given.",
    )
    p.add_argument("case", type=Path, help="case file (YAML)")
    p.add_argument("-o", "--output", type=Path, help="case file to write (default: CASE with .h5)")
    p.add_argument(
        "--force",
        action="store_true",
        help="overwrite an existing output file (its history lines are kept)",
    )
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")


def _cmd_run(args: argparse.Namespace, petsc_args: list[str]) -> int:
    from ._util.paths import check_output_path
    from .schema.box import outside_box
    from .schema.case import load_case

    case = load_case(args.case)
    out = check_output_path(args.output or args.case.with_suffix(".h5"))
    existed = out.exists()
    if existed and not args.force:
        raise InputError(f"{out} exists: give --force to overwrite it, or another -o")
    for line in outside_box(case):  # still run: the schema's hard limits are what refuses
        print(f"chaints: warning: {args.case}: {line}", file=sys.stderr)
    _start_petsc(petsc_args, lambda: None)  # the case is checked
    from .solver.check import check_solver_options
    from .solver.run import run_case

    check_solver_options(case, petsc_args)
    with interrupt.handling(), invoked(ranks=1):
        res = run_case(case, out)
    if res.status == "interrupted":
        raise Interrupted(
            interrupt.requested() or 2, f"{res.reason}: {args.case} not run, {out} not written"
        )
    if existed:
        print(f"chaints: warning: {out} overwritten (--force)", file=sys.stderr)
    if args.json:
        print(
            json.dumps(
                {
                    "status": res.status,
                    "reason": res.reason,
                    **res.metrics,
                    "notes": res.notes,
                    "solver": res.solver,
                },
                default=_json_default,
                allow_nan=True,
            )
        )
    else:
        _print_summary(args.case, res)
    if res.status != "ok":
        if args.json:
            print(f"chaints: case failed: {res.reason}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _json_default(value: object) -> str:
    return str(value)


def _print_summary(case_path: Path, res: CaseResult) -> None:
    from .schema.quantities import METRICS

    print(f"{case_path}: {res.status}" + (f" ({res.reason})" if res.reason else ""))
    for name, value in res.metrics.items():
        shown = "nan" if math.isnan(value) else f"{value:.6g}"
        print(f"  {name:<20} {shown:>12} {METRICS[name][0]}")
    for note in res.notes:
        print(f"  note: {note}")
    s = res.solver
    if "steps" in s:
        print(
            f"  solver: {s['ts_type']}, {s['steps']} steps ({s['rejected_steps']} rejected), "
            f"{s['snes_iterations']} SNES / {s['ksp_iterations']} KSP iterations, "
            f"{s['function_evals']} F / {s['jacobian_evals']} J evaluations, "
            f"{s['converged_reason']}, wall {s['wall_time']:.2f} s"
        )
    if res.path:
        print(f"  written: {res.path}")


def _float_list(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None


def _key_value(text: str) -> tuple[str, str]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    return key.strip(), value.strip()


def _add_plot(sub: _Commands) -> None:
    p = sub.add_parser(
        "plot",
        help="figures from case files or a sweep dataset",
        description="Make one figure. KIND: sequence, kinematics, freefall, support, energy, "
        "phases, wave (case files .h5), map, convergence (a sweep dataset .nc), animate "
        "(one case file; GIF, or MP4 with ffmpeg), fit (a fit's output folder or its fit.nc). "
        "freefall also takes a dataset.",
    )
    p.add_argument("kind", help="figure kind")
    p.add_argument(
        "inputs", type=Path, nargs="+", help="case files (.h5) or one sweep dataset (.nc)"
    )
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        help="output file (default: <first input stem>_<kind>.png next to it; .gif for animate; "
        "fit of a folder: FOLDER/fit.png)",
    )
    p.add_argument("--label", action="append", help="legend label per input (repeat, in order)")
    g = p.add_argument_group("sequence, wave")
    g.add_argument(
        "--times-ms",
        type=_float_list,
        metavar="T1,T2,...",
        help="sequence: frame times in ms (nearest frames; default: evenly spaced); "
        "wave: the map's window T0,T1 in ms (default: from --zoom-ms before the whip to the end)",
    )
    g.add_argument(
        "--panels", type=int, help="sequence: number of evenly spaced panels (default 8)"
    )
    g = p.add_argument_group("kinematics")
    g.add_argument(
        "--sg-window", type=int, help="Savitzky-Golay window in frames, odd (default 11)"
    )
    g.add_argument("--sg-order", type=int, help="Savitzky-Golay polynomial order (default 3)")
    g.add_argument(
        "--solver",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="overlay the solver's own velocity and acceleration (default: for a single case only)",
    )
    g = p.add_argument_group("support, phases, wave")
    g.add_argument(
        "--zoom-ms",
        type=float,
        help="support: half-width of the zoom around the peak, ms (default 10); "
        "phases, wave: margin of the zoom either side of the whip, ms (default 5)",
    )
    g = p.add_argument_group("map, convergence")
    g.add_argument("--metric", help="metric variable (default fall_ratio)")
    g.add_argument("--x", dest="x_key", help="swept key on the x axis")
    g.add_argument("--y", dest="y_key", help="swept key on the y axis (map) or per line")
    g.add_argument("--style", choices=["heatmap", "lines"], help="map style (default heatmap)")
    g.add_argument(
        "--select",
        type=_key_value,
        action="append",
        metavar="KEY=VALUE",
        help="fix a swept key at its nearest value (repeat)",
    )
    g.add_argument(
        "--reference",
        type=float,
        help="reference value to mark (convergence; default: continuum 0.8472 "
        "for fall_ratio of a dissipation-free, gap-free case)",
    )
    g = p.add_argument_group("animate")
    g.add_argument("--fps", type=float, help="frames per second of the animation (default 20)")
    g.add_argument("--max-frames", type=int, help="at most this many frames (default 120)")


def _no_solver_options(command: str, petsc_args: list[str]) -> None:
    """Commands that run no solver take no PETSc options: name the first one given."""
    if petsc_args:
        raise InputError(f"{command}: unknown option {petsc_args[0]} ({command} runs no solver)")


def _cmd_plot(args: argparse.Namespace, petsc_args: list[str]) -> int:
    _no_solver_options("plot", petsc_args)
    from .plot import make

    options = {
        k: getattr(args, k)
        for k in (
            "times_ms",
            "panels",
            "sg_window",
            "sg_order",
            "solver",
            "zoom_ms",
            "metric",
            "x_key",
            "y_key",
            "style",
            "reference",
            "fps",
            "max_frames",
        )
    }
    options["select"] = dict(args.select) if args.select else None
    for path in make(args.kind, args.inputs, args.output, labels=args.label, **options):
        print(f"written: {path}")
    return EXIT_OK


def _add_sweep(sub: _Commands) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a parameter study (MPI: mpiexec -n N chaints sweep ...)",
        description="Run every case of a study file into per-case HDF5 files and "
        "one netCDF dataset. Cases already done are skipped. PETSc "
        "options (e.g. -ts_type arkimex) may follow; they apply to "
        "every case run, and each case file records them: a rerun whose options differ "
        "from those of the cases done says so (--restart recomputes those).",
    )
    p.add_argument("study", type=Path, help="study file (YAML)")
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        help="output folder (default: the study's 'output', or next to the study)",
    )
    p.add_argument(
        "--restart",
        action="store_true",
        help="recompute every case, even those already done (or failed)",
    )
    p.add_argument(
        "--slice",
        metavar="K/M",
        dest="slice_spec",
        help="run only slice K of M (1 <= K <= M), e.g. for a job array; "
        "then build the dataset with 'chaints merge'",
    )
    p.add_argument(
        "--progress",
        choices=("auto", "bar", "log", "none"),
        default="auto",
        help="progress on rank 0: a tqdm bar, log lines, or none; auto (default): "
        "a bar when stderr is a terminal, else log lines (under mpiexec the "
        "ranks have no terminal: ask for --progress bar)",
    )
    p.add_argument(
        "--no-progress",
        dest="progress",
        action="store_const",
        const="none",
        help="same as --progress none",
    )


def _check_study(args: argparse.Namespace) -> None:
    """The study file and ``--slice``, as rank 0 checks them (for a machine without PETSc)."""
    from .schema.study import load_study, parse_slice

    study = load_study(args.study, output=args.output)
    if args.slice_spec is not None:
        study.slice(*parse_slice(args.slice_spec))


def _cmd_sweep(args: argparse.Namespace, petsc_args: list[str]) -> int:
    _start_petsc(petsc_args, lambda: _check_study(args))
    from mpi4py import MPI

    from .parallel.sweep import run_study

    try:
        res = run_study(
            args.study,
            petsc_args=petsc_args,
            output=args.output,
            restart=args.restart,
            slice_spec=args.slice_spec,
            progress=args.progress,
        )
    except OutputError as err:  # only the dataset refused: the table of the cases all the same
        if err.echo and err.result is not None:
            print(err.result.report())
        raise
    if MPI.COMM_WORLD.Get_rank() == 0:
        print(res.report())
    return EXIT_FAILED if res.failed else EXIT_INCOMPLETE if res.deferred else EXIT_OK


def _add_merge(sub: _Commands) -> None:
    p = sub.add_parser(
        "merge",
        help="rebuild a study's dataset from its case files",
        description="Rebuild OUTPUT_DIR/<study>.nc from the case files in "
        "OUTPUT_DIR (after a job array or a crash).",
    )
    p.add_argument("output_dir", type=Path, help="the sweep's output folder")
    p.add_argument(
        "--study", type=Path, help="study file (default: the study stored in the newest case file)"
    )


def _cmd_merge(args: argparse.Namespace, petsc_args: list[str]) -> int:
    _no_solver_options("merge", petsc_args)
    from .store.dataset import merge

    path, study = merge(args.output_dir, history=history_line(), study_file=args.study)
    print(f"dataset: {path}")
    return EXIT_OK


def _add_status(sub: _Commands) -> None:
    p = sub.add_parser(
        "status",
        help="done, failed and remaining cases of a sweep's output folder",
        description="Report a study's output folder without running anything: cases done "
        "(ok, failed with their reasons), cases remaining and the core-hours they need "
        "(estimated from the cases already done).",
    )
    p.add_argument("output_dir", type=Path, help="the sweep's output folder")
    p.add_argument("--study", type=Path, help="study file (default: the one stored in the folder)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _cmd_status(args: argparse.Namespace, petsc_args: list[str]) -> int:
    _no_solver_options("status", petsc_args)
    from dataclasses import asdict

    from .store.folder import read_study
    from .store.status import format_status, study_status

    st = study_status(read_study(args.output_dir, args.study))
    print(json.dumps(asdict(st)) if args.json else format_status(st))
    return EXIT_OK


def _add_verify(sub: _Commands) -> None:
    p = sub.add_parser(
        "verify",
        help="read every case file of a sweep's output folder and name the damaged ones "
        "(MPI: mpiexec -n N)",
        description="Read every case file in OUTPUT_DIR in full: compare it with the sha256 "
        "its ledger record keeps and its arrays with their checksums, and name the damaged "
        "ones (sweep, status and merge believe the ledger without reading the files). Exit "
        "status 1 when one is damaged. With --recompute, move them aside "
        "(*.h5.damaged) and run the sweep again on the folder; PETSc options may follow.",
    )
    p.add_argument("output_dir", type=Path, help="the sweep's output folder")
    p.add_argument("--study", type=Path, help="study file (default: the one stored in the folder)")
    p.add_argument(
        "--recompute",
        action="store_true",
        help="move the damaged files aside and recompute them (a sweep on the folder)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _cmd_verify(args: argparse.Namespace, petsc_args: list[str]) -> int:
    if args.recompute:
        _start_petsc(petsc_args, lambda: None)
    else:
        _no_solver_options("verify", petsc_args)
    from dataclasses import asdict

    from mpi4py import MPI

    from .parallel.verify import verify_folder

    res = verify_folder(
        args.output_dir, study_file=args.study, recompute=args.recompute, petsc_args=petsc_args
    )
    if MPI.COMM_WORLD.Get_rank() == 0:
        print(json.dumps(asdict(res)) if args.json else res.report())
    return EXIT_FAILED if res.damaged and not res.recomputed else EXIT_OK


def _add_fit(sub: _Commands) -> None:
    p = sub.add_parser(
        "fit",
        help="fit model parameters to a filmed tip track (PETSc TAO; MPI: mpiexec -n N)",
        description="Least-squares fit of the fit file's parameters to its tip track: a "
        "Latin-hypercube start, then PETSc TAO (POUNDERS by default; -tao_type brgn and "
        "other TAO options may follow, as may TS options for the runs), then the "
        "uncertainties from the Jacobian. Writes OUT/fit.nc and OUT/best.h5.",
    )
    p.add_argument("fit", type=Path, help="fit file (YAML)")
    p.add_argument(
        "-o", "--output", type=Path, help="output folder (default: the fit file's 'output')"
    )
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")


def _check_fit(args: argparse.Namespace) -> None:
    """The fit file, as rank 0 checks it (for a machine without PETSc)."""
    from .calibration.spec import load_fit

    load_fit(args.fit, output=args.output)


def _cmd_fit(args: argparse.Namespace, petsc_args: list[str]) -> int:
    _start_petsc(petsc_args, lambda: _check_fit(args))
    from mpi4py import MPI

    from .calibration.fit import run_fit

    res = run_fit(args.fit, petsc_args=petsc_args, output=args.output, progress=not args.json)
    if MPI.COMM_WORLD.Get_rank() == 0:
        if args.json:
            print(json.dumps(res.summary(), default=_json_default))
        else:
            print(_fit_summary(res))
    return EXIT_OK if res.converged else EXIT_FAILED


def _fit_summary(res: FitResult) -> str:
    lines = [
        f"fit: {res.status} after {res.evaluations} runs ({res.failed} failed), "
        f"{res.iterations} TAO iterations of {res.tao_type}, {res.wall:.1f} s"
    ]
    width = max(len(n) for n in res.parameters)
    for name, value in res.parameters.items():
        lines.append(f"  {name:<{width}} = {value:.6g} +- {res.sigma[name]:.2g}")
    lines.append(f"cost {res.cost:.6g}, reduced chi2 {res.chi2_reduced:.4g}")
    lines += [f"note: {note}" for note in res.notes]
    lines.append(f"report: {res.report}")
    if res.case_file is not None:
        lines.append(f"best-fit case: {res.case_file}")
    return "\n".join(lines)


def _start_petsc(petsc_args: list[str], check_input: Callable[[], None]) -> None:
    """Start MPI and PETSc (:func:`init`). Without petsc4py or mpi4py, ``check_input()``
    first: a bad input file is still its one line and exit status 2, a good one gets the
    line saying what to install (:func:`_not_installed`)."""
    try:
        init(petsc_args)
    except ModuleNotFoundError as err:
        if _missing_extra(err) is None:
            raise
        check_input()
        raise


def _missing_extra(err: ModuleNotFoundError) -> str | None:
    """The extra (:data:`EXTRAS`) that installs the module ``err`` misses, None if none does."""
    return EXTRAS.get((err.name or "").split(".")[0])


def _not_installed(command: str, err: ModuleNotFoundError, extra: str) -> str:
    """The one line of a command whose extra is not installed."""
    module = (err.name or "").split(".")[0]
    return (
        f"chaints {command} needs {module} (the {extra} extra), which is not installed: "
        f"pip install 'chaints[{extra}]' (README, \"Set-up\")"
    )


class _Lines(logging.Formatter):
    """The library's log records as the command's lines: INFO as it is, a warning (or worse)
    as ``chaints: warning: ...`` (``chaints: error: ...``)."""

    def __init__(self) -> None:
        super().__init__("%(message)s")
        self.warning = logging.Formatter("chaints: warning: %(message)s")
        self.error = logging.Formatter("chaints: error: %(message)s")

    def format(self, record: logging.LogRecord) -> str:
        if record.levelno >= logging.ERROR:
            return self.error.format(record)
        if record.levelno >= logging.WARNING:
            return self.warning.format(record)
        return super().format(record)


class _Stderr(logging.StreamHandler):
    """A handler writing to whatever ``sys.stderr`` is when a record comes (as logging's
    last resort does): a test may swap it between commands."""

    def __init__(self) -> None:
        logging.Handler.__init__(self)

    @property
    def stream(self) -> TextIO:
        return sys.stderr


@contextmanager
def _logging_to_stderr() -> Iterator[None]:
    """The ``chaints`` loggers' records of INFO and above on stderr, for one command."""
    logger = logging.getLogger("chaints")
    handler = _Stderr()
    handler.setFormatter(_Lines())
    level = logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)


COMMANDS: dict[str, tuple[Callable, Callable]] = {
    "run": (_add_run, _cmd_run),
    "plot": (_add_plot, _cmd_plot),
    "sweep": (_add_sweep, _cmd_sweep),
    "merge": (_add_merge, _cmd_merge),
    "status": (_add_status, _cmd_status),
    "verify": (_add_verify, _cmd_verify),
    "fit": (_add_fit, _cmd_fit),
}


def main(argv: Sequence[str] | None = None) -> int:
    # a crash in a compiled kernel prints the Python stack
    if sys.__stderr__ is not None and not faulthandler.is_enabled():
        faulthandler.enable(sys.__stderr__)
    given = list(sys.argv[1:] if argv is None else argv)
    ours, petsc_args = split_petsc_args(given)
    parser = _Parser(
        prog="chaints",
        description="The free-falling U-folded chain (Markou et al. 2023) "
        "on PETSc TS, one case or a parameter study on MPI.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for add, _ in COMMANDS.values():
        add(sub)
    args = parser.parse_args(ours)
    try:
        with _logging_to_stderr(), invoked(command_line(given)):
            return COMMANDS[args.command][1](args, petsc_args)
    except ModuleNotFoundError as err:  # an extra not installed: say which
        extra = _missing_extra(err)
        if extra is None:
            raise
        print(f"chaints: error: {_not_installed(args.command, err, extra)}", file=sys.stderr)
        return EXIT_FAILED
    except Interrupted as err:  # run, sweep, fit: they install the handlers
        if err.message:
            print(f"chaints: {err.message}", file=sys.stderr, flush=True)
        return err.exit_status
    except InputError as err:
        if err.echo:
            print(f"chaints: error: {err}", file=sys.stderr)
        return EXIT_INPUT
    except (OutputError, WriteError) as err:  # a full or read-only disk
        if getattr(err, "echo", True):
            print(f"chaints: error: {err}", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
