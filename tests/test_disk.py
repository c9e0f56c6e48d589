"""Disks that refuse writes and files damaged on disk: checksums, the output check, WriteError.

No PETSc: synthetic case files (:mod:`synthetic`). The read-only and full-disk
tests mount a tmpfs (root, and a ``mount`` that is permitted); elsewhere they
skip and say why.
"""

from __future__ import annotations

import os
import pickle
import shutil
import subprocess
from contextlib import contextmanager
from pathlib import Path

import h5py
import numpy as np
import pytest
import xarray as xr

from chaints._util.atomicfile import WriteError, atomic_path
from chaints.errors import InputError
from chaints.schema.case import Case
from chaints.store import casefile
from chaints.store.dataset import build
from chaints.store.folder import Results, case_path, check_output, estimate_bytes, scrub
from chaints.store.ledger import LedgerWriter
from chaints.store.readers import open_case

import synthetic


def chunk_of(path: Path, name: str) -> tuple[int, int]:
    """(byte offset, size) of the first stored chunk of array ``name``."""
    with h5py.File(path, "r") as h5:
        info = h5[name].id.get_chunk_info(0)
    return info.byte_offset, info.size


def corrupt(path: Path, name: str = "support/force", keep_mtime: bool = False) -> None:
    """Random bytes into the middle of the stored data of ``name``, in place (size kept)."""
    st = path.stat()
    offset, size = chunk_of(path, name)
    with open(path, "r+b") as fh:
        fh.seek(offset + size // 2)
        fh.write(np.random.default_rng(0).bytes(8))
    if keep_mtime:  # bit rot: the file system says nothing changed
        os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))


@pytest.fixture
def study(tmp_path):
    s, _ = synthetic.sweep(tmp_path / "s", {"n": [0.5, 1.0]})
    return s


def test_fletcher32_is_hdf5s(tmp_path):
    """Every stored chunk passes our check of HDF5's checksum; a changed byte fails it."""
    path = tmp_path / "c.h5"
    synthetic.case_file(path)
    data = path.read_bytes()
    chunks = []
    with h5py.File(path, "r") as h5:
        for name in casefile.DATASETS:
            assert h5[name].fletcher32 and h5[name].chunks, name
            h5[name].id.chunk_iter(chunks.append)
    assert len(chunks) > 10
    for info in chunks:
        raw = bytearray(data[info.byte_offset : info.byte_offset + info.size])
        assert casefile.fletcher32(raw)
        raw[len(raw) // 3] ^= 0x10
        assert not casefile.fletcher32(raw)
    assert casefile.damage(path) is None


def test_a_damaged_case_file_is_not_done(study):
    sc = study.cases[0]
    path = case_path(study, sc)
    corrupt(path)
    assert casefile.damage(path) == "checksum"
    with pytest.raises(OSError):  # HDF5 itself refuses the data too
        casefile.read_arrays(path, ["support/force"])
    lines: list[str] = []
    results = Results(study, warn=lines.append)
    assert not results.done(sc) and results.summary(sc) is None
    assert results.done(study.cases[1])  # an undamaged file still counts
    assert lines == [f"chaints: {path} is damaged (checksum): recomputing"]
    assert results.damaged == {sc.index: "checksum"}
    assert not results.done(sc) and len(lines) == 1  # said once


def test_bit_rot_behind_a_ledger_record_is_left_to_the_scrub_and_the_readers(study):
    """Bit rot keeps size and mtime, so the ledger's record still describes the file: resume
    believes it without reading the file; the scrub (``chaints verify``) and a reader that
    opens the file find the damage."""
    w = LedgerWriter(study.output / "records", {})
    for sc in study.cases:
        a = casefile.read_arrays(case_path(study, sc))
        s = casefile.read_summary(case_path(study, sc))
        w.add(
            sc.hash, case_path(study, sc), "ok", "", s["metrics"], s["solver"], casefile.series(a)
        )
    w.flush()
    sc = study.cases[1]
    corrupt(case_path(study, sc), "nodes/position", keep_mtime=True)
    lines: list[str] = []
    results = Results(study, warn=lines.append)
    assert results.entry(sc) is not None and results.done(sc)  # believed, not read
    assert results.opened == 0 and lines == []
    found = scrub(study, study.cases)
    assert found.damaged == {sc.index: "checksum"} and found.checked == 2
    assert found.by_digest == 0  # these records keep no digest: the checksums tell
    with pytest.raises(InputError, match=r"the case file is damaged \(checksum\): chaints verify"):
        open_case(case_path(study, sc))
    assert open_case(case_path(study, study.cases[0])) is not None


def test_the_dataset_leaves_a_damaged_case_out(study, capsys):
    sc = study.cases[0]
    corrupt(case_path(study, sc))
    ds = xr.open_dataset(build(study, history="h"))
    assert ds.status.values.tolist() == ["missing", "ok"]
    assert ds.reason.values[0] == "damaged case file (checksum)"
    assert np.isnan(ds.support_tension.values[0]).all()  # not silently other numbers
    err = capsys.readouterr().err
    assert err == (
        f"chaints: {case_path(study, sc)} is damaged (checksum): "
        "left out of the dataset (status missing)\n"
    )


def test_the_dataset_has_checksums(study):
    import netCDF4

    with netCDF4.Dataset(build(study, history="h")) as nc:
        for name, var in nc.variables.items():
            if var.ndim and var.dtype != str:
                assert var.filters()["fletcher32"], name


def test_unreadable_and_incomplete_files_are_damaged(study, tmp_path):
    path = case_path(study, study.cases[0])
    path.write_bytes(path.read_bytes()[:2000])  # cut short (not by chaints: it renames)
    lines: list[str] = []
    assert not Results(study, warn=lines.append).done(study.cases[0])
    assert len(lines) == 1 and "is damaged (unreadable: " in lines[0]
    with h5py.File(tmp_path / "old.h5", "w") as h5:  # a layout 1 file (no checksums) is read
        h5.attrs.update({"layout_version": 1, "complete": 0})
        h5["time"] = np.arange(3.0)
    assert casefile.damage(tmp_path / "old.h5") == "incomplete"
    with h5py.File(tmp_path / "old.h5", "a") as h5:
        h5.attrs["complete"] = 1
    assert casefile.damage(tmp_path / "old.h5") is None
    assert casefile.damage(tmp_path / "absent.h5") == "missing"


def test_write_error_is_one_line_and_pickles():
    err = WriteError("a/b.h5", "No space left on device", 28)
    assert str(err) == "cannot write a/b.h5: No space left on device" and err.errno == 28
    again = pickle.loads(pickle.dumps(err))
    assert str(again) == str(err) and isinstance(again, OSError)


def test_estimate_bytes_bounds_a_case_file(study):
    one = estimate_bytes(study, study.cases[:1])
    size = case_path(study, study.cases[0]).stat().st_size
    assert size < one < 4 * size + 200_000
    assert estimate_bytes(study) > 2 * size


# -- real disks: a tmpfs, read-only or full


@contextmanager
def tmpfs(path: Path, size: str, read_only: bool = False, fill=None):
    """A tmpfs at ``path``; ``fill(path)`` runs before it is remounted read-only."""
    path.mkdir()
    try:
        r = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
            capture_output=True,
            text=True,
        )
    except FileNotFoundError:
        pytest.skip("no mount command: cannot make a read-only or full file system")
    if r.returncode:
        pytest.skip(f"mount not permitted here ({r.stderr.strip() or r.returncode})")
    try:
        if fill is not None:
            fill(path)
        if read_only:
            subprocess.run(["mount", "-o", "remount,ro", str(path)], check=True)
        yield path
    finally:
        # lazy: netCDF-C keeps the dataset's deleted temporary open after a failed close
        subprocess.run(["umount", "-l", str(path)], check=False)


def write_case(path: Path) -> None:
    synthetic.case_file(path)


def test_a_read_only_folder(tmp_path, capfd):
    with tmpfs(tmp_path / "ro", "1m", read_only=True, fill=lambda p: (p / "old").mkdir()) as ro:
        with pytest.raises(InputError) as err:
            check_output(ro / "study")
        assert str(err.value) == (
            f"output folder {ro / 'study'}: cannot write there (in {ro}): Read-only file system"
        )
        with pytest.raises(
            InputError, match=r"^output folder .*/old: cannot write there: Read-only"
        ):
            check_output(ro / "old")
        target = ro / "old" / "case-ab12.h5"
        with pytest.raises(WriteError) as err:
            write_case(target)
        assert str(err.value) == f"cannot write {target}: Read-only file system"
        assert os.listdir(ro / "old") == []
    assert "HDF5" not in capfd.readouterr().err


def fill_to(path: Path, free: int) -> None:
    """Fill the file system at ``path`` until about ``free`` bytes are left."""
    left = shutil.disk_usage(path).free - free
    with open(path / "filler", "wb") as fh:
        fh.write(b"\1" * max(left, 0))


@pytest.mark.slow
def test_a_full_disk(tmp_path, study, capfd):
    with tmpfs(tmp_path / "full", "256k", fill=lambda p: fill_to(p, 16 * 1024)) as full:
        free = shutil.disk_usage(full).free
        check_output(full)  # room for a small file
        with pytest.raises(InputError) as err:
            check_output(full / "new", need_bytes=free + 1)
        assert err.match(
            rf"^output folder {full / 'new'}: [0-9.]+ KiB free, the study needs about [0-9.]+ KiB$"
        )
        target = full / "cases" / "ab" / "case-ab12.h5"
        with pytest.raises(WriteError) as err:
            write_case(target)
        assert str(err.value) == f"cannot write {target}: No space left on device"
        assert os.listdir(full / "cases" / "ab") == []  # no final file, no temporary

        # the ledger and the dataset: the same one line
        w = LedgerWriter(full / "records", {})
        sc = study.cases[0]
        w.add(sc.hash, case_path(study, sc), "ok", "", {}, {}, {"time": np.zeros(20_000)})
        with pytest.raises(WriteError, match=r"^cannot write .*\.npz: No space left on device$"):
            w.flush()
        assert os.listdir(full / "records") == []
        out = full / "synth.nc"
        with pytest.raises(WriteError) as err:
            _big_dataset(tmp_path, out)
        assert str(err.value) == f"cannot write {out}: No space left on device"
        assert sorted(os.listdir(full)) == ["cases", "filler", "records"]
    assert "HDF5" not in capfd.readouterr().err


def _big_dataset(tmp_path: Path, out: Path) -> None:
    """A dataset larger than 16 KiB, written to ``out``."""
    s, _ = synthetic.sweep(tmp_path / "big", {"n": [0.25, 0.5, 0.75, 1.0]}, name="big")
    build(s, history="h", path=out)


def test_atomic_path_removes_its_temporary_on_any_error(tmp_path):
    with pytest.raises(KeyError), atomic_path(tmp_path / "x.bin") as tmp:
        tmp.write_bytes(b"half")
        raise KeyError("boom")
    assert os.listdir(tmp_path) == []


def test_case_file_still_builds_from_a_case(tmp_path):
    """The in-memory write gives the same file a reader sees (h5netcdf, netCDF-C)."""
    path = tmp_path / "c.h5"
    m = synthetic.write_case(path, Case(**synthetic.BASE))
    tree = xr.open_datatree(path, engine="netcdf4")
    np.testing.assert_array_equal(tree["tip"].position.values[:, 1], m.tip_y(m.time))
