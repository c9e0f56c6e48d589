"""What the commands do before any work, and when the disk refuses results: the checks of
solver.check, _util.paths and store.folder wired into run, sweep and fit, on 1 and
2 ranks (one line, the exit status, no rank left waiting)."""

from __future__ import annotations

import json
import logging
import re
import subprocess
import time
from pathlib import Path

import pytest
import yaml
from test_disk import tmpfs

from chaints._util.atomicfile import WriteError
from chaints.errors import OutputError
from chaints.parallel import sweep
from chaints.schema.study import load_study

from _sweeputil import CHAINTS, MPIEXEC, TINY_BASE, chaints, env, write_study

pytestmark = pytest.mark.petsc
RANKS = [None, pytest.param(2, marks=pytest.mark.mpi)]  # 2: under mpiexec
ROOT = Path(__file__).resolve().parents[1]


def one_line(r) -> str:
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("chaints: ")]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


@pytest.fixture
def tiny(tmp_path):
    return write_study(tmp_path, "tiny", {"base": TINY_BASE, "sweep": {"opening": [0.045, 0.087]}})


@pytest.mark.parametrize("ranks", RANKS)
@pytest.mark.slow
def test_unknown_petsc_option_on_the_command_line_stops_a_sweep_before_any_case(tiny, ranks):
    r = chaints("sweep", tiny, "-ts_typo", "3", ranks=ranks, timeout=120)
    assert r.returncode == 2
    assert one_line(r) == (
        "chaints: error: unknown PETSc option -ts_typo (given on the command line); "
        "PETSc did not use it"
    )
    assert not (tiny.parent / "tiny" / "cases").exists()


@pytest.mark.mpi
@pytest.mark.slow
def test_bad_adapt_type_in_the_base_petsc_mapping_names_it(tmp_path):
    study = write_study(
        tmp_path,
        "s",
        {
            "base": {**TINY_BASE, "petsc": {"ts_adapt_type": "bogus"}},
            "sweep": {"ts_type": ["bdf", "arkimex"]},
        },
    )
    r = chaints("sweep", study, ranks=2, timeout=120)
    assert r.returncode == 2
    line = one_line(r)
    assert line.startswith("chaints: error: PETSc option -ts_adapt_type (given in the case's")
    assert "value 'bogus' is not allowed" in line


@pytest.mark.slow
def test_run_refuses_a_bad_ts_type_and_an_impossible_output(tmp_path):
    case = tmp_path / "c.yaml"
    case.write_text(yaml.safe_dump({**TINY_BASE, "ts_type": "nonsense"}))
    r = chaints("run", case)
    assert r.returncode == 2 and "key 'ts_type': value 'nonsense' is not allowed" in one_line(r)
    assert not (tmp_path / "c.h5").exists()
    case.write_text(yaml.safe_dump(TINY_BASE))
    r = chaints("run", case, "-o", tmp_path / ("x" * 300 + ".h5"))
    assert r.returncode == 2 and "more than the file system allows (255)" in one_line(r)


@pytest.mark.parametrize("ranks", RANKS)
@pytest.mark.slow
def test_a_read_only_output_folder_is_refused_before_any_case(tmp_path, ranks):
    ro = tmp_path / "ro"
    with tmpfs(ro, "1m", read_only=True):
        study = write_study(
            tmp_path,
            "s",
            {"base": TINY_BASE, "sweep": {"opening": [0.045]}, "output": str(ro / "out")},
        )
        r = chaints("sweep", study, ranks=ranks, timeout=120)
    assert r.returncode == 2
    assert one_line(r) == (
        f"chaints: error: output folder {ro / 'out'}: cannot write there (in {ro}): "
        "Read-only file system"
    )


@pytest.mark.mpi
@pytest.mark.slow
def test_too_little_room_is_refused_before_any_case(tmp_path):
    small = tmp_path / "small"
    with tmpfs(small, "64k"):
        study = write_study(
            tmp_path, "s", {"base": TINY_BASE, "sweep": {"opening": [0.045, 0.087]}}
        )
        r = chaints("sweep", study, "-o", small / "out", ranks=2, timeout=120)
        assert r.returncode == 2
        line = one_line(r)
        assert line.startswith(f"chaints: error: output folder {small / 'out'}: ") and (
            "free, the study needs about" in line
        ), line
        assert not (small / "out" / "cases").exists()


def test_a_write_refused_mid_sweep_is_one_line_and_keeps_what_was_written(tmp_path, monkeypatch):
    """The disk fills after the first case: the sweep ends with OutputError (exit 1 from the
    command), the first case kept, no case stored failed, and a rerun computes the rest."""
    study = load_study(
        write_study(tmp_path, "s", {"base": TINY_BASE, "sweep": {"opening": [0.045, 0.087]}})
    )
    real = sweep.run_case
    calls = []

    def full_after_one(case, path, **kw):
        calls.append(path)
        if len(calls) > 1:
            raise WriteError(Path(path), "No space left on device")
        return real(case, path, **kw)

    monkeypatch.setattr(sweep, "run_case", full_after_one)
    with pytest.raises(OutputError) as err:
        sweep.run_study(study, progress="none")
    text = str(err.value)
    assert text.startswith("cannot write ") and "No space left on device" in text
    assert "No space left on device; 1 of 2 cases kept in " in text, text
    monkeypatch.setattr(sweep, "run_case", real)
    again = sweep.run_study(load_study(study.source), progress="none")
    assert (again.cases, again.ran, again.failed) == (2, 1, 0)


@pytest.mark.mpi
@pytest.mark.slow
def test_fit_checks_its_output_and_options_first(tmp_path):
    data = yaml.safe_load((ROOT / "studies" / "fit_synthetic.yaml").read_text())
    data["track"] = str(ROOT / "studies" / data["track"])
    path = tmp_path / "f.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    r = chaints("fit", path, "-o", tmp_path / "out", "-ts_typo", "1", "--json", ranks=2)
    assert r.returncode == 2 and "unknown PETSc option -ts_typo" in one_line(r)
    assert r.stdout == "" and not (tmp_path / "out" / "fit.nc").exists()
    # TAO's options are read by TAO, not flagged
    r = chaints("fit", path, "-o", tmp_path / "out", "-tao_max_funcs", "5", "--json")
    assert r.returncode in (0, 1), r.stderr
    assert json.loads(r.stdout)["evaluations"] >= 5


@pytest.mark.mpi
@pytest.mark.slow
def test_a_disk_that_fills_during_a_sweep_stops_it_with_one_line(tmp_path):
    """A real ENOSPC: the folder passes the up-front check, then the disk is filled once the
    first case file is there; every rank stops, exit 1, one line, nothing half-written, and
    after space is freed a rerun computes exactly the rest."""
    disk = tmp_path / "disk"
    study = write_study(
        tmp_path,
        "s8",
        {
            "base": {**TINY_BASE, "n_elements": 30},
            "sweep": {"opening": [0.03 + 0.014 * k for k in range(8)]},
        },
    )
    with tmpfs(disk, "6m"):
        out = disk / "out"
        cmd = [MPIEXEC, "-n", "2", CHAINTS, "sweep", str(study), "-o", str(out), "--no-progress"]
        proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, env=env())
        deadline = time.monotonic() + 600  # a cap only a hang reaches: the wait is for the file
        while not list(out.glob("cases/*/*.h5")):
            assert proc.poll() is None and time.monotonic() < deadline, proc.poll()
            time.sleep(0.05)
        with open(disk / "zeros", "wb") as fh:  # fill it
            try:
                while True:
                    fh.write(b"\0" * 65536)
            except OSError:
                pass
        _, err = proc.communicate(timeout=600)
        assert proc.returncode == 1, err
        lines = [ln for ln in err.splitlines() if ln.startswith("chaints: ")]
        assert len(lines) == 1 and "Traceback" not in err, err
        assert lines[0].startswith(f"chaints: error: cannot write {out}/")
        assert "No space left on device; " in lines[0] and "of 8 cases kept in" in lines[0]
        assert not list(disk.rglob("*.tmp"))
        kept = len(list(out.glob("cases/*/*.h5")))
        (disk / "zeros").unlink()
        r = chaints("sweep", study, "-o", out, ranks=2)  # the rest of the sweep: the default cap
        assert r.returncode == 0, r.stderr
        assert f"8 cases, {kept} already done, {8 - kept} to run" in r.stderr


@pytest.mark.parametrize("ranks", RANKS)
@pytest.mark.slow
def test_a_sweep_output_folder_the_file_system_cannot_name_is_refused(tiny, tmp_path, ranks):
    r = chaints("sweep", tiny, "-o", tmp_path / ("y" * 300), ranks=ranks, timeout=120)
    assert r.returncode == 2
    assert "more than the file system allows (255): use a shorter name" in one_line(r)
    (tmp_path / "afile").write_text("")
    r = chaints("sweep", tiny, "-o", tmp_path / "afile" / "out", ranks=ranks, timeout=120)
    assert r.returncode == 2
    assert one_line(r).endswith(
        f"{tmp_path / 'afile'} exists and is not a folder: cannot create out inside it"
    )


def test_a_dataset_the_disk_refuses_still_shows_the_table(tmp_path, monkeypatch, capsys):
    """Every case ran, the dataset alone was refused: the command prints the table and the
    summary as after any sweep, then the one line, and exits 1."""
    from chaints.cli import main

    study = write_study(tmp_path, "s", {"base": TINY_BASE, "sweep": {"opening": [0.045]}})

    def refused(study, **kw):
        raise WriteError(study.output / "s.nc", "No space left on device")

    monkeypatch.setattr(sweep, "build", refused)
    assert main(["sweep", str(study), "--no-progress"]) == 1
    out, err = capsys.readouterr()
    header, row, summary = out.splitlines()
    assert header.split() == ["case", "status", "fall_ratio", "wall", "s", "run", "reason"]
    assert row.startswith("opening=0.045  ok ") and row.rstrip().endswith("rank 0")
    assert re.fullmatch(r"1 cases: 1 run, 0 skipped, 0 failed; wall \d+\.\d s on 1 rank", summary)
    out_dir = tmp_path / "s"
    assert err.splitlines() == [
        f"chaints sweep s: 1 cases, 0 already done, 1 to run on 1 rank; output {out_dir}",
        f"chaints: error: cannot write {out_dir / 's.nc'}: No space left on device; every case "
        "file is kept: free space and run chaints merge",
    ]


def test_run_study_prints_nothing_and_logs_what_the_command_shows(tmp_path, capsys, caplog):
    """From Python the sweep's first line, its box warning and its progress lines are log
    records (chaints.parallel.sweep, .progress); the table is the result's report()."""
    study = load_study(
        write_study(
            tmp_path, "s", {"base": {**TINY_BASE, "eps": 1e-5}, "sweep": {"opening": [0.045]}}
        )
    )
    with caplog.at_level(logging.INFO, logger="chaints"):
        res = sweep.run_study(study, progress="log")
    assert capsys.readouterr().out == ""
    got = [(r.name, r.levelname, r.getMessage()) for r in caplog.records]
    assert got[0] == (
        "chaints.parallel.sweep",
        "INFO",
        f"chaints sweep s: 1 cases, 0 already done, 1 to run on 1 rank; output {study.output}",
    )
    assert got[1][:2] == ("chaints.parallel.sweep", "WARNING")
    assert got[1][2].startswith("s: 1 of 1 cases have key 'eps' outside the documented box")
    (name, level, line), *_ = got[2:]
    assert (name, level) == ("chaints.parallel.progress", "INFO")
    assert re.fullmatch(r"\[1/1\] failed 0, .* \| opening=0\.045: ok in \S+ s on rank 0", line)
    report = res.report().splitlines()
    assert len(report) == 4 and report[2].startswith("1 cases: 1 run, 0 skipped, 0 failed")
    assert re.fullmatch(rf"dataset: {re.escape(str(res.dataset))} \(1 cases in \S+ s\)", report[3])
    assert res.dataset == study.output / "s.nc" and res.dataset.is_file()
