"""Shared fixtures: PETSc started once per test process, paths of the tools."""

import sys
from pathlib import Path

import pytest

from chaints.options import init

init([])

BIN = Path(sys.executable).parent
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def chaints_exe() -> str:
    return str(BIN / "chaints")


@pytest.fixture(scope="session")
def mpiexec_exe() -> str:
    return str(BIN / "mpiexec")
