"""The test tiers lose nothing unseen: where petsc4py is missing, conftest leaves out exactly the
test modules that cannot be imported without it (conftest.PETSC_MODULES), and each of those is
wholly marked ``petsc``, so that the no-PETSc tier (``-m "not petsc and ..."``) would have
deselected every test in it anyway."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import PETSC_MODULES

TESTS = Path(__file__).resolve().parent
MODULES = sorted(p.name for p in TESTS.glob("test_*.py"))

# imports each test module with petsc4py and mpi4py unimportable and not found (as in
# .venv-nopetsc, conftest.py included);
# prints the modules that then fail for want of one of them
IMPORT_WITHOUT_PETSC = r"""
import importlib, json, sys

sys.modules["petsc4py"] = sys.modules["mpi4py"] = None  # import fails, find_spec gives None
need = []
for name in json.loads(sys.argv[1]):
    try:
        importlib.import_module(name.removesuffix(".py"))
    except ModuleNotFoundError as err:
        if (err.name or "").split(".")[0] not in ("petsc4py", "mpi4py"):
            raise
        need.append(name)
print(json.dumps(need))
"""


@pytest.mark.slow
def test_the_modules_left_out_without_petsc_are_those_that_import_it():
    r = subprocess.run(
        [sys.executable, "-c", IMPORT_WITHOUT_PETSC, json.dumps(MODULES)],
        capture_output=True,
        text=True,
        cwd=TESTS,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.splitlines()[-1]) == sorted(PETSC_MODULES)


def module_marks(path: Path) -> set[str]:
    """The marker names of a module's ``pytestmark`` (one mark or a list of them)."""
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "pytestmark" for t in node.targets
        ):
            marks = node.value.elts if isinstance(node.value, ast.List) else [node.value]
            return {ast.unparse(m).removeprefix("pytest.mark.") for m in marks}
    return set()


@pytest.mark.parametrize("name", PETSC_MODULES)
def test_each_module_left_out_without_petsc_is_wholly_marked_petsc(name):
    assert "petsc" in module_marks(TESTS / name), f"{name}: pytestmark has no pytest.mark.petsc"


def test_module_marks_reads_both_spellings():
    assert module_marks(TESTS / "test_sweep.py") >= {"mpi", "petsc"}
    assert module_marks(TESTS / "test_refusals.py") == {"petsc"}
    assert module_marks(TESTS / "test_box.py") == set()
