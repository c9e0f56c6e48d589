"""`chaints run`: bad input is one line and exit 2; PETSc options pass through; --json.
Without the petsc and plot extras, `run`, `sweep`, `fit` and `plot` still check their input
(exit 2) and otherwise say in one line what to install (exit 1)."""

import json
import subprocess
from pathlib import Path

import pytest
import yaml

from chaints.cli import main

STUDIES = Path(__file__).resolve().parents[1] / "studies"
SMALL = "n_elements: 20\nt_end: 0.6\nstop_after_fall: 0.005\nfps: 500\n"

BAD = [
    ("unknown key", "lenght: 1.5\n", "key 'lenght': unknown key"),
    (
        "wrong type",
        "n_elements: 10.5\n",
        "key 'n_elements': value 10.5 is not allowed: must be an integer",
    ),
    (
        "string for a number",
        "mass: heavy\n",
        "key 'mass': value 'heavy' is not allowed: must be a number",
    ),
    ("zero length", "length: 0\n", "key 'length': value 0 is not allowed: must be > 0"),
    ("negative mass", "mass: -0.031\n", "key 'mass': value -0.031 is not allowed: must be > 0"),
    ("n above 1", "n: 1.5\n", "key 'n': value 1.5 is not allowed: must be <= 1"),
    ("n below 0", "n: -0.1\n", "key 'n': value -0.1 is not allowed: must be >= 0"),
    (
        "opening not below L",
        "opening: 1.6\n",
        "key 'opening': value 1.6 is not allowed: must be in (0, length)",
    ),
    ("opening zero", "opening: 0.0\n", "key 'opening': value 0.0 is not allowed: must be > 0"),
    ("gap too large", "gap: 0.02\n", "key 'gap': value 0.02 is not allowed: must be in [0, l0)"),
    ("negative gap", "gap: -1e-3\n", "key 'gap': value -0.001 is not allowed: must be >= 0"),
    (
        "unknown law",
        "axial_law: cubic\n",
        "key 'axial_law': value 'cubic' is not allowed: must be one of 'linear' or 'stiffening'",
    ),
    ("yaml syntax", "n: [0.5\n", "YAML syntax error at line"),
    ("not a mapping", "- 1\n- 2\n", "expected a mapping"),
]


def run(exe, *args, **kw):
    return subprocess.run([exe, *map(str, args)], capture_output=True, text=True, timeout=300, **kw)


@pytest.mark.parametrize("name,text,message", BAD, ids=[b[0] for b in BAD])
def test_bad_case_file(tmp_path, capsys, name, text, message):
    # in process: the message and the status main() returns; the real process is below
    case = tmp_path / "bad.yaml"
    case.write_text(text)
    assert main(["run", str(case)]) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err and out == ""
    assert message in lines[0] and str(case) in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml"]  # nothing written


def test_bad_case_file_exits_2_with_one_line(tmp_path, chaints_exe):
    """The command itself: exit status 2 and one line on stderr (the table above in process)."""
    case = tmp_path / "bad.yaml"
    case.write_text(BAD[0][1])
    r = run(chaints_exe, "run", case)
    assert r.returncode == 2 and r.stdout == "", r.stderr
    (line,) = r.stderr.splitlines()
    assert line.startswith("chaints: error: ") and str(case) in line and BAD[0][2] in line, line


def test_missing_file(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.yaml")]) == 2
    err = capsys.readouterr().err
    assert err.strip() == f"chaints: error: {tmp_path / 'nope.yaml'}: no such file"


def test_floats_without_a_dot_are_floats(tmp_path):
    from chaints.schema.case import load_case

    case = tmp_path / "c.yaml"
    case.write_text("eps: 1e-3\nk_c: 5e5\n")
    c = load_case(case)
    assert c.eps == 1e-3 and c.k_c == 5e5


@pytest.mark.petsc
@pytest.mark.slow
def test_json_metrics_and_petsc_options(tmp_path, chaints_exe):
    case = tmp_path / "small.yaml"
    case.write_text(SMALL)
    r = run(chaints_exe, "run", case, "--json", "-o", tmp_path / "s.h5")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["status"] == "ok" and 0.8 < out["fall_ratio"] < 0.95
    assert out["solver"]["ts_type"] == "bdf"
    assert (tmp_path / "s.h5").exists()
    # a PETSc option from the command line reaches the TS: here it stops it early
    r = run(chaints_exe, "run", case, "-ts_max_steps", 20, "--json", "-o", tmp_path / "f.h5")
    assert r.returncode == 1
    out = json.loads(r.stdout)
    assert out["status"] == "failed" and out["reason"].startswith("max_steps 20 reached")
    assert "case failed" in r.stderr


@pytest.mark.petsc
@pytest.mark.slow
def test_summary_output(tmp_path, chaints_exe):
    case = tmp_path / "small.yaml"
    case.write_text(SMALL)
    r = run(chaints_exe, "run", case)
    assert r.returncode == 0, r.stderr
    assert "t_fall" in r.stdout and "solver: bdf" in r.stdout
    assert (tmp_path / "small.h5").exists()


# ------------------------------------------------ without the petsc and plot extras

#: runs ``chaints ARGS...`` as on a machine without petsc4py, mpi4py and matplotlib
NO_EXTRAS = """
import importlib.abc, sys

class Missing(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("petsc4py", "mpi4py", "matplotlib"):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None

sys.meta_path.insert(0, Missing())
from chaints.cli import main
code = main(sys.argv[1:])
loaded = sorted(m for m in sys.modules if m.split(".")[0] in ("petsc4py", "mpi4py", "matplotlib"))
assert not loaded, loaded
sys.exit(code)
"""


def without_extras(*args, cwd):
    import sys

    return subprocess.run(
        [sys.executable, "-c", NO_EXTRAS, *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )


def install_line(command, module, extra):
    return (
        f"chaints: error: chaints {command} needs {module} (the {extra} extra), which is not "
        f"installed: pip install 'chaints[{extra}]' (README, \"Set-up\")\n"
    )


def test_sweep_without_petsc_checks_the_study_first(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("base: {n_elements: 20}\nsweep: {opening: [0.045]}\nbogus: 1\n")
    r = without_extras("sweep", bad, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert r.stderr == (
        f"chaints: error: {bad}: key 'bogus': unknown key (value 1); allowed keys: title, base, "
        "output, sweep, sample, combine, metadata, max_cases\n"
    )
    good = tmp_path / "good.yaml"
    good.write_text("base: {n_elements: 20}\nsweep: {opening: [0.045, 0.087]}\n")
    r = without_extras("sweep", good, "--slice", "3/2", cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr == (
        "chaints: error: --slice: value '3/2' is not allowed: must be K/M with 1 <= K <= M\n"
    )
    r = without_extras("sweep", good, "--slice", "1/2", "-ts_type", "arkimex", cwd=tmp_path)
    assert r.returncode == 1 and r.stdout == ""
    assert r.stderr == install_line("sweep", "petsc4py", "petsc")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml", "good.yaml"]  # no output


def test_fit_and_run_without_petsc_check_their_input_first(tmp_path):
    fit = yaml.safe_load((STUDIES / "fit_synthetic.yaml").read_text())
    fit["track"] = str(STUDIES / fit["track"])
    fit["fit"]["c_c"] = {"min": 3e-3, "max": 1e-4}
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(fit, sort_keys=False))
    r = without_extras("fit", bad, cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr == (
        f"chaints: error: {bad}: key 'fit.c_c': value {{'min': 0.003, 'max': 0.0001}} is not "
        "allowed: needs min < max\n"
    )
    r = without_extras(
        "fit", STUDIES / "fit_synthetic.yaml", "-o", tmp_path / "out", "--json", cwd=tmp_path
    )
    assert r.returncode == 1 and r.stdout == ""
    assert r.stderr == install_line("fit", "petsc4py", "petsc")
    case = tmp_path / "c.yaml"
    case.write_text("lenght: 1.5\n")
    r = without_extras("run", case, cwd=tmp_path)
    assert r.returncode == 2 and "key 'lenght': unknown key" in r.stderr
    case.write_text(SMALL)
    r = without_extras("run", case, cwd=tmp_path)
    assert r.returncode == 1 and r.stderr == install_line("run", "petsc4py", "petsc")
    assert not (tmp_path / "out").exists() and not (tmp_path / "c.h5").exists()


def test_plot_without_matplotlib_names_the_plot_extra(tmp_path):
    from synthetic import case_file

    case_file(tmp_path / "case.h5")
    r = without_extras("plot", "energy", tmp_path / "case.h5", cwd=tmp_path)
    assert r.returncode == 1 and r.stdout == ""
    assert r.stderr == install_line("plot", "matplotlib", "plot")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["case.h5"]
