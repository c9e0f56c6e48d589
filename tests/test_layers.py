"""The package's layers import downward only, and everything above the model runs without PETSc."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "chaints"

#: each module's layer, from the bottom; a module may import its own layer or lower ones
LAYERS = {
    "data": [
        "errors",
        "quantities",
        "atomicfile",
        "yamlfile",
        "provenance",
        "trajectory",
        "options",
        "interrupt",
        "paths",
    ],
    "schema": ["case", "box", "study"],
    "numerics": [
        "model",
        "state",
        "wave",
        "buckling",
        "metrics",
        "recorder",
        "events",
        "track",
        "uncertainty",
    ],
    "files": [
        "casefile",
        "ledger",
        "store",
        "dataset",
        "readers",
        "progress",
        "status",
        "fitspec",
        "fitreport",
    ],
    "petsc": ["reasons", "equilibrium", "problem", "run", "solvercheck"],
    "parallel": ["batchjob", "queue", "sweep", "fit"],
    "command": ["cli"],
}
LEVEL = {mod: i for i, mods in enumerate(LAYERS.values()) for mod in mods}
BELOW_PETSC = [m for m, level in LEVEL.items() if level < LEVEL["reasons"]]


def chaints_imports(module: str) -> set[str]:
    """The chaints modules ``module`` imports anywhere in its source (functions included)."""
    tree = ast.parse((PACKAGE / f"{module}.py").read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            if node.module:
                out.add(node.module.split(".")[0])
            else:
                out.update(a.name for a in node.names if a.name in LEVEL)
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("chaints."):
            out.add(node.module.split(".")[1])
    return out & set(LEVEL)


def test_every_module_has_a_layer():
    modules = {p.stem for p in PACKAGE.glob("*.py")} - {"__init__"}
    assert modules == set(LEVEL), "give new modules a layer in LAYERS"


@pytest.mark.parametrize("module", sorted(LEVEL))
def test_imports_go_downward(module):
    up = {m for m in chaints_imports(module) if LEVEL[m] > LEVEL[module]}
    assert not up, f"{module} ({LEVEL[module]}) imports higher layers: {up}"


def test_no_import_cycles():
    graph = {m: chaints_imports(m) for m in LEVEL}
    state: dict[str, int] = {}

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for n in graph[m]:
            assert state.get(n) != 1, "import cycle: " + " -> ".join([*path, m, n])
            if n not in state:
                visit(n, [*path, m])
        state[m] = 2

    for m in graph:
        if m not in state:
            visit(m, [])


def test_files_study_dataset_and_figures_need_no_petsc():
    """In a fresh interpreter: the layers above the model and postprocess load no petsc4py."""
    modules = [f"chaints.{m}" for m in BELOW_PETSC] + [
        "chaints",
        "postprocess",
        "postprocess.dispatch",
        "postprocess.io",
        "postprocess.kinematics",
        "postprocess.maps",
        "postprocess.energy",
        "postprocess.sequence",
        "postprocess.support",
        "postprocess.freefall",
        "postprocess.animate",
        "postprocess.phases",
        "postprocess.wave",
        "postprocess.fit",
    ]
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}:\n"
        "    importlib.import_module(m)\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('petsc4py', 'mpi4py'))\n"
        "print(len(sys.modules), bad)\n"
        "sys.exit(1 if bad else 0)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
