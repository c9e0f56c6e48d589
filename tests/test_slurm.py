"""The batch scripts of slurm/ under a real Slurm (``slurm/local-cluster.sh start``).

Each test submits from its own temporary folder (not the repository) with a
study path relative to it, and compares the dataset with ``mpiexec -n 2 chaints
sweep`` of the same study: ``sweep.sbatch``; the job array and its merge
(``submit_array.sh``); ``sweep_requeue.sbatch`` requeued mid-run by SIGUSR1 and
by ``scontrol requeue``; and ``scancel``, which must end every rank at once.
Job states come from ``scontrol show job`` (the local cluster has no accounting).
Without a reachable controller every test fails (never skips) and says how to
start one. Nothing here depends on how fast the machine is: each wait is for the
event itself (a case file, a job state, a process gone), under a generous cap
that only a hang reaches, and each test cancels its jobs and leaves the node idle,
whatever failed, so that one failure does not fail the tests after it.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
import xarray as xr

from chaints.schema.quantities import METRICS

from _sweeputil import assert_same_metrics, chaints, env, write_study

pytestmark = [pytest.mark.slurm, pytest.mark.mpi, pytest.mark.petsc, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
SLURM = ROOT / "slurm"
NAME = "slurmtiny"
# 16 small cases (NE 40-64, on to 0.3 s after the fall): a few seconds on 2 ranks,
# long enough for a requeue or a cancel to land while cases remain
STUDY = {
    "title": "slurm test study",
    "base": {"t_end": 1.0, "stop_after_fall": 0.3, "fps": 500},
    "sweep": {"opening": [0.045, 0.087, 0.128, 0.17], "n_elements": [40, 48, 56, 64]},
}
N_CASES = 16
# s: the cap on any wait for a job (its start, its cases, its end, a requeue); a job takes
# well under a minute on a quiet machine, so only a hang reaches it, never a loaded machine
CAP = 900
FINAL = {"COMPLETED", "CANCELLED", "FAILED", "TIMEOUT", "NODE_FAIL", "PREEMPTED", "BOOT_FAIL"}
FINAL |= {"DEADLINE", "OUT_OF_MEMORY"}
START_HINT = "run `slurm/local-cluster.sh start` (as root) for a one-node cluster on this machine"


def node_states() -> list[str]:
    """The nodes' states as sinfo gives them ("idle", "mixed", "completing", ...)."""
    try:
        r = subprocess.run(["sinfo", "-h", "-o", "%T"], capture_output=True, text=True, timeout=CAP)
    except FileNotFoundError:
        pytest.fail(f"no sinfo: Slurm is not installed; {START_HINT}")
    except subprocess.TimeoutExpired:
        pytest.fail(f"sinfo got no answer from a Slurm controller in {CAP} s; {START_HINT}")
    if r.returncode != 0:
        pytest.fail(f"sinfo cannot reach a Slurm controller ({r.stderr.strip()}); {START_HINT}")
    return r.stdout.split()


def require_slurm() -> None:
    """Fail (not skip) unless sinfo reaches a controller, and wait (up to CAP) for a node
    that takes jobs: one still completing an earlier job is waited for, not failed on."""
    deadline = time.monotonic() + CAP
    while not {"idle", "mixed"} & set(states := node_states()):
        if time.monotonic() > deadline:
            pytest.fail(f"no idle Slurm node in {CAP} s (sinfo: {states}); {START_HINT}")
        time.sleep(0.25)


def slurm_env() -> dict:
    """The test environment, with nothing that would tell the scripts where chaints is."""
    e = env()
    for k in ("CHAINTS_VENV", "CHAINTS_ROOT", "CHAINTS_SRUN_MPI", "VIRTUAL_ENV"):
        e.pop(k, None)
    return e


def job_info(jobid: str) -> dict[str, str]:
    """``scontrol show job`` of one job (its first record) as KEY: VALUE."""
    r = subprocess.run(
        ["scontrol", "-o", "show", "job", jobid], capture_output=True, text=True, timeout=CAP
    )
    assert r.returncode == 0, f"scontrol show job {jobid}: {r.stderr}"
    return dict(re.findall(r"(\w[\w/:]*)=(\S*)", r.stdout.splitlines()[0]))


def cancel(jobid: str) -> None:
    subprocess.run(["scancel", jobid], capture_output=True, timeout=CAP)


def job_state(jobid: str) -> str:
    """The job's state; "PURGED" once the controller has forgotten it (MinJobAge)."""
    r = subprocess.run(
        ["scontrol", "-o", "show", "job", jobid], capture_output=True, text=True, timeout=CAP
    )
    if r.returncode != 0 and "Invalid job id" in r.stderr:
        return "PURGED"
    assert r.returncode == 0, f"scontrol show job {jobid}: {r.stderr}"
    return re.search(r"JobState=(\S+)", r.stdout)[1]


JOBS: list[str] = []  # the job ids the running test submitted (the fixture below ends them)


@pytest.fixture(autouse=True)
def leave_the_cluster_idle():
    """After each test, pass or fail: cancel what it submitted, wait (up to CAP) until those
    jobs are over and the node no longer completes them (an error of this test otherwise)."""
    JOBS.clear()
    yield
    if not JOBS:  # nothing submitted (no cluster, say): nothing to wait for
        return
    for jobid in JOBS:
        cancel(jobid)  # a no-op for a job that ended
    deadline = time.monotonic() + CAP
    while True:
        left = {j: s for j in JOBS if (s := job_state(j)) not in FINAL | {"PURGED"}}
        states = node_states()
        if not left and {"idle", "mixed", "allocated"} >= set(states):
            break
        if time.monotonic() > deadline:
            pytest.fail(f"{CAP} s after the test: jobs {left}, node {states}")
        time.sleep(0.25)
    JOBS.clear()


def case_files(out: Path) -> dict[str, int]:
    return {str(p.relative_to(out)): p.stat().st_mtime_ns for p in out.glob("**/case-*.h5")}


def wait_for_cases(out: Path, jobid: str, at_least: int) -> int:
    """Wait until the job has written ``at_least`` case files; their count. Fails if the job
    ends first, or (a hang) after CAP seconds."""
    deadline = time.monotonic() + CAP
    while (n := len(case_files(out)) if out.exists() else 0) < at_least:
        if (state := job_state(jobid)) in FINAL | {"PURGED"}:
            pytest.fail(f"job {jobid} ended ({state}) after {n} case files: {job_info(jobid)}")
        if time.monotonic() > deadline:
            pytest.fail(f"job {jobid} wrote {n} case files in {CAP} s: {job_info(jobid)}")
        time.sleep(0.05)
    return n


def job_processes(jobid: str) -> list[int]:
    """PIDs of this job's processes on this node (their environment names the job)."""
    tag = f"SLURM_JOB_ID={jobid}".encode()
    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit() or int(proc.name) == os.getpid():
            continue
        try:
            if tag in (proc / "environ").read_bytes().split(b"\0"):
                pids.append(int(proc.name))
        except OSError:
            pass
    return pids


def is_rank(pid: int) -> bool:
    """A chaints process (an MPI rank), not srun or the batch shell."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return False
    return any(a.endswith(b"/chaints") for a in argv)


def mpich_segments(jobid: str) -> list[str]:
    """/dev/shm segments MPICH would name for this job's steps 0-31 (see slurm/common.sh)."""
    names = []
    for step in range(32):
        h = 2166136261
        for b in f"{jobid}.{step}".encode():
            h = ((h ^ b) * 16777619) & 0xFFFFFFFF
        names += [p.name for p in Path("/dev/shm").glob(f"mpich_*_{h:x}_*")]
    return names


def assert_same_dataset(got: xr.Dataset, want: xr.Dataset) -> None:
    """Equal in every variable and attribute but the wall time, history and creation date."""
    assert_same_metrics(got, want, list(METRICS))  # first, for a readable message
    a, b = got.drop_vars("wall_time"), want.drop_vars("wall_time")
    for d in (a, b):
        d.attrs.pop("history")
        d.attrs.pop("date_created")
    xr.testing.assert_identical(a, b)


def dataset(folder: Path) -> xr.Dataset:
    with xr.open_dataset(folder / NAME / f"{NAME}.nc") as ds:
        return ds.load()


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> xr.Dataset:
    """The study run by mpiexec -n 2, outside Slurm."""
    folder = tmp_path_factory.mktemp("reference")
    study = write_study(folder, NAME, STUDY)
    r = chaints("sweep", study, "--no-progress", ranks=2)
    assert r.returncode == 0, r.stdout + r.stderr
    return dataset(folder)


@pytest.fixture
def folder(tmp_path) -> Path:
    """A submit folder outside the repository holding the study."""
    write_study(tmp_path, NAME, STUDY)
    return tmp_path


def submit(folder: Path, script: str, *args: str) -> tuple[str, subprocess.Popen]:
    """Start ``sbatch --wait ARGS slurm/SCRIPT STUDY`` from ``folder``: (job id, the sbatch)."""
    proc = subprocess.Popen(
        ["sbatch", "--wait", "--parsable", *args, str(SLURM / script), f"{NAME}.yaml"],
        cwd=folder,
        env=slurm_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    jobid = proc.stdout.readline().strip().split(";")[0]
    assert jobid.isdigit(), proc.communicate()
    JOBS.append(jobid)
    return jobid, proc


def sbatch_wait(folder: Path, script: str, *args: str) -> tuple[str, subprocess.CompletedProcess]:
    """``sbatch --wait ARGS slurm/SCRIPT STUDY`` from ``folder``: (job id, sbatch's result)."""
    jobid, proc = submit(folder, script, *args)
    try:
        out, err = proc.communicate(timeout=CAP)
    except subprocess.TimeoutExpired:
        cancel(jobid)
        proc.kill()
        pytest.fail(f"job {jobid} ({script}) still not done after {CAP} s: hangs?")
    return jobid, subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def log(folder: Path, prefix: str, jobid: str) -> str:
    return (folder / f"{prefix}-{jobid}.out").read_text()


def test_sweep_sbatch_equals_mpiexec(request, folder):
    require_slurm()
    reference = request.getfixturevalue("reference")
    jobid, r = sbatch_wait(folder, "sweep.sbatch", "--ntasks=2")
    text = log(folder, "chaints-sweep", jobid)
    assert r.returncode == 0, text + r.stderr
    info = job_info(jobid)
    assert info["JobState"] == "COMPLETED" and info["ExitCode"] == "0:0", info
    # one MPI world of 2 ranks (srun --mpi=pmi2), not 2 one-rank worlds running it all
    assert f"{N_CASES} cases, 0 already done, {N_CASES} to run on 2 ranks" in text, text
    assert text.count("to run on") == 1, text
    assert f", {ROOT / '.venv'})" in text  # the repository's venv, found from the script
    assert_same_dataset(dataset(folder), reference)


def test_job_array_and_merge_equal_mpiexec(request, folder):
    require_slurm()
    reference = request.getfixturevalue("reference")
    r = subprocess.run(
        [str(SLURM / "submit_array.sh"), f"{NAME}.yaml", "2"],
        cwd=folder,
        env={**slurm_env(), "PATH": "/usr/bin:/bin"},  # no venv on PATH: no bare python
        capture_output=True,
        text=True,
        timeout=CAP,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    m = re.search(r"array job (\d+) \(2 slices of .*\), merge job (\d+) -> (.*)$", r.stdout)
    assert m, r.stdout
    array, merge, out = m.group(1), m.group(2), Path(m.group(3).strip())
    JOBS.extend([array, merge])
    assert out == folder / NAME
    deadline = time.monotonic() + CAP
    while (state := (info := job_info(merge))["JobState"]) not in FINAL:
        if time.monotonic() > deadline:
            pytest.fail(f"merge job {merge} not done in {CAP} s: {info}")
        time.sleep(0.25)
    assert state == "COMPLETED" and info["ExitCode"] == "0:0", info
    for k in (1, 2):
        text = (folder / f"chaints-array-{array}_{k}.out").read_text()
        assert f"slice {k}/2 done" in text, text
        assert "to run on 1 rank" in text, text
    assert "dataset:" in (folder / f"chaints-merge-{merge}.out").read_text()
    assert_same_dataset(dataset(folder), reference)


@pytest.mark.parametrize("how", ["usr1", "scontrol"])
def test_requeue_mid_run_resumes(request, folder, how):
    """SIGUSR1 to the batch shell (as the time limit sends it) or ``scontrol requeue``:
    the job comes back under its id, skips the cases done, ends with the same dataset."""
    require_slurm()
    reference = request.getfixturevalue("reference")
    jobid, proc = submit(folder, "sweep_requeue.sbatch", "--ntasks=2")
    try:
        done = wait_for_cases(folder / NAME, jobid, at_least=2)
        if how == "usr1":
            cmd = ["scancel", "--signal=USR1", "--batch", jobid]
        else:
            cmd = ["scontrol", "requeue", jobid]
        subprocess.run(cmd, check=True, timeout=CAP)
        # the job is back (same id, a second run): running again, or already past it
        deadline = time.monotonic() + CAP
        while True:
            info = job_info(jobid)
            if info["Restarts"] == "1" and info["JobState"] in {"RUNNING", "COMPLETING", *FINAL}:
                break
            if info["Restarts"] == "0" and info["JobState"] in FINAL:
                pytest.fail(f"job {jobid} ended without being requeued: {info}")
            if time.monotonic() > deadline:
                pytest.fail(f"job {jobid} not running again {CAP} s after the requeue: {info}")
            time.sleep(0.25)
        _, err = proc.communicate(timeout=CAP)
    except subprocess.TimeoutExpired:
        pytest.fail(f"requeued job {jobid} not done {CAP} s after it ran again: hangs?")
    finally:
        if proc.poll() is None:
            cancel(jobid)
            proc.kill()
    text = log(folder, "chaints-sweep-rq", jobid)
    assert proc.returncode == 0, text + err
    info = job_info(jobid)
    assert (info["JobState"], info["ExitCode"], info["Restarts"]) == ("COMPLETED", "0:0", "1")
    assert f"job {jobid}, run 0: start" in text and f"job {jobid}, run 1: start" in text, text
    if how == "usr1":
        assert f"job {jobid}, run 0: SIGUSR1" in text and "requeueing the job" in text, text
        assert "requeued: the next run resumes" in text, text
    else:
        assert f"job {jobid}, run 0: SIGTERM" in text, text
    # the first run was stopped mid-way: its srun ended killed, not with 0, and the
    # script waited for it (not 138, the status of a `wait` that a USR1 trap cut short)
    first = re.search(rf"job {jobid}, run 0: srun exited with (\d+)", text)
    assert first and first.group(1) not in ("0", "138"), text
    # the second run skipped what the first had done, and computed the rest
    runs = re.findall(rf"{N_CASES} cases, (\d+) already done, (\d+) to run on 2 ranks", text)
    assert len(runs) == 2 and runs[0] == ("0", str(N_CASES)), text
    skipped, ran = map(int, runs[1])
    assert done <= skipped < N_CASES and skipped + ran == N_CASES, (done, text)
    assert re.search(rf"job {jobid}, run 1: srun exited with 0$", text, re.M), text
    # Slurm's SIGTERM stopped the first run cleanly: one line saying what it kept (its
    # MPICH segment went with MPI_Finalize; a stale one would be removed), none is left
    assert re.search(
        rf"chaints: interrupted \(SIGTERM\): \d+ of {N_CASES} cases done and kept in {NAME}; "
        r"\d+ in flight not recorded; rerun the same command to compute the rest",
        text,
    ), text
    assert "Traceback" not in text, text
    assert mpich_segments(jobid) == []
    assert_same_dataset(dataset(folder), reference)


def test_scancel_ends_every_rank_at_once(folder):
    require_slurm()
    r = subprocess.run(
        ["sbatch", "--parsable", "--ntasks=2", str(SLURM / "sweep.sbatch"), f"{NAME}.yaml"],
        cwd=folder,
        env=slurm_env(),
        capture_output=True,
        text=True,
        timeout=CAP,
    )
    assert r.returncode == 0, r.stderr
    jobid = r.stdout.strip().split(";")[0]
    JOBS.append(jobid)
    out = folder / NAME
    try:
        wait_for_cases(out, jobid, at_least=2)
        ranks = [p for p in job_processes(jobid) if is_rank(p)]
        assert len(ranks) == 2, ranks
        t0 = time.monotonic()
        subprocess.run(["scancel", jobid], check=True, timeout=CAP)
        # every process of the job ends (SIGTERM, then SIGKILL KillWait later): waited for
        # itself; how long it takes is printed, not asserted (it depends on the machine's load)
        while (left := job_processes(jobid)) and time.monotonic() - t0 < CAP:
            time.sleep(0.02)
        gone = time.monotonic() - t0
    finally:
        for pid in job_processes(jobid):  # never leave a rank behind, whatever failed
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    assert not left, f"processes of job {jobid} left {CAP} s after scancel: {left}"
    files = case_files(out)
    assert 2 <= len(files) < N_CASES, files
    # the job is over for Slurm too (no step left to start): nothing is written after it
    deadline = time.monotonic() + CAP
    while (state := job_state(jobid)) not in FINAL | {"PURGED"}:
        assert time.monotonic() < deadline, f"job {jobid} still {state} {CAP} s after scancel"
        time.sleep(0.25)
    assert state == "CANCELLED", job_info(jobid) if state != "PURGED" else state
    assert case_files(out) == files
    assert not (out / f"{NAME}.nc").exists()
    print(f"scancel: every process of job {jobid} gone after {gone:.2f} s")
