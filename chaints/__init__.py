"""chaints: the free-falling U-folded chain of Markou et al. (2023) on PETSc TS.

The public API, for scripts and notebooks (the model: docs/model.md)::

    import chaints
    case = chaints.load_case("studies/paper_T2.yaml")        # or chaints.Case(opening=0.087)
    result = chaints.run_case(case, "t2.h5")                  # metrics, status, reason
    study = chaints.load_study("studies/smoke.yaml")
    sweep = chaints.run_study(study)                          # collective over MPI.COMM_WORLD
    ds = chaints.open_study(sweep.dataset)                    # xarray.Dataset
    tree = chaints.open_case("t2.h5")                         # xarray.DataTree
    fit = chaints.run_fit(chaints.load_fit("studies/fit_synthetic.yaml"))  # collective
    print(fit.parameters, fit.sigma)                          # docs/fit.md

``Case``, ``load_case`` and ``load_study`` need no PETSc; ``run_case`` and
``run_study`` import the PETSc layer on first use (start PETSc with options
first with :func:`chaints.solver.options.init` if you need start-up options), and
``open_study``, ``open_case`` import xarray on first use; ``load_fit`` needs no
PETSc, ``run_fit`` imports it like ``run_study``.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from ._version import __version__
from .errors import InputError
from .schema.case import Case, load_case
from .schema.study import load_study

#: names served from the PETSc layer and xarray's readers, imported when first used
_LAZY = {
    "run_case": ".solver.run",
    "CaseResult": ".solver.run",
    "run_study": ".parallel.sweep",
    "SweepResult": ".parallel.sweep",
    "open_study": ".store.readers",
    "open_case": ".store.readers",
    "load_fit": ".calibration.spec",
    "run_fit": ".calibration.fit",
    "FitResult": ".calibration.fit",
}

__all__ = [
    "Case",
    "CaseResult",
    "FitResult",
    "InputError",
    "SweepResult",
    "__version__",
    "load_case",
    "load_fit",
    "load_study",
    "open_case",
    "open_study",
    "run_case",
    "run_fit",
    "run_study",
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
