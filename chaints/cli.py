"""The ``chaints`` command: argument parsing and exit codes only.

Exit status: 0 success, 1 a simulation failed (reason printed), 2 bad input.
Single-dash options (``-ts_type arkimex``) go to PETSc's options database.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Callable, Sequence

from .case import InputError

EXIT_OK, EXIT_FAILED, EXIT_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's own exit status is 2 as well
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message}\n")


def _add_run(sub) -> None:
    p = sub.add_parser("run", help="simulate one case file",
                       description="Simulate one case. PETSc options (e.g. -ts_type arkimex "
                                   "-ts_rtol 1e-8) may follow.")
    p.add_argument("case", type=Path, help="case file (YAML)")
    p.add_argument("-o", "--output", type=Path, help="HDF5 output (default: CASE with .h5)")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")


def _cmd_run(args: argparse.Namespace, petsc_args: list[str]) -> int:
    from .case import load_case
    from .options import init

    case = load_case(args.case)
    init(petsc_args)
    from .run import run_case

    out = args.output or args.case.with_suffix(".h5")
    res = run_case(case, out)
    if args.json:
        print(json.dumps({"status": res.status, "reason": res.reason, **res.metrics,
                          "solver": res.solver}, default=_json_default, allow_nan=True))
    else:
        _print_summary(args.case, res)
    if res.status != "ok":
        if args.json:
            print(f"chaints: case failed: {res.reason}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _json_default(value):
    return str(value)


def _print_summary(case_path: Path, res) -> None:
    from .metrics import METRICS

    print(f"{case_path}: {res.status}" + (f" ({res.reason})" if res.reason else ""))
    for name, value in res.metrics.items():
        shown = "nan" if math.isnan(value) else f"{value:.6g}"
        print(f"  {name:<20} {shown:>12} {METRICS[name][0]}")
    s = res.solver
    if "steps" in s:
        print(f"  solver: {s['ts_type']}, {s['steps']} steps ({s['rejected_steps']} rejected), "
              f"{s['snes_iterations']} SNES / {s['ksp_iterations']} KSP iterations, "
              f"{s['function_evals']} F / {s['jacobian_evals']} J evaluations, "
              f"{s['converged_reason']}, wall {s['wall_time']:.2f} s")
    if res.path:
        print(f"  written: {res.path}")


COMMANDS: dict[str, tuple[Callable, Callable]] = {
    "run": (_add_run, _cmd_run),
}


def main(argv: Sequence[str] | None = None) -> int:
    from .options import split_petsc_args

    ours, petsc_args = split_petsc_args(list(sys.argv[1:] if argv is None else argv))
    parser = _Parser(prog="chaints", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for add, _ in COMMANDS.values():
        add(sub)
    args = parser.parse_args(ours)
    try:
        return COMMANDS[args.command][1](args, petsc_args)
    except InputError as err:
        print(f"chaints: error: {err}", file=sys.stderr)
        return EXIT_INPUT


if __name__ == "__main__":
    sys.exit(main())
