"""Bookkeeping that scales with records: the ledger believed without reading the case files,
its digests, compaction, the 64-bit case names and the folders of chaints 0.2.0.

The synthetic folders (:mod:`synthetic`) need no PETSc; ``chaints verify`` needs mpi4py
(on 2 ranks under mpiexec), its ``--recompute`` a real sweep.
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
from pathlib import Path

import h5py
import numpy as np
import pytest
import xarray as xr

from chaints.errors import InputError
from chaints.store import casefile
from chaints.store.dataset import build, merge
from chaints.store.folder import Results, case_path, damage_of, scrub
from chaints.store.ledger import SHORT_HASH, Ledger, LedgerWriter
from chaints.store.readers import open_case
from chaints.store.status import study_status

import synthetic
from _sweeputil import TINY_BASE, chaints, write_study

SWEEP = {"n": [0.25, 0.5, 1.0], "opening": [0.045, 0.087]}


@pytest.fixture
def folder(tmp_path):
    """Six synthetic cases with their ledger records (one ledger file), as a sweep leaves them."""
    study, _ = synthetic.sweep(tmp_path / "s", SWEEP, records=True, failed=(4,))
    return study


def no_case_file_read(monkeypatch) -> list[Path]:
    """Make every reader of a case file fail the test; returns the list of HDF5 opens."""
    for name in ("read_summary", "read_arrays", "complete_summary", "damage"):
        monkeypatch.setattr(casefile, name, lambda *a, **k: pytest.fail("a case file was read"))
    opened: list[Path] = []

    class File(h5py.File):
        def __init__(self, name, *args, **kw):
            opened.append(Path(name))
            super().__init__(name, *args, **kw)

    monkeypatch.setattr(h5py, "File", File)
    return opened


def flip_metric(path: Path, name: str = "t_fall", value: float = 1.07e206) -> None:
    """Overwrite the stored bytes of the 0-d ``/metrics/<name>`` in place, keeping size and
    mtime: damage no HDF5 checksum covers."""
    st = path.stat()
    with h5py.File(path, "r") as h5:
        offset = h5[f"metrics/{name}"].id.get_offset()
    with open(path, "r+b") as fh:
        fh.seek(offset)
        fh.write(struct.pack("<d", value))
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))


def test_resume_status_and_dataset_believe_the_records_without_opening_a_case_file(
    folder, monkeypatch
):
    want = xr.load_dataset(build(folder, history="with the files"))
    opened = no_case_file_read(monkeypatch)
    results = Results(folder)
    assert all(results.done(sc) for sc in folder.cases) and results.opened == 0
    st = study_status(folder)
    assert (st.ok, st.failed, st.remaining) == (5, 1, 0)
    got = xr.load_dataset(build(folder, history="from the ledger"))
    cases = {case_path(folder, sc) for sc in folder.cases}
    assert not cases & set(opened)
    for k in ("fall_ratio", "t_fall", "status", "reason", "steps", "tip_y", "support_tension"):
        assert got[k].equals(want[k]), k


def test_each_record_keeps_the_sha256_of_its_case_files_bytes(folder):
    ledger = Ledger(folder.output / "records")
    assert len(ledger.entries) == len(folder.cases) == 6
    for sc in folder.cases:
        e = ledger.entry(sc.hash, case_path(folder, sc))
        assert e is not None and len(sc.hash) == 16
        assert e.digest == hashlib.sha256(case_path(folder, sc).read_bytes()).hexdigest()


def test_the_digest_finds_what_no_checksum_covers(folder):
    """Flipped bytes of a 0-d metric (size and mtime kept): HDF5's checksums pass, the
    record is still believed, and the digest says the file is not the one written."""
    sc = folder.cases[2]
    path = case_path(folder, sc)
    flip_metric(path)
    assert casefile.damage(path) is None  # the arrays' checksums cannot see it
    assert casefile.read_summary(path)["metrics"]["t_fall"] == 1.07e206
    assert Results(folder).done(sc)  # the ledger describes the file: believed
    found = scrub(folder, folder.cases)
    assert found.damaged == {sc.index: "digest"}
    assert (found.checked, found.by_digest) == (6, 6)
    assert found.bytes_read == sum(case_path(folder, c).stat().st_size for c in folder.cases)
    assert damage_of(path) == "digest"
    with pytest.raises(InputError) as err:
        open_case(path)
    assert str(err.value) == (
        f"{path}: the case file is damaged (digest): chaints verify {folder.output} --recompute "
        "recomputes it"
    )


def test_a_case_file_without_a_record_is_read_and_verified(folder):
    """A record lost with a killed rank costs one file read; the file's checksums decide."""
    for chunk in (folder.output / "records").glob("*.npz"):
        chunk.unlink()
    results = Results(folder, warn=lambda line: pytest.fail(line))
    assert all(results.done(sc) for sc in folder.cases)
    assert results.opened == 6


def to_chaints_020(study) -> None:
    """Turn a folder into one chaints 0.2.0 wrote: case files named by 12 hex digits, ledger
    files of layout 1 (no digest, one versions string per file, no ``layout``)."""
    for sc in study.cases:
        new = case_path(study, sc)
        new.rename(new.with_name(f"case-{sc.hash[:SHORT_HASH]}.h5"))  # mtime kept
    for chunk in (study.output / "records").glob("*.npz"):
        with np.load(chunk) as z:
            arrays = {k: z[k] for k in z.files}
        for k in ("layout", "digest", "version_index"):
            del arrays[k]
        arrays["versions"] = np.array(str(arrays.pop("version_table")[0]))
        arrays["hash"] = np.array([h[:SHORT_HASH] for h in arrays["hash"].tolist()])
        np.savez(chunk, **arrays)


def test_a_folder_of_chaints_020_is_adopted_and_its_records_believed(folder, monkeypatch):
    want = xr.load_dataset(build(folder, history="h"))
    to_chaints_020(folder)
    assert not any(case_path(folder, sc).exists() for sc in folder.cases)
    opened = no_case_file_read(monkeypatch)
    results = Results(folder)
    assert results.adopted == 6 and all(results.done(sc) for sc in folder.cases)
    assert all(case_path(folder, sc).exists() for sc in folder.cases)
    assert results.entry(folder.cases[0]).digest == ""  # layout 1 keeps none
    got = xr.load_dataset(build(folder, history="h"))
    assert not {case_path(folder, sc) for sc in folder.cases} & set(opened)
    for k in ("fall_ratio", "status", "steps", "tip_y", "support_tension"):
        assert got[k].equals(want[k]), k
    assert got.attrs["chaints_version"] == "synthetic"  # the layout-1 file's versions


def test_merge_compacts_the_ledger_and_keeps_every_newest_record(tmp_path, monkeypatch):
    study, _ = synthetic.sweep(tmp_path / "s", SWEEP)
    records = study.output / "records"
    w = LedgerWriter(records, {"chaints_version": "run 1"})
    for sc in study.cases:  # three runs' worth of ledger files
        path = case_path(study, sc)
        s = casefile.read_summary(path)
        series = casefile.series(casefile.read_arrays(path))
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        w.add(sc.hash, path, "ok", "", s["metrics"], s["solver"], series, digest)
        w.flush()
    w2 = LedgerWriter(records, {"chaints_version": "run 2"})
    sc0 = study.cases[0]
    s = casefile.read_summary(case_path(study, sc0))
    series = casefile.series(casefile.read_arrays(case_path(study, sc0)))
    w2.add(sc0.hash, case_path(study, sc0), "ok", "newer", s["metrics"], s["solver"], series)
    w2.add("0123456789abcdef", case_path(study, sc0), "ok", "", {}, {}, {})  # of no case here
    w2.flush()
    assert len(list(records.glob("*.npz"))) == 7
    before = xr.load_dataset(build(study, history="h"))
    path, _ = merge(study.output, history="merge")
    (chunk,) = records.glob("*.npz")
    led = Ledger(records)
    assert len(led.entries) == 7  # the six cases' newest records, and the other one
    assert led.summary(led.entries[sc0.hash])["reason"] == "newer"
    assert led.summary(led.entries[study.cases[1].hash])["versions"] == {"chaints_version": "run 1"}
    assert "0123456789abcdef" in led.entries
    opened = no_case_file_read(monkeypatch)
    after = xr.load_dataset(build(study, history="h"))
    assert not {case_path(study, sc) for sc in study.cases} & set(opened)
    for k in ("fall_ratio", "t_fall", "steps", "tip_y", "support_tension"):
        assert after[k].equals(before[k]), k
    assert after.reason.values.ravel()[0] == "newer"


def test_compaction_leaves_a_ledger_file_written_meanwhile(folder):
    records = folder.output / "records"
    (only,) = records.glob("*.npz")
    assert Results(folder).compact() == [] and only.exists()  # compact already: left alone
    led = Ledger(records)
    late = LedgerWriter(records, {})
    late.add("fedcba9876543210", case_path(folder, folder.cases[0]), "ok", "", {}, {}, {})
    written = late.flush()  # a rank of a running sweep flushes after the merge read the ledger
    new = led.compact({h: e for h, e in led.entries.items() if h != folder.cases[0].hash})
    assert not only.exists() and written.exists()
    assert sorted(records.glob("*.npz")) == sorted([*new, written])
    entries = Ledger(records).entries
    assert "fedcba9876543210" in entries and folder.cases[0].hash not in entries
    assert len(entries) == 6


@pytest.mark.mpi
def test_verify_names_the_damaged_file_on_two_ranks(folder):
    out = folder.output
    ok = chaints("verify", out, "--json", ranks=2)
    assert ok.returncode == 0, ok.stderr
    res = json.loads(ok.stdout)
    assert (res["checked"], res["by_digest"], res["damaged"], res["ranks"]) == (6, 6, [], 2)
    sc = folder.cases[3]
    flip_metric(case_path(folder, sc), "tension_max", 2.5)
    bad = chaints("verify", out, ranks=2)
    assert bad.returncode == 1, bad.stderr
    rel = case_path(folder, sc).relative_to(out).as_posix()
    lines = bad.stdout.splitlines()
    assert lines[0].startswith(
        f"chaints verify {out}: 6 case files of 6 cases read (6 against their ledger digest, "
        "0 by their checksums alone)"
    )
    assert lines[1:] == [
        f"damaged: {rel} (digest)",
        f"1 damaged: chaints verify {out} --recompute moves them aside (*.damaged) and "
        "recomputes them",
    ]
    assert bad.stderr.count("is damaged (digest)") == 1  # rank 0's warning, once


@pytest.mark.petsc
@pytest.mark.mpi
@pytest.mark.slow
def test_verify_recompute_replaces_a_damaged_case(tmp_path):
    study = write_study(
        tmp_path,
        "tiny",
        {"base": TINY_BASE, "sweep": {"opening": [0.045, 0.087]}, "output": "out"},
    )
    out = tmp_path / "out"
    first = chaints("sweep", study, "--no-progress", ranks=2)
    assert first.returncode == 0, first.stderr
    files = sorted(out.glob("cases/*/case-*.h5"))
    assert len(files) == 2 and all(len(p.stem) == 5 + 16 for p in files)
    t_fall = casefile.read_summary(files[0])["metrics"]["t_fall"]
    flip_metric(files[0], "t_fall", 1.07e206)
    again = chaints("sweep", study, "--no-progress", ranks=2)  # believed: nothing to run
    assert again.returncode == 0 and "0 to run" in again.stderr, again.stderr
    fixed = chaints("verify", out, "--recompute", ranks=2)
    assert fixed.returncode == 0, fixed.stderr
    assert fixed.stdout.splitlines()[-1] == "1 damaged: moved aside (*.damaged) and recomputed"
    assert "1 to run" in fixed.stderr
    assert files[0].with_name(files[0].name + ".damaged").exists()  # kept for a look
    assert casefile.read_summary(files[0])["metrics"]["t_fall"] == t_fall
    ds = xr.open_dataset(out / "tiny.nc")
    assert 1.07e206 not in ds.t_fall.values and (ds.status.values == "ok").all()
    clean = chaints("verify", out)
    assert clean.returncode == 0 and clean.stdout.splitlines()[-1] == "no damaged case file"


def test_a_compacted_ledger_is_cut_into_files_of_bounded_series(folder, monkeypatch):
    from chaints.store import ledger

    want = xr.load_dataset(build(folder, history="h"))
    frames = [len(casefile.read_arrays(case_path(folder, sc), ["t"])["t"]) for sc in folder.cases]
    monkeypatch.setattr(ledger, "COMPACT_FRAMES", frames[0] + frames[1])
    sc = folder.cases[0]  # a second ledger file: a newer record of case 0, as a rerun writes
    path = case_path(folder, sc)
    s = casefile.read_summary(path)
    again = LedgerWriter(folder.output / "records", {"chaints_version": "synthetic"})
    series = casefile.series(casefile.read_arrays(path))
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    again.add(sc.hash, path, "ok", "", s["metrics"], s["solver"], series, digest)
    again.flush()
    merge(folder.output, history="merge")
    files = sorted((folder.output / "records").glob("compacted-*.npz"))
    assert len(files) == 3 and len(list((folder.output / "records").glob("*.npz"))) == 3
    got = xr.load_dataset(build(folder, history="h"))
    for k in ("fall_ratio", "status", "reason", "steps", "tip_y", "support_tension"):
        assert got[k].equals(want[k]), k
