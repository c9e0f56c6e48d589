"""PETSc's converged-reason codes as their names, for failure messages."""

from __future__ import annotations

from petsc4py import PETSc


def _names(enum: type) -> dict[int, str]:
    return {v: k for k, v in vars(enum).items() if not k.startswith("_") and isinstance(v, int)}


TS_REASONS = _names(PETSc.TS.ConvergedReason)
SNES_REASONS = _names(PETSc.SNES.ConvergedReason)
