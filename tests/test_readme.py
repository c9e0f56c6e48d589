"""README's Python example runs as printed (in a scratch folder with the studies it names)."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.petsc
@pytest.mark.slow
def test_python_api_example_runs(tmp_path):
    readme = (ROOT / "README.md").read_text()
    # the markers that docs/studies.md includes the example by, so the docs show it too
    marked = re.search(r"<!-- python-example -->\n(.*?)<!-- /python-example -->", readme, re.S)
    code = re.fullmatch(r"```python\n(.*?)```\n", marked.group(1), re.S).group(1)
    (tmp_path / "studies").mkdir()
    for study in (ROOT / "studies").glob("*.yaml"):
        shutil.copy(study, tmp_path / "studies")
    r = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stdout + r.stderr
    first, second, *_, last = r.stdout.strip().splitlines()
    status, t_fall, ratio = first.split()
    assert status == "ok" and 0.85 < float(ratio) < 0.95
    assert 0.85 < float(second) < 0.95
    assert last == "4 0 studies/smoke/smoke.nc"
    assert (tmp_path / "t2.h5").exists() and (tmp_path / "studies/smoke/smoke.nc").exists()
