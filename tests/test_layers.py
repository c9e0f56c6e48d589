"""The package tree is the architecture: layers that import downward, no PETSc below the solver.

The contract itself lives in pyproject.toml (``[tool.importlinter]``) and is
checked by import-linter, which follows every import, indirect ones and those
inside functions included. A fresh interpreter then imports every module that
must work without PETSc and shows that neither petsc4py nor mpi4py was loaded
(the façade's lazy names are imported by name, which no static check sees).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "chaints"
CONFIG = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
LAYERS = next(c for c in CONFIG["contracts"] if c["type"] == "layers")["layers"]
PETSC_FREE = next(c for c in CONFIG["contracts"] if c["type"] == "forbidden")["source_modules"]


def test_the_import_contract_holds():
    exe = Path(sys.executable).parent / "lint-imports"
    r = subprocess.run(
        [str(exe), "--no-cache"], capture_output=True, text=True, cwd=ROOT, timeout=600
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "2 kept, 0 broken" in r.stdout, r.stdout


def test_the_top_level_holds_only_the_facade_the_command_and_the_errors():
    top = {p.stem for p in PACKAGE.glob("*.py")}
    assert top == {"__init__", "__main__", "_version", "cli", "errors"}
    packages = {p.parent.name for p in PACKAGE.glob("*/__init__.py")}
    assert packages == set(LAYERS) - {"cli", "errors"}


def petsc_free_modules() -> list[str]:
    out = ["chaints"]
    for name in PETSC_FREE:
        path = ROOT / Path(*name.split("."))
        if path.is_dir():
            out += [f"{name}.{p.stem}" if p.stem != "__init__" else name for p in path.glob("*.py")]
        else:
            out.append(name)
    return sorted(out)


@pytest.mark.slow
def test_the_layers_without_petsc_load_neither_petsc4py_nor_mpi4py():
    modules = petsc_free_modules()
    assert "chaints.plot.maps" in modules and "chaints.store.dataset" in modules
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}:\n"
        "    importlib.import_module(m)\n"
        "import chaints\n"
        "chaints.open_study, chaints.load_fit  # lazy names that need no PETSc\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('petsc4py', 'mpi4py'))\n"
        "print(bad)\n"
        "sys.exit(1 if bad else 0)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
