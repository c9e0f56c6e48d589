"""Shared set-up: PETSc started once per test process (where petsc4py is installed), tool
paths, and the markers held to what they say.

The markers (``pyproject.toml``): ``petsc`` needs petsc4py (and so mpi4py, which the PETSc
layer starts), ``mpi`` needs mpi4py without it (the queue) or launches mpiexec, ``slow`` takes
more than about a second of CPU here, ``slurm`` needs the local Slurm. The tiers (``.ci/run``):

- fast, for a developer (under a minute): ``pytest -m "not slow and not mpi and not slurm"``;
- no PETSc, in ``.venv-nopetsc`` (``bash .ci/setup --no-petsc``: no petsc4py, mpi4py or MPI):
  ``pytest -m "not petsc and not mpi and not slurm"``, which proves the layers below the
  solver stand without them;
- the rest, in ``.venv``: ``pytest -m "petsc or mpi or slurm"``.

Where petsc4py is not installed, the modules of :data:`PETSC_MODULES` (they import the PETSc
layer at module level) are not collected; ``test_tiers.py`` checks that the list is exactly
those modules and that each is wholly marked ``petsc``, so that nothing is lost unseen.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent
HAVE_PETSC = importlib.util.find_spec("petsc4py") is not None

#: test modules that import the PETSc layer (petsc4py, mpi4py) when they are imported
PETSC_MODULES = (
    "test_equilibrium.py",
    "test_fit.py",
    "test_problem.py",
    "test_refusals.py",
)

if HAVE_PETSC:
    from chaints.solver.options import init

    init([])
else:
    collect_ignore = list(PETSC_MODULES)

#: programs a test may start only with the marker that says so
_NEEDS_MARK = {"mpiexec": "mpi", "mpirun": "mpi", "sbatch": "slurm", "srun": "slurm"}


@pytest.fixture(autouse=True)
def _markers_say_what_a_test_starts(request, monkeypatch):
    """A test that starts mpiexec (or sbatch) without the ``mpi`` (``slurm``) marker fails:
    the fast and no-PETSc tiers deselect by marker, and must not launch them."""
    marks = {m.name for m in request.node.iter_markers()}
    real = subprocess.Popen

    class Popen(real):  # type: ignore[misc, valid-type]
        def __init__(self, args, *a, **kw):
            if isinstance(args, (str, bytes)):  # a shell line: its first word
                argv = os.fsdecode(args).split()[:1]
            else:
                argv = [args] if isinstance(args, os.PathLike) else list(args)
            prog = os.path.basename(os.fsdecode(argv[0])) if argv else ""
            need = _NEEDS_MARK.get(prog)
            if need is not None and need not in marks:
                pytest.fail(f"{request.node.nodeid} starts {prog} without the '{need}' marker")
            super().__init__(args, *a, **kw)

    monkeypatch.setattr(subprocess, "Popen", Popen)


@pytest.fixture(scope="session")
def chaints_exe() -> str:
    return str(BIN / "chaints")


@pytest.fixture(scope="session")
def mpiexec_exe() -> str:
    return str(BIN / "mpiexec")
