"""Helpers shared by the sweep tests: run the CLI (optionally under mpiexec) on tiny studies,
check a dataset with IOOS compliance-checker (a test extra: imported, never skipped)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import yaml

BIN = Path(sys.executable).parent
CHAINTS = str(BIN / "chaints")
MPIEXEC = str(BIN / "mpiexec")

# cheap cases: NE 20-24, viscous, stop 0.02 s after the fall (about 0.5 s each)
TINY_BASE = {"n_elements": 20, "t_end": 0.6, "stop_after_fall": 0.02, "fps": 500}
TINY_SWEEP = {"opening": [0.045, 0.087], "n_elements": [20, 24]}


def write_study(folder: Path, name: str, data: dict | str) -> Path:
    path = folder / f"{name}.yaml"
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False))
    return path


def env() -> dict:
    e = dict(os.environ)
    e.pop("PYTEST_CURRENT_TEST", None)
    e["OMP_NUM_THREADS"] = "1"
    return e


# s: the cap on one command, reached only by a hang: the longest (a fit with -tao_type brgn)
# takes about a minute on a quiet machine and several on a loaded one; no test waits a fixed time
CAP = 1800


def chaints(
    *args, ranks: int | None = None, timeout: float = CAP, **kw
) -> subprocess.CompletedProcess:
    """``chaints ARGS`` (under ``mpiexec -n RANKS`` if given), its output captured."""
    cmd = [CHAINTS, *map(str, args)]
    if ranks is not None:
        cmd = [MPIEXEC, "-n", str(ranks), *cmd]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env(), **kw)


def assert_same_metrics(a, b, names) -> None:
    """Bitwise equal (NaN equal to NaN)."""
    for k in names:
        x, y = np.asarray(a[k].values), np.asarray(b[k].values)
        assert x.shape == y.shape, k
        assert np.array_equal(x, y, equal_nan=True), (k, x, y)


def assert_cf_clean(path, tmp_path) -> None:
    """compliance-checker's CF 1.10 checks (strict) all pass on ``path`` with no message at
    any priority: what the command prints as 'All tests passed!'."""
    from compliance_checker.runner import CheckSuite, ComplianceChecker  # slow: when used

    with warnings.catch_warnings():  # loading every checker warns that the SOS ones are deprecated
        warnings.simplefilter("ignore", DeprecationWarning)
        CheckSuite.load_all_available_checkers()
    out = tmp_path / "cf.json"
    passed, errors = ComplianceChecker.run_checker(
        str(path), ["cf:1.10"], 0, "strict", output_filename=str(out), output_format="json"
    )
    r = json.loads(out.read_text())["cf:1.10"]
    assert passed and not errors, r
    assert r["scored_points"] == r["possible_points"] > 0
    assert (r["high_count"], r["medium_count"], r["low_count"]) == (0, 0, 0)
    assert [x for x in r["all_priorities"] if x["msgs"]] == []
