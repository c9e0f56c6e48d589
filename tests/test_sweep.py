"""The sweep end to end: mpiexec -n 2, -n 1 == -n 2, chaints run equality, resume, kill,
failures, slices + merge. Every case is tiny (NE 20-24, about 0.5 s)."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import time

import numpy as np
import pytest
import xarray as xr
import yaml

from chaints.schema.case import Case
from chaints.schema.quantities import METRICS, PARAMETERS
from chaints.store import casefile

from _sweeputil import (
    CHAINTS,
    TINY_BASE,
    TINY_SWEEP,
    assert_cf_clean,
    assert_same_metrics,
    chaints,
    env,
    write_study,
)

pytestmark = [pytest.mark.mpi, pytest.mark.petsc]


def case_files(out):
    """Case files under ``out``, relative to it (the dataset's ``case_file`` form)."""
    return sorted(p.relative_to(out).as_posix() for p in out.glob("cases/*/case-*.h5"))


def mtimes(out):
    return {p: (out / p).stat().st_mtime_ns for p in case_files(out)}


SERIES = ("tip_y", "support_tension")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny study run once with mpiexec -n 2 (the reference of the other tests)."""
    folder = tmp_path_factory.mktemp("tiny")
    study = write_study(
        folder, "tiny", {"title": "tiny test study", "base": TINY_BASE, "sweep": TINY_SWEEP}
    )
    r = chaints("sweep", study, ranks=2)
    assert r.returncode == 0, r.stdout + r.stderr
    return {
        "study": study,
        "folder": folder,
        "out": folder / "tiny",
        "run": r,
        "ds": xr.open_dataset(folder / "tiny" / "tiny.nc").load(),
    }


@pytest.mark.slow
def test_mpi_sweep_dataset(tiny):
    ds, r = tiny["ds"], tiny["run"]
    assert dict(ds.sizes) == {"opening": 2, "n_elements": 2, "t": 301}  # 0 to t_end at 500 fps
    assert list(ds.opening.values) == TINY_SWEEP["opening"]
    assert list(ds.n_elements.values) == TINY_SWEEP["n_elements"]
    assert ds.n_elements.attrs["units"] == PARAMETERS["n_elements"][0]
    assert ds.opening.attrs["long_name"] == PARAMETERS["opening"][1]
    assert (ds.status.values == "ok").all() and (ds.reason.values == "").all()
    for k, (units, long_name) in METRICS.items():
        assert ds[k].attrs == {"units": units, "long_name": long_name}, k
    for k in ("t_fall", "fall_ratio", "tension_max", "y_tip_min", "v_tip_max"):
        assert np.isfinite(ds[k].values).all(), k
    # the phases each case reached: the whip, a buckle; not the apex (stopped 0.02 s after the fall)
    for k in ("t_whip_start", "t_whip_end", "whip_duration", "t_buckling", "buckling_amplitude"):
        assert np.isfinite(ds[k].values).all(), k
    assert ((ds.t_whip_start < ds.t_fall) & (ds.t_fall < ds.t_whip_end)).all()
    assert np.isnan(ds.t_rebound_apex.values).all() and np.isnan(ds.rebound_height.values).all()
    assert ((ds.fall_ratio > 0.8) & (ds.fall_ratio < 1.0)).all()
    assert (ds.steps > 0).all() and (ds.wall_time > 0).all()
    # trajectories on the study's frame grid, NaN after each case stopped (0.02 s after its fall)
    assert ds.t.attrs["units"] == "s"
    for k in SERIES:
        assert ds[k].dims == ("opening", "n_elements", "t")
    for o in ds.opening.values:
        for n in ds.n_elements.values:
            y = ds.tip_y.sel(opening=o, n_elements=n).values
            ends = np.isfinite(y).sum()
            assert np.isfinite(y[:ends]).all() and np.isnan(y[ends:]).all()
            t_reached = ds.t_reached.sel(opening=o, n_elements=n).item()
            t_fall = ds.t_fall.sel(opening=o, n_elements=n).item()
            assert t_reached == pytest.approx(t_fall + 0.02, abs=1e-9)
            assert ds.t.values[ends - 1] <= t_reached < ds.t.values[ends]
            assert y[0] == pytest.approx(0.0, abs=1e-12)
            assert np.nanmax(ds.support_tension.sel(opening=o, n_elements=n).values) > 0
    a = ds.attrs
    assert a["Conventions"] == "CF-1.10, ACDD-1.3" and a["title"] == "tiny test study"
    assert "chaints sweep" in a["history"] and "2 MPI ranks" in a["history"]
    assert a["study"] == tiny["study"].read_text()
    assert ds.length.item() == 1.512 and ds.fps.item() == 500.0
    assert ds.stop_after_fall.item() == 0.02 and ds.stop_after_fall.dims == ()
    from petsc4py import PETSc

    assert a["petsc_version"] == ".".join(map(str, PETSc.Sys.getVersion()))
    assert a["mpi_library"].startswith("MPICH")
    # both ranks computed (the dynamic queue hands cases to rank 0 as well)
    assert "rank 0" in r.stdout and "rank 1" in r.stdout
    # per-case files named by hash in subfolders named by its first two digits, nothing
    # temporary left; the ledger and the study record beside them
    files = case_files(tiny["out"])
    assert sorted(files) == sorted(ds.case_file.values.ravel()) and len(files) == 4
    for f in files:
        assert re.fullmatch(r"cases/([0-9a-f]{2})/case-\1[0-9a-f]{14}\.h5", f), f
    assert not list(tiny["out"].rglob(".*"))
    assert (tiny["out"] / "study.json").is_file() and list(tiny["out"].glob("records/*.npz"))


def test_frame_times_are_k_over_fps_bitwise(tiny):
    """Case files and dataset hold the same doubles, k / fps (Case.frame_times)."""
    ds = tiny["ds"]
    full = Case(**TINY_BASE).frame_times()
    np.testing.assert_array_equal(full, np.arange(301) / 500)
    assert np.array_equal(ds.t.values, full)
    for f in ds.case_file.values.ravel():
        t = casefile.read_arrays(tiny["out"] / f, ["t"])["t"]
        assert 200 < t.size < full.size and np.array_equal(t, full[: t.size])


@pytest.mark.slow
def test_dataset_passes_the_cf_checker(tiny, tmp_path):
    assert_cf_clean(tiny["out"] / "tiny.nc", tmp_path)


@pytest.mark.slow
def test_one_rank_equals_two_ranks_bitwise(tiny, tmp_path):
    r = chaints("sweep", tiny["study"], "-o", tmp_path / "n1")
    assert r.returncode == 0, r.stderr
    one = xr.open_dataset(tmp_path / "n1" / "tiny.nc")
    assert_same_metrics(one, tiny["ds"], [*METRICS, *SERIES, "steps", "function_evals"])
    assert (one.status.values == tiny["ds"].status.values).all()


@pytest.mark.slow
def test_equals_single_chaints_run(tiny, tmp_path):
    ds = tiny["ds"]
    for opening, ne in [(0.087, 24)]:
        case = tmp_path / "case.yaml"
        case.write_text(yaml.safe_dump({**TINY_BASE, "opening": opening, "n_elements": ne}))
        r = chaints("run", case, "-o", tmp_path / "case.h5", "--json")
        assert r.returncode == 0, r.stderr
        got = json.loads(r.stdout)
        for k in METRICS:
            want = ds[k].sel(opening=opening, n_elements=ne).item()
            assert got[k] == want or (np.isnan(got[k]) and np.isnan(want)), k


@pytest.mark.slow
def test_rerun_skips_everything(tiny):
    before = mtimes(tiny["out"])
    r = chaints("sweep", tiny["study"], ranks=2)
    assert r.returncode == 0
    assert "4 already done, 0 to run" in r.stderr
    assert mtimes(tiny["out"]) == before
    ds = xr.open_dataset(tiny["out"] / "tiny.nc")
    assert_same_metrics(ds, tiny["ds"], [*METRICS, *SERIES])


@pytest.mark.slow
def test_killed_sweep_resumes(tiny, tmp_path):
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        [CHAINTS, "sweep", str(tiny["study"]), "-o", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env(),
        start_new_session=True,
    )
    deadline = time.monotonic() + 600  # a cap only a hang reaches: the wait is for the files
    while len(case_files(out)) < 2 and proc.poll() is None:
        assert time.monotonic() < deadline, "no 2 case files after 600 s: hangs?"
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = {p: ((out / p).stat().st_ino, (out / p).stat().st_mtime_ns) for p in case_files(out)}
    assert 1 <= len(done) < 4, "the sweep was not killed part way"
    # a half-written temporary file, as a kill during a write leaves, and a corrupt case file
    missing = sorted(set(tiny["ds"].case_file.values.ravel()) - set(done))
    first = out / missing[0]
    first.parent.mkdir(parents=True, exist_ok=True)
    stale = first.with_name(f".{first.name}.abc123.tmp")
    stale.write_bytes(b"partial")
    os.utime(stale, (time.time() - 3600, time.time() - 3600))
    (out / missing[-1]).parent.mkdir(parents=True, exist_ok=True)
    (out / missing[-1]).write_bytes(b"\x89HDF\r\n\x1a\n not a complete case file")
    r = chaints("sweep", tiny["study"], "-o", out)
    assert r.returncode == 0, r.stderr
    assert f"{len(done)} already done, {4 - len(done)} to run" in r.stderr
    assert {p: (out / p).stat().st_ino for p in done} == {p: v[0] for p, v in done.items()}
    assert {p: (out / p).stat().st_mtime_ns for p in done} == {p: v[1] for p, v in done.items()}
    assert not list(out.rglob(".*.tmp"))
    ds = xr.open_dataset(out / "tiny.nc")
    assert_same_metrics(ds, tiny["ds"], [*METRICS, *SERIES])
    assert (ds.status.values == "ok").all()


@pytest.mark.slow
def test_restart_recomputes(tiny, tmp_path):
    out = tmp_path / "again"
    chaints("sweep", tiny["study"], "-o", out)
    r = chaints("sweep", tiny["study"], "-o", out, "--restart", "--no-progress")
    assert r.returncode == 0 and "0 already done, 4 to run" in r.stderr
    assert_same_metrics(xr.open_dataset(out / "tiny.nc"), tiny["ds"], list(METRICS))


@pytest.mark.slow
def test_failed_case_is_recorded_and_others_finish(tmp_path):
    study = write_study(
        tmp_path,
        "fails",
        {
            "base": TINY_BASE,
            "combine": "zip",
            "sweep": {"max_steps": [30, 500000, 500000], "opening": [0.045, 0.045, 0.087]},
        },
    )
    r = chaints("sweep", study, ranks=2)
    assert r.returncode == 1, r.stderr  # a failed case: exit 1, dataset written
    ds = xr.open_dataset(tmp_path / "fails" / "fails.nc")
    assert dict(ds.sizes)["case"] == 3 and ds.max_steps.dims == ("case",)
    assert list(ds.status.values) == ["failed", "ok", "ok"]
    assert "max_steps 30 reached" in ds.reason.values[0]
    assert np.isfinite(ds.fall_ratio.values[1:]).all()
    assert np.isfinite(ds.tip_y.values[0]).sum() > 0  # the part it did compute is kept
    t_reached = ds.t_reached.values[0]
    assert 0 < t_reached < 0.1 and np.isnan(ds.tip_y.values[0][ds.t.values > t_reached]).all()
    assert "max_steps 30 reached" in r.stdout  # summary table
    # the failure is a complete record: a rerun does not recompute it
    r2 = chaints("sweep", study)
    assert "3 already done, 0 to run" in r2.stderr and r2.returncode == 1


@pytest.mark.slow
def test_slices_merged_equal_the_whole_study(tiny, tmp_path):
    out = tmp_path / "sliced"
    procs = [
        subprocess.Popen(
            [
                CHAINTS,
                "sweep",
                str(tiny["study"]),
                "-o",
                str(out),
                "--slice",
                f"{k}/2",
                "--no-progress",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env(),
        )
        for k in (1, 2)
    ]
    for p in procs:
        so, se = p.communicate(timeout=300)
        assert p.returncode == 0, se
        assert "chaints merge" in so
    assert not (out / "tiny.nc").exists()  # slices leave the dataset to merge
    assert len(case_files(out)) == 4
    r = chaints("merge", out)
    assert r.returncode == 0, r.stderr
    ds = xr.open_dataset(out / "tiny.nc")
    assert_same_metrics(ds, tiny["ds"], [*METRICS, *SERIES, "steps"])
    assert (ds.status.values == "ok").all()
    assert ds.attrs["study"] == tiny["ds"].attrs["study"]
    assert "chaints merge" in ds.attrs["history"]


ABORT_SCRIPT = """
import sys
from mpi4py import MPI
import chaints.parallel.sweep as sw
from chaints.cli import main
real = sw.run_one
def run_one(study, sc, rank, ledger):
    if rank == {bad_rank}:
        raise RuntimeError("injected driver bug")
    return real(study, sc, rank, ledger)
sw.run_one = run_one
sys.exit(main(["sweep", sys.argv[1], "-o", sys.argv[2], "--no-progress"]))
"""


@pytest.mark.parametrize("bad_rank", [0, 1])
@pytest.mark.slow
def test_exception_on_a_rank_aborts_instead_of_hanging(tiny, tmp_path, bad_rank):
    import sys

    from _sweeputil import MPIEXEC

    script = tmp_path / "abort.py"
    script.write_text(ABORT_SCRIPT.replace("{bad_rank}", str(bad_rank)))
    t0 = time.time()
    r = subprocess.run(
        [
            MPIEXEC,
            "-n",
            "2",
            sys.executable,
            str(script),
            str(tiny["study"]),
            str(tmp_path / "out"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env=env(),
    )
    assert r.returncode != 0
    assert f"fatal error on rank {bad_rank}" in r.stderr and "injected driver bug" in r.stderr
    assert time.time() - t0 < 60
    assert not (tmp_path / "out" / "tiny.nc").exists()


API_SCRIPT = """
import sys
from pathlib import Path
from mpi4py import MPI
import chaints

world = MPI.COMM_WORLD
colour = world.Get_rank() // 2            # ranks 0, 1 share one study; rank 2 runs it alone
comm = world.Split(colour, world.Get_rank())
study = chaints.load_study(sys.argv[1])
res = chaints.run_study(study, comm=comm, output=Path(sys.argv[2]) / f"group{colour}",
                        progress="none", history="api test")
print(f"rank {world.Get_rank()}: {res.cases} cases, {res.failed} failed, {res.dataset}")
"""


@pytest.mark.slow
def test_run_study_from_python_on_any_communicator(tiny, tmp_path):
    """chaints.run_study on sub-communicators of 2 ranks and of 1 rank (3 ranks in all):
    each group writes the same dataset as the CLI sweep."""
    import sys

    from _sweeputil import MPIEXEC

    script = tmp_path / "api.py"
    script.write_text(API_SCRIPT)
    r = subprocess.run(
        [MPIEXEC, "-n", "3", sys.executable, str(script), str(tiny["study"]), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
        env=env(),
    )
    assert r.returncode == 0, r.stdout + r.stderr
    for rank, group in ((0, 0), (1, 0), (2, 1)):  # every rank gets the result
        nc = tmp_path / f"group{group}" / "tiny.nc"
        assert f"rank {rank}: 4 cases, 0 failed, {nc}" in r.stdout
        ds = xr.open_dataset(nc)
        assert_same_metrics(ds, tiny["ds"], [*METRICS, *SERIES, "steps"])
        assert ds.attrs["history"] == "api test"


@pytest.mark.slow
def test_cases_that_would_outlast_the_job_are_deferred(tmp_path):
    """With the job ending in 20 s, a case predicted at about 35 s is not started: no file,
    'deferred' in the table, exit status 3, and `chaints status` counts it as remaining."""
    study = write_study(tmp_path, "late", {"base": TINY_BASE, "sweep": {"n_elements": [20, 1000]}})
    e = {**env(), "CHAINTS_END_TIME": str(time.time() + 20), "CHAINTS_END_MARGIN": "0"}
    r = subprocess.run(
        [CHAINTS, "sweep", str(study), "--no-progress"],
        capture_output=True,
        text=True,
        timeout=120,
        env=e,
    )
    assert r.returncode == 3, r.stdout + r.stderr
    (late,) = [ln for ln in r.stdout.splitlines() if ln.startswith("n_elements=1000")]
    assert "deferred" in late and "not started: needs about" in late
    assert "1 run, 0 skipped, 0 failed, 1 deferred to a rerun" in r.stdout
    out = tmp_path / "late"
    assert len(case_files(out)) == 1
    ds = xr.open_dataset(out / "late.nc")
    assert list(ds.status.values) == ["ok", "missing"]
    st = chaints("status", out, "--json")
    assert st.returncode == 0 and json.loads(st.stdout)["remaining"] == 1
