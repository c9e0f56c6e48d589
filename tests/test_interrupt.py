"""A signal stops a sweep or a run cleanly: exit 128 + signal, one line, the cases in flight
left for a rerun (no case file, no ledger record), nothing done lost; max_wall keeps its reason.

The sweeps are real ``mpiexec -n 2 chaints sweep`` runs of 8 cases (NE 30, n 0.5, about 1-2 s
each), signalled through mpiexec (MPICH's forwards SIGINT and SIGTERM to the ranks) once the
first case file is there. "At once" is shown by what was done, not by a stopwatch: no case is
finished after the signal but those being written as it came. Each wait is for the event
itself, under a cap (CAP) that only a hang reaches."""

from __future__ import annotations

import re
import signal
import subprocess
import time

import numpy as np
import pytest
import xarray as xr

from chaints.schema.case import Case
from chaints.schema.quantities import METRICS
from chaints.store import casefile

from _sweeputil import CHAINTS, MPIEXEC, assert_same_metrics, chaints, env, write_study

pytestmark = [pytest.mark.petsc, pytest.mark.slow]

STUDY = {
    "base": {"n": 0.5, "n_elements": 30},
    "sweep": {"opening": [0.03, 0.045, 0.06, 0.087, 0.1, 0.128, 0.15, 0.2]},
}
CASES = 8
RANKS = 2
CAP = 600.0  # s, on any wait here: a sweep of 8 cases takes about 10 s on a quiet machine


def case_files(out):
    return sorted(out.glob("cases/*/case-*.h5"))


def wait_for(predicate, proc, timeout=CAP):
    """Poll (50 ms) until ``predicate()``; fail if ``proc`` ends first or (a hang) after
    ``timeout`` seconds."""
    t0 = time.monotonic()
    while not predicate():
        assert proc.poll() is None, "the process ended before it was signalled"
        assert time.monotonic() - t0 < timeout, f"nothing after {timeout} s: hangs?"
        time.sleep(0.05)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The study run in one go on 2 ranks."""
    folder = tmp_path_factory.mktemp("oneshot")
    study = write_study(folder, "s8", STUDY)
    r = chaints("sweep", study, "--progress", "none", ranks=RANKS, timeout=CAP)
    assert r.returncode == 0, r.stdout + r.stderr
    return xr.open_dataset(folder / "s8" / "s8.nc").load()


@pytest.mark.mpi
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signalled_sweep_keeps_what_is_done_and_a_rerun_computes_the_rest(tmp_path, reference, sig):
    study = write_study(tmp_path, "s8", STUDY)
    out = tmp_path / "s8"
    err_path = tmp_path / "stderr.txt"
    with open(err_path, "w") as err:
        proc = subprocess.Popen(
            [MPIEXEC, "-n", str(RANKS), CHAINTS, "sweep", str(study), "--progress", "log"],
            stdout=subprocess.DEVNULL,
            stderr=err,
            env=env(),
        )
        try:
            wait_for(lambda: case_files(out), proc)
            before = len(case_files(out))
            proc.send_signal(sig)  # to mpiexec, which forwards it to the ranks
            rc = proc.wait(timeout=CAP)
        finally:
            if proc.poll() is None:
                proc.kill()
    stderr = err_path.read_text()
    assert rc == 128 + sig, stderr
    ours = [ln for ln in stderr.splitlines() if ln.startswith("chaints: ")]
    assert len(ours) == 1, stderr
    m = re.fullmatch(
        rf"chaints: interrupted \({sig.name}\): (\d+) of {CASES} cases done and kept in "
        rf"{re.escape(str(out))}; (\d+) in flight not recorded; rerun the same command to "
        r"compute the rest",
        ours[0],
    )
    assert m, ours[0]
    done, in_flight = int(m[1]), int(m[2])
    # none may be in flight: the signal can come while every rank is between two cases
    # (a loaded machine's CI showed "0 in flight"), so only the bounds are the behaviour
    assert 1 <= done < CASES and 0 <= in_flight <= RANKS and done + in_flight <= CASES, ours[0]
    # stopped at once: past the cases done as it came, at most one more a rank (the file it
    # was writing then), however long the ranks took to exit
    assert before <= done <= before + RANKS, (before, ours[0])
    assert "Traceback" not in stderr and "error code" not in stderr, stderr
    # the cases done are complete and ok; the ones in flight left no file, final or temporary
    files = case_files(out)
    assert len(files) == done
    assert {casefile.read_summary(p)["status"] for p in files} == {"ok"}
    assert not list(out.rglob("*.tmp"))
    assert not (out / "s8.nc").exists()  # no dataset from an interrupted sweep
    # the rerun computes exactly the rest: the ledger of what was done was flushed
    r = chaints("sweep", study, "--progress", "none", ranks=RANKS, timeout=CAP)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"{CASES} cases, {done} already done, {CASES - done} to run" in r.stderr, r.stderr
    assert f"{CASES - done} run, {done} skipped, 0 failed" in r.stdout, r.stdout
    ds = xr.open_dataset(out / "s8.nc").load()
    assert (ds.status.values == "ok").all()
    assert_same_metrics(ds, reference, [*METRICS, "tip_y", "support_tension"])


@pytest.mark.mpi
def test_sigusr1_stops_a_sweep_with_138(tmp_path):
    study = write_study(tmp_path, "s8", STUDY)
    out = tmp_path / "s8"
    proc = subprocess.Popen(
        [MPIEXEC, "-n", str(RANKS), CHAINTS, "sweep", str(study), "--progress", "none"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=env(),
    )
    try:
        wait_for(lambda: case_files(out), proc)
        proc.send_signal(signal.SIGUSR1)
        _, stderr = proc.communicate(timeout=CAP)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 138, stderr
    assert "chaints: interrupted (SIGUSR1): " in stderr, stderr


def test_sigint_stops_chaints_run_with_130_and_no_output(tmp_path):
    case = tmp_path / "c.yaml"
    case.write_text("n: 0.5\nn_elements: 30\n")
    log = tmp_path / "stdout.txt"
    with open(log, "w") as stdout:
        # -ts_monitor prints a line per step: the TS runs once the first one is there
        proc = subprocess.Popen(
            [CHAINTS, "run", str(case), "-ts_monitor"],
            stdout=stdout,
            stderr=subprocess.PIPE,
            text=True,
            env=env(),
        )
        try:
            wait_for(lambda: " TS dt " in log.read_text(), proc)
            proc.send_signal(signal.SIGINT)
            _, stderr = proc.communicate(timeout=CAP)
        finally:
            if proc.poll() is None:
                proc.kill()
    assert proc.returncode == 130, stderr
    m = re.fullmatch(
        rf"chaints: interrupted \(SIGINT at t = (\S+) s\): {re.escape(str(case))} not run, "
        rf"{re.escape(str(case.with_suffix('.h5')))} not written\n",
        stderr,
    )
    assert m, stderr
    # stopped mid-run (by the signal, not at the end of the case)
    assert 0 <= float(m[1]) < Case(n=0.5, n_elements=30).t_end, m[1]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.yaml", "stdout.txt"]


def test_max_wall_keeps_its_reason_and_the_frames_in_a_sweep(tmp_path):
    """A case stopped by max_wall is a recorded failure with its reason and frames."""
    study = write_study(
        tmp_path,
        "mw",
        {"base": {"n": 0.0, "n_elements": 30, "max_wall": 0.5}, "sweep": {"opening": [0.045]}},
    )
    r = chaints("sweep", study, "--progress", "none", timeout=CAP)
    assert r.returncode == 1, r.stdout + r.stderr
    ds = xr.open_dataset(tmp_path / "mw" / "mw.nc").load()
    reason = str(ds.reason.values.ravel()[0])
    assert str(ds.status.values.ravel()[0]) == "failed"
    assert re.fullmatch(r"max_wall 0\.5 s exceeded at t = \S+ s", reason), reason
    (path,) = case_files(tmp_path / "mw")
    assert casefile.read_summary(path)["reason"] == reason
    t = casefile.read_arrays(path, ["t"])["t"]
    t_stop = float(reason.split("t = ")[1].split()[0])
    # every frame up to where the wall clock stopped it (however far the load let it get),
    # none past it; t_stop is the reason's, to 6 digits
    frames = Case(n=0.0, n_elements=30).frame_times()
    assert 1 <= t.size < frames.size and np.array_equal(t, frames[: t.size]), (t_stop, t)
    assert t[-1] <= t_stop * (1 + 1e-5) and frames[t.size] > t_stop * (1 - 1e-5), (t_stop, t)
