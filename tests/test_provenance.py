"""Provenance: ``history`` appended to (newest first, nothing lost) in case files, datasets and
fit reports; the solver options each case ran with stored and carried into the dataset; a
rerun with other solver options says so; ``chaints run`` keeps an existing file unless
``--force``."""

from __future__ import annotations

import re
import subprocess
import sys

import h5py
import numpy as np
import pytest
import xarray as xr

from chaints._util.provenance import (
    command_line,
    history_line,
    invoked,
    option_differences,
    options_text,
    parse_options,
    python_call,
)
from chaints.schema.case import Case
from chaints.schema.quantities import METRICS, SOLVER_STATS
from chaints.schema.study import StudyFile
from chaints.store import casefile
from chaints.store.dataset import build, dataset_path, merge
from chaints.store.folder import case_attrs, case_path, write_study_file
from chaints.store.ledger import LedgerWriter

from _sweeputil import TINY_BASE, assert_cf_clean, chaints, env, write_study
from synthetic import SOLVER

TIME = r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ"
VERSIONS = {
    "chaints_version": "0.2.0",
    "petsc_version": "3.26.1",
    "petsc4py_version": "3.26.1",
    "mpi_library": "MPICH Version: 4.3.1",
    "mpi4py_version": "4.1.0",
}


def history(path) -> list[str]:
    with h5py.File(path, "r") as h5:
        value = h5.attrs["history"]
    return (value.decode() if isinstance(value, bytes) else str(value)).split("\n")


def line_of(command: str, extra: str = "") -> str:
    """The regular expression of one history line naming ``command``."""
    return f"{TIME}: {re.escape(command)}" + (f" {re.escape(extra)}" if extra else "")


# ------------------------------------------------------------------ the lines, the options


def test_a_history_line_names_the_outermost_command_and_the_innermost_rank_count():
    assert re.fullmatch(line_of("Python"), history_line())
    call = python_call("run_study", "s.yaml", petsc_args=["-ts_rtol", "1e-8"], restart=True)
    assert call == "run_study('s.yaml', petsc_args=['-ts_rtol', '1e-8'], restart=True) from Python"
    with invoked(call, ranks=3):
        assert re.fullmatch(line_of(call, "(on 3 MPI ranks)"), history_line("unused"))
    cli = command_line(["sweep", "my study.yaml", "-ts_rtol", "1e-8"])
    assert cli == "chaints sweep 'my study.yaml' -ts_rtol 1e-8"
    with invoked(cli), invoked(call, ranks=2):  # the command line names what the API call did
        line = history_line(note="0 of 4 cases run")
        assert re.fullmatch(line_of(cli, "(on 2 MPI ranks; 0 of 4 cases run)"), line)
        with invoked(ranks=1):
            assert history_line().endswith("-ts_rtol 1e-8 (on 1 MPI rank)")
    assert re.fullmatch(
        line_of("merge('out') from Python"), history_line("merge('out') from Python")
    )


def test_options_as_text_read_back_and_compared_by_value():
    text = options_text({"ts_rtol": "1e-8", "-ts_monitor": None, "ts_max_steps": "-1"})
    assert text == "-ts_rtol 1e-8 -ts_monitor -ts_max_steps -1"
    assert parse_options(text) == {"ts_rtol": "1e-8", "ts_monitor": None, "ts_max_steps": "-1"}
    assert parse_options("") == {}
    # what sweeps of chaints 0.2.0 stored: the JSON list of the arguments
    assert parse_options('["-ts_type", "arkimex", "-TS_RTOL", "1e-7"]') == {
        "ts_type": "arkimex",
        "ts_rtol": "1e-7",
    }
    same = option_differences(parse_options("-ts_rtol 1e-8"), parse_options("-ts_rtol 1.0E-08"))
    assert same == {}
    diff = option_differences(parse_options("-ts_rtol 1e-8 -ts_monitor"), {"ts_type": "arkimex"})
    assert diff == {
        "ts_rtol": ("1e-8", "not given"),
        "ts_monitor": ("given", "not given"),
        "ts_type": ("not given", "arkimex"),
    }


# ------------------------------------------------------------------ files without PETSc


def write_case(study, sc, *, petsc_options=None, solver=None, history=None, n_frames=5):
    """A case file of ``sc`` with the command-line options and solver attributes given."""
    t = sc.case.frame_times()[:n_frames]
    attrs = {**VERSIONS, **case_attrs(study, sc)}
    if petsc_options is not None:
        attrs["petsc_options"] = petsc_options
    casefile.write(
        case_path(study, sc),
        params=sc.case.resolved(),
        arrays={"t": t, "tip/position": np.stack([0 * t, -t], axis=1)},
        metrics={k: 0.5 for k in METRICS},
        solver={**SOLVER, "t_reached": float(t[-1]), **(solver or {})},
        status="ok",
        reason="",
        extra_attrs=attrs,
        history=history,
    )


@pytest.fixture
def study(tmp_path):
    s = StudyFile.parse(
        {
            "base": {"n_elements": 10, "t_end": 0.02, "fps": 200.0},
            "sweep": {"opening": [0.045, 0.06, 0.087, 0.1, 0.128]},
        },
        base_dir=tmp_path,
        name="prov",
        text="prov study\n",
    ).expand()
    s.output.mkdir(parents=True)
    write_study_file(s)
    return s


def test_a_rewritten_case_file_keeps_the_old_lines_below_its_own(study):
    sc = study.cases[0]
    write_case(study, sc, history="2026-01-01T00:00:00Z: chaints sweep a.yaml (on 2 MPI ranks)")
    write_case(study, sc, history="2026-01-02T00:00:00Z: chaints sweep a.yaml --restart")
    with invoked("chaints sweep a.yaml -ts_rtol 1e-8 --restart"):
        write_case(study, sc)  # the default line: the command being run
    lines = history(case_path(study, sc))
    assert len(lines) == 3
    assert re.fullmatch(line_of("chaints sweep a.yaml -ts_rtol 1e-8 --restart"), lines[0])
    assert lines[1:] == [
        "2026-01-02T00:00:00Z: chaints sweep a.yaml --restart",
        "2026-01-01T00:00:00Z: chaints sweep a.yaml (on 2 MPI ranks)",
    ]
    # a damaged file's lines are lost with it; the new file is written all the same
    path = case_path(study, sc)
    path.write_bytes(b"\x89HDF\r\n\x1a\n not a case file")
    write_case(study, sc, history="2026-01-03T00:00:00Z: chaints sweep a.yaml")
    assert history(path) == ["2026-01-03T00:00:00Z: chaints sweep a.yaml"]


def test_the_dataset_history_grows_newest_first_through_builds_and_merges(study):
    for sc in study.cases:
        write_case(study, sc)
    first = "2026-01-01T00:00:00Z: chaints sweep prov.yaml (on 2 MPI ranks; 5 of 5 cases run)"
    second = (
        "2026-01-02T00:00:00Z: chaints sweep prov.yaml -ts_rtol 1e-8 (on 1 MPI rank; "
        "0 of 5 cases run, 5 done before)"
    )
    path = build(study, history=first)
    assert history(path) == [first]
    build(study, history=second)
    assert history(path) == [second, first]
    with invoked(command_line(["merge", str(study.output)])):
        merged, _ = merge(study.output, history=history_line())
    assert merged == path == dataset_path(study)
    lines = xr.open_dataset(path).attrs["history"].split("\n")
    assert re.fullmatch(line_of(f"chaints merge {study.output}"), lines[0])
    assert lines[1:] == [second, first]
    # a dataset that cannot be read any more: rebuilt, with the one line it can say
    path.write_bytes(b"not netCDF")
    merge(study.output, history="2026-01-04T00:00:00Z: chaints merge out")
    assert history(path) == ["2026-01-04T00:00:00Z: chaints merge out"]


def test_the_options_each_case_ran_with_are_in_the_dataset(study, tmp_path):
    """Per case, over the sweep's dimension: from the case files and from the ledger, the
    JSON list that older sweeps stored as text, 'unknown' for a record without them."""
    c = study.cases
    tight = {"rtol_effective": 1e-8, "atol_effective": 1e-9, "atol_velocity_effective": 1e-5}
    write_case(study, c[0], petsc_options="-ts_rtol 1e-8 -ts_atol 1e-9", solver=tight)
    write_case(study, c[1], petsc_options='["-ts_type", "arkimex"]')  # 0.2.0: no tolerances
    # two cases from the ledger: one written with the options, one by an older writer
    loose = {"rtol_effective": 1e-6, "atol_effective": 1e-8, "atol_velocity_effective": 1e-8}
    for sc, versions in ((c[2], {**VERSIONS, "petsc_options": ""}), (c[3], VERSIONS)):
        write_case(study, sc, solver=loose)
        writer = LedgerWriter(study.output / "records", versions)
        t = sc.case.frame_times()[:5]
        series = {"time": t, "tip_y": -t, "support_tension": 0 * t}
        writer.add(sc.hash, case_path(study, sc), "ok", "", {}, {**SOLVER, **loose}, series)
        writer.flush()
    # c[4]: no case file (missing)
    ds = xr.open_dataset(build(study, history="h"))
    assert ds.petsc_options.dims == ("opening",)
    assert list(ds.petsc_options.values) == [
        "-ts_rtol 1e-8 -ts_atol 1e-9",
        "-ts_type arkimex",
        "",
        "unknown",
        "",
    ]
    assert ds.petsc_options.attrs["long_name"].startswith("PETSc options of the command line")
    want = {
        "rtol_effective": [1e-8, np.nan, 1e-6, 1e-6, np.nan],
        "atol_effective": [1e-9, np.nan, 1e-8, 1e-8, np.nan],
        "atol_velocity_effective": [1e-5, np.nan, 1e-8, 1e-8, np.nan],
    }
    for name, values in want.items():
        np.testing.assert_array_equal(ds[name].values, values)
        units, long_name = SOLVER_STATS[name]
        assert ds[name].attrs == {"units": units, "long_name": long_name}
    # the case's key stays what the case says; the options are not parameters
    assert ds.rtol.item() == 1e-6 and "petsc_options" not in ds.attrs
    assert list(ds.status.values) == ["ok"] * 4 + ["missing"]
    assert_cf_clean(dataset_path(study), tmp_path)


def test_a_rerun_fit_keeps_the_history_of_the_report_it_replaces(tmp_path):
    from chaints.calibration import report
    from chaints.calibration import spec as fitspec
    from chaints.calibration.runs import Evaluation, Solution
    from chaints.calibration.track import Track

    t = np.linspace(0.0, 0.05, 6)
    fitspec.write_track(tmp_path / "track.csv", Track(t=t, y=-4.9 * t**2, x=None))
    spec = fitspec.FitFile.parse(
        {"track": "track.csv", "fit": {"c_d": {"min": 1e-5, "max": 1e-3}}, "sigma": 1e-3},
        base_dir=tmp_path,
    ).spec()
    run = Evaluation(
        index=0,
        stage="design",
        u=np.array([0.5]),
        values=spec.values([0.5]),
        status="ok",
        reason="",
        cost=0.0,
        residual=np.zeros(len(t)),
        wall=1.0,
    )
    solution = Solution(
        best=run,
        jacobian=np.ones((len(t), 1)),
        covariance=np.eye(1),
        correlation=np.eye(1),
        status="CONVERGED_GATOL",
        converged=True,
        tao_type="pounders",
        iterations=1,
        wall=1.0,
    )
    path = tmp_path / report.REPORT_FILE
    report.write(path, spec, [run], solution, ranks=2)
    (first,) = history(path)
    assert re.fullmatch(
        line_of(f"run_fit(<FitSpec {spec.name!r}>) from Python (on 2 MPI ranks)"), first
    )
    with invoked(command_line(["fit", "f.yaml", "-tao_type", "brgn"])):
        report.write(path, spec, [run], solution, ranks=1)
    lines = history(path)
    assert re.fullmatch(line_of("chaints fit f.yaml -tao_type brgn (on 1 MPI rank)"), lines[0])
    assert lines[1:] == [first]


# ------------------------------------------------------------------ with PETSc


@pytest.fixture
def petsc_database():
    """PETSc's options database holding, besides chaints' start-up options, only
    ``-snes_max_it 50`` (SNES's default: nothing changes but the record); restored after."""
    from petsc4py import PETSc

    from chaints.solver.options import STARTUP

    opts = PETSc.Options()
    before = opts.getAll()
    startup = parse_options(" ".join(STARTUP))
    for name in before:
        if name not in startup:
            opts.delValue(name)
    opts.setValue("snes_max_it", "50")
    yield "-snes_max_it 50"
    for name in set(opts.getAll()) - set(before):
        opts.delValue(name)
    for name, value in before.items():
        opts.setValue(name, value)


@pytest.mark.petsc
def test_run_case_records_the_call_the_options_and_the_tolerances_the_ts_used(
    tmp_path, petsc_database
):
    from chaints.solver.run import run_case

    # the case's petsc: mapping tightens rtol over the case's key
    out = tmp_path / "c.h5"
    tight = run_case(Case(**TINY_BASE, petsc={"ts_rtol": 1e-7}), out)
    assert tight.status == "ok", tight.reason
    assert tight.solver["rtol_effective"] == 1e-7
    assert tight.solver["atol_effective"] == tight.solver["atol_velocity_effective"] == 1e-8
    s = casefile.read_summary(out)
    assert s["params"]["rtol"] == 1e-6 and s["solver"]["rtol_effective"] == 1e-7
    with h5py.File(out, "r") as h5:
        assert h5["parameters/petsc"][()].decode() == '{"ts_rtol": 1e-07}'
    assert s["attrs"]["petsc_options"] == petsc_database
    (line,) = history(out)
    assert re.fullmatch(line_of(f"run_case(<Case>, {str(out)!r}) from Python"), line)
    # the case's own rtol: fewer steps; the file it replaces keeps its line below
    plain = run_case(Case(**TINY_BASE), out)
    assert plain.solver["rtol_effective"] == 1e-6 and plain.solver["steps"] < tight.solver["steps"]
    assert casefile.read_summary(out)["solver"]["rtol_effective"] == 1e-6
    assert len(history(out)) == 2 and history(out)[1] == line
    # a velocity atol of its own makes the tolerance a vector (TSSetVTolerances): read back
    loose = run_case(Case(**TINY_BASE, atol_velocity=1e-5), tmp_path / "v.h5")
    assert (
        loose.solver["atol_effective"] == 1e-8 and loose.solver["atol_velocity_effective"] == 1e-5
    )
    summary = casefile.read_summary(tmp_path / "v.h5")
    assert summary["solver"]["atol_velocity_effective"] == 1e-5


@pytest.mark.petsc
def test_run_refuses_an_existing_output_unless_forced(tmp_path):
    case = tmp_path / "c.yaml"
    case.write_text("\n".join(f"{k}: {v}" for k, v in TINY_BASE.items()) + "\n")
    out = tmp_path / "c.h5"  # also the default output next to the case
    r = chaints("run", case, "--json")
    assert r.returncode == 0 and r.stderr == "", r.stderr
    steps = json_solver(r)["steps"]
    stamp = out.stat().st_mtime_ns
    (first,) = history(out)
    assert re.fullmatch(line_of(f"chaints run {case} --json", "(on 1 MPI rank)"), first)
    refusal = f"chaints: error: {out} exists: give --force to overwrite it, or another -o\n"
    for args in ((), ("-o", out)):
        r = chaints("run", case, *args, "-ts_rtol", "1e-8")
        assert r.returncode == 2 and r.stderr == refusal and r.stdout == ""
        assert out.stat().st_mtime_ns == stamp
    r = chaints("run", case, "-o", out, "--force", "-ts_rtol", "1e-8", "--json")
    assert r.returncode == 0 and r.stderr == f"chaints: warning: {out} overwritten (--force)\n"
    solver = json_solver(r)
    assert solver["rtol_effective"] == 1e-8 and solver["steps"] > steps  # it reached the TS
    s = casefile.read_summary(out)
    assert s["params"]["rtol"] == 1e-6 and s["solver"]["rtol_effective"] == 1e-8
    assert s["attrs"]["petsc_options"] == "-ts_rtol 1e-8"
    lines = history(out)
    assert len(lines) == 2 and lines[1] == first
    assert re.fullmatch(
        line_of(f"chaints run {case} -o {out} --force -ts_rtol 1e-8 --json", "(on 1 MPI rank)"),
        lines[0],
    )


def json_solver(r) -> dict:
    import json

    return json.loads(r.stdout)["solver"]


def case_files(out):
    return sorted(out.glob("cases/*/case-*.h5"))


def options_line(count, said):
    return (
        f"chaints: warning: prov: {count} of 2 cases done before ran with other command-line "
        f"solver options ({said}): skipped, not recomputed; --restart (restart=True) recomputes "
        "them"
    )


@pytest.mark.mpi
@pytest.mark.petsc
def test_history_and_options_through_sweep_rerun_merge_and_restart(tmp_path):
    study = write_study(tmp_path, "prov", {"base": TINY_BASE, "sweep": {"opening": [0.045, 0.087]}})
    out, nc = tmp_path / "prov", tmp_path / "prov" / "prov.nc"
    r = chaints("sweep", study, "--no-progress", ranks=2)
    assert r.returncode == 0, r.stderr
    assert "warning" not in r.stderr
    sweep = f"chaints sweep {study} --no-progress"
    (built,) = history(nc)
    assert re.fullmatch(line_of(sweep, "(on 2 MPI ranks; 2 of 2 cases run)"), built)
    files = case_files(out)
    first = {f: history(f) for f in files}
    for lines in first.values():
        assert len(lines) == 1 and re.fullmatch(line_of(sweep, "(on 2 MPI ranks)"), lines[0])
    ds = xr.open_dataset(nc).load()
    assert list(ds.petsc_options.values) == ["", ""]
    assert (ds.rtol_effective == 1e-6).all() and (ds.atol_effective == 1e-8).all()
    assert (ds.atol_velocity_effective == Case(**TINY_BASE).velocity_atol()).all()
    steps = ds.steps.values
    stamps = {f: f.stat().st_mtime_ns for f in files}

    # a rerun with another rtol: one warning line, nothing recomputed, the dataset says so
    r = chaints("sweep", study, "--no-progress", "-ts_rtol", "1e-8")
    assert r.returncode == 0, r.stderr
    warned = [ln for ln in r.stderr.splitlines() if "warning" in ln]
    assert warned == [options_line(2, "-ts_rtol: 1e-8 now, not given before")]
    assert {f: f.stat().st_mtime_ns for f in case_files(out)} == stamps
    rerun = history(nc)
    assert len(rerun) == 2 and rerun[1] == built
    assert re.fullmatch(
        line_of(f"{sweep} -ts_rtol 1e-8", "(on 1 MPI rank; 0 of 2 cases run, 2 done before)"),
        rerun[0],
    )
    ds = xr.open_dataset(nc).load()
    assert list(ds.petsc_options.values) == ["", ""] and (ds.rtol_effective == 1e-6).all()

    r = chaints("merge", out)
    assert r.returncode == 0, r.stderr
    merged = history(nc)
    assert re.fullmatch(line_of(f"chaints merge {out}"), merged[0]) and merged[1:] == rerun

    # --restart with the new rtol: the same case files (the hashes do not change), each
    # with its new line on top; the dataset's options and tolerances are the new ones
    r = chaints("sweep", study, "--no-progress", "--restart", "-ts_rtol", "1e-8")
    assert r.returncode == 0 and "warning" not in r.stderr, r.stderr
    assert case_files(out) == files
    for f in files:
        lines = history(f)
        assert len(lines) == 2 and lines[1:] == first[f]
        assert re.fullmatch(
            line_of(f"{sweep} --restart -ts_rtol 1e-8", "(on 1 MPI rank)"), lines[0]
        )
        s = casefile.read_summary(f)
        assert s["params"]["rtol"] == 1e-6 and s["solver"]["rtol_effective"] == 1e-8
        assert s["attrs"]["petsc_options"] == "-ts_rtol 1e-8"
    assert history(nc)[1:] == merged
    ds = xr.open_dataset(nc).load()
    assert list(ds.petsc_options.values) == ["-ts_rtol 1e-8"] * 2
    assert (ds.rtol_effective == 1e-8).all() and ds.rtol.item() == 1e-6
    assert (ds.steps.values > steps).all()  # the tighter rtol reached the TS

    # and back without it: the other way round
    r = chaints("sweep", study, "--no-progress")
    assert r.returncode == 0, r.stderr
    warned = [ln for ln in r.stderr.splitlines() if "warning" in ln]
    assert warned == [options_line(2, "-ts_rtol: not given now, 1e-8 before")]


API_SCRIPT = """
import sys
import chaints
study = chaints.load_study(sys.argv[1])
chaints.run_study(study, petsc_args=["-ts_rtol", "1e-7"], output=sys.argv[2], progress="none")
"""


@pytest.mark.mpi
@pytest.mark.petsc
def test_run_study_from_python_names_the_call(tmp_path):
    study = write_study(tmp_path, "prov", {"base": TINY_BASE, "sweep": {"opening": [0.045, 0.087]}})
    out = tmp_path / "api"
    script = tmp_path / "api.py"
    script.write_text(API_SCRIPT)
    r = subprocess.run(
        [sys.executable, str(script), str(study), str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        env=env(),
    )
    assert r.returncode == 0, r.stdout + r.stderr
    call = f"run_study(<Study 'prov'>, petsc_args=['-ts_rtol', '1e-7'], output={str(out)!r})"
    (line,) = history(out / "prov.nc")
    assert re.fullmatch(
        line_of(f"{call} from Python", "(on 1 MPI rank; 2 of 2 cases run)"), line
    ), line
    for f in case_files(out):
        (line,) = history(f)
        assert re.fullmatch(line_of(f"{call} from Python", "(on 1 MPI rank)"), line), line
    ds = xr.open_dataset(out / "prov.nc")
    assert list(ds.petsc_options.values) == ["-ts_rtol 1e-7"] * 2
    assert (ds.rtol_effective == 1e-7).all()
