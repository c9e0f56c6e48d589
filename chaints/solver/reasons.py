"""PETSc's converged-reason codes as their names, for failure messages."""

from __future__ import annotations

from typing import cast

from petsc4py import PETSc


def _names(enum: type) -> dict[int, str]:
    return {v: k for k, v in vars(enum).items() if not k.startswith("_") and isinstance(v, int)}


TS_REASONS = _names(PETSc.TS.ConvergedReason)
SNES_REASONS = _names(PETSc.SNES.ConvergedReason)


def code_of(solver: PETSc.TS | PETSc.SNES | PETSc.TAO) -> int:
    """The code of ``solver``'s converged reason, a key of the tables above."""
    # petsc4py returns the int; its stubs type it as the class of the named codes
    return cast(int, solver.getConvergedReason())
