"""Shared set-up: PETSc started once per test process (when the tier needs it), tool paths.

Two tiers (``.ci/run`` runs both): ``CHAINTS_TEST_NO_PETSC=1 pytest -m "not petsc"``
runs every test that needs no PETSc with petsc4py and mpi4py made unimportable,
which proves those layers stand without them; ``pytest tests`` runs everything.
"""

import importlib.abc
import os
import sys
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent
ROOT = Path(__file__).resolve().parents[1]
NO_PETSC = os.environ.get("CHAINTS_TEST_NO_PETSC") == "1"


class _Blocked(importlib.abc.MetaPathFinder):
    """Make petsc4py and mpi4py unimportable, as on a machine without them."""

    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("petsc4py", "mpi4py"):
            raise ModuleNotFoundError(f"{name} is blocked (CHAINTS_TEST_NO_PETSC=1)", name=name)
        return None


if NO_PETSC:
    sys.meta_path.insert(0, _Blocked())
    # whole modules that need the PETSc layer at import: not collected in this tier
    collect_ignore = [
        "test_problem.py",
        "test_equilibrium.py",
        "test_sweep.py",
        "test_fit.py",
        "test_refusals.py",
    ]
else:
    from chaints.solver.options import init

    init([])


@pytest.fixture(scope="session")
def chaints_exe() -> str:
    return str(BIN / "chaints")


@pytest.fixture(scope="session")
def mpiexec_exe() -> str:
    return str(BIN / "mpiexec")
