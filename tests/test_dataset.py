"""The dataset layout from case files (synthetic files: no simulation), and merge."""

from __future__ import annotations

import builtins
import math
from datetime import datetime
from pathlib import Path

import h5py
import numpy as np
import pytest
import xarray as xr

from chaints.errors import InputError
from chaints.schema.case import Case
from chaints.schema.quantities import METRICS, PARAMETERS, SOLVER_STATS
from chaints.schema.study import StudyFile
from chaints.solver.recorder import Recorder
from chaints.store import casefile
from chaints.store.dataset import (
    KEYWORDS,
    PADDING,
    SERIES,
    build,
    dataset_path,
    frame_grid,
    merge,
    parameter_attrs,
)
from chaints.store.folder import case_attrs, case_path
from chaints.store.ledger import LedgerWriter

from synthetic import SOLVER

VERSIONS = {
    "chaints_version": "0.1.0",
    "petsc_version": "3.26.1",
    "petsc4py_version": "3.26.1",
    "mpi_library": "MPICH Version: 4.3.1",
    "mpi4py_version": "4.1.0",
}


def fake_case(study, sc, n_frames=None, status="ok", reason="", versions=VERSIONS):
    """The case file of ``sc`` with its first ``n_frames`` frames (all when None)."""
    t = sc.case.frame_times()[:n_frames]
    pos = np.stack([0.01 * t, -t - sc.index], axis=1)
    force = np.stack([0.3 + 0 * t, 0.4 + 0 * t], axis=1)  # |F| = 0.5
    metrics = {k: float(sc.index) + i / 100 for i, k in enumerate(METRICS)}
    solver = {**SOLVER, "steps": 100 + sc.index, "t_reached": float(t[-1])}
    casefile.write(
        case_path(study, sc),
        params=sc.case.resolved(),
        arrays={"t": t, "tip/position": pos, "support/force": force},
        metrics=metrics,
        solver=solver,
        status=status,
        reason=reason,
        extra_attrs={**versions, **case_attrs(study, sc)},
    )
    return metrics


@pytest.fixture
def product(tmp_path):
    s = StudyFile.parse(
        {
            "base": {"n_elements": 20, "t_end": 0.02, "fps": 500.0},  # 11 frames
            "sweep": {"n": [0, 1], "opening": [0.045, 0.087, 0.128]},
        },
        base_dir=tmp_path,
        name="prod",
        text="sweep: ...\n",
    ).expand()
    s.output.mkdir()
    return s


def test_product_layout(product):
    s = product
    written = {}
    for sc in s.cases[:-1]:  # the last one is missing
        older = {**VERSIONS, "petsc_version": "3.25.0"} if sc.index == 1 else VERSIONS
        written[sc.index] = fake_case(
            s,
            sc,
            n_frames=5 + sc.index,
            status="failed" if sc.index == 2 else "ok",
            reason="max_steps 5 reached" if sc.index == 2 else "",
            versions=older,
        )
    path = build(s, history="2026-01-01T00:00:00Z: chaints sweep prod.yaml")
    assert path == dataset_path(s) == s.output / "prod.nc"
    assert not list(s.output.glob(".*.tmp"))
    ds = xr.open_dataset(path, engine="netcdf4")
    assert dict(ds.sizes) == {"n": 2, "opening": 3, "t": 11}  # the full grid: 0 to t_end
    assert list(ds.n.values) == [0.0, 1.0] and list(ds.opening.values) == [0.045, 0.087, 0.128]
    for key in ("n", "opening"):
        assert (ds[key].attrs["units"], ds[key].attrs["long_name"]) == PARAMETERS[key]
    np.testing.assert_array_equal(ds.t.values, np.arange(11) / 500)  # exact k / fps
    assert ds.t.attrs["units"] == "s" and ds.t.attrs["long_name"] == "time since release"
    assert "axis" not in ds.t.attrs and "standard_name" not in ds.t.attrs
    for k, (units, long_name) in {**METRICS, **SOLVER_STATS, **SERIES}.items():
        assert ds[k].attrs["units"] == units and ds[k].attrs["long_name"] == long_name
        assert ds[k].dtype == float
    for k in METRICS:
        assert ds[k].dims == ("n", "opening")
    for sc in s.cases[:-1]:
        at = dict(n=sc.coords["n"], opening=sc.coords["opening"])
        assert ds.fall_ratio.sel(**at).item() == written[sc.index]["fall_ratio"]
        assert ds.steps.sel(**at).item() == 100 + sc.index
        nf = 5 + sc.index
        assert ds.t_reached.sel(**at).item() == (nf - 1) / 500
        y = ds.tip_y.sel(**at).values
        assert np.allclose(y[:nf], -np.arange(nf) / 500 - sc.index)
        assert np.isnan(y[nf:]).all()  # NaN after the case ends
        assert np.allclose(ds.support_tension.sel(**at).values[:nf], 0.5)
    last = s.cases[-1].coords
    assert ds.status.sel(**last).item() == "missing"
    assert math.isnan(ds.t_fall.sel(**last).item())
    assert np.isnan(ds.tip_y.sel(**last).values).all()
    assert ds.status.sel(n=0.0, opening=0.128).item() == "failed"
    assert ds.reason.sel(n=0.0, opening=0.128).item() == "max_steps 5 reached"
    last_file = f"cases/{s.cases[-1].hash[:2]}/{s.cases[-1].filename}"
    assert ds.case_file.sel(n=1.0, opening=0.128).item() == last_file
    assert math.isnan(ds.t_reached.sel(**last).item())
    # global attributes: CF, ACDD, provenance
    a = ds.attrs
    assert a["Conventions"] == "CF-1.10, ACDD-1.3"
    assert a["history"].endswith("chaints sweep prod.yaml")
    assert a["study"] == "sweep: ...\n" and a["title"] == "prod"
    # the versions the case files recorded; a study run with two PETSc versions says so
    assert a["petsc_version"] == "3.25.0; 3.26.1"
    for k in ("chaints_version", "petsc4py_version", "mpi_library", "mpi4py_version"):
        assert a[k] == VERSIONS[k]
    assert a["summary"].startswith("Phase metrics") and "6 cases over n x opening" in a["summary"]
    assert a["keywords"] == KEYWORDS and a["license"].startswith("not specified")
    assert a["creator_name"] and a["comment"] == PADDING
    datetime.strptime(a["date_created"], "%Y-%m-%dT%H:%M:%SZ")
    # the parameters the cases share: scalar coordinates with units, not attributes
    for key in ("length", "g", "mass", "n_elements", "k_c", "k_contact", "max_wall", "petsc"):
        assert ds[key].dims == () and key in ds.coords and key not in a, key
        assert ds[key].attrs == parameter_attrs(key)
    assert ds.length.item() == 1.512 and ds.g.item() == 9.81 and ds.mass.item() == 0.031
    assert ds.n_elements.item() == 20 and ds.n_elements.dtype.kind == "i"
    assert ds.k_contact.item() == ds.k_c.item() == 9.21e5
    assert ds.length.attrs == {"units": "m", "long_name": PARAMETERS["length"][1]}
    # null values are NaN (and say so), the petsc mapping its JSON, text keys have no units
    assert math.isnan(ds.max_wall.item()) and math.isnan(ds.stop_after_fall.item())
    assert ds.max_wall.attrs["comment"] == "NaN: not set (null in the case)"
    assert ds.petsc.item() == "{}" and ds.axial_law.item() == "stiffening"
    assert "units" not in ds.axial_law.attrs
    for k in SERIES:
        assert ds[k].attrs["comment"] == PADDING


def test_zip_layout_and_dependent_parameter(tmp_path):
    s = StudyFile.parse(
        {
            "base": {"t_end": 0.01},
            "sweep": {"k_c": [5e5, 9e5], "fps": [500.0, 300.0]},
            "combine": "zip",
        },
        base_dir=tmp_path,
        name="z",
    ).expand()
    s.output.mkdir()
    for sc in s.cases:
        fake_case(s, sc)
    ds = xr.open_dataset(build(s, history="h"))
    # the union of k / 500 (k <= 5) and k / 300 (k <= 3): 5 / 500 and 3 / 300 are one double
    assert dict(ds.sizes) == {"case": 2, "t": 8}
    np.testing.assert_array_equal(ds.t.values, np.union1d(np.arange(6) / 500, np.arange(4) / 300))
    assert ds.k_c.dims == ("case",) and list(ds.fps.values) == [500.0, 300.0]
    assert ds.t_fall.dims == ("case",) and ds.tip_y.dims == ("case", "t")
    # k_contact follows the swept k_c: a coordinate on the case dimension
    assert ds.k_contact.dims == ("case",) and "k_contact" in ds.coords
    assert list(ds.k_contact.values) == [5e5, 9e5] and "k_contact" not in ds.attrs
    # each case's frames at the times they equal, NaN between them
    y1 = ds.tip_y.isel(case=1)
    assert np.isfinite(y1.values).sum() == 4
    assert y1.sel(t=0.01).item() == -0.01 - 1 and y1.sel(t=1 / 300).item() == -1 / 300 - 1
    assert np.isnan(y1.sel(t=0.002).item())


def test_stale_and_foreign_files_are_not_taken(product):
    s = product
    sc0, sc1 = s.cases[:2]
    fake_case(s, sc0, 5)
    # a file under sc1's name holding another case, and a truncated file
    other = StudyFile.parse({"sweep": {"n": [0.5]}}, base_dir=s.output.parent, name="prod").expand()
    casefile.write(
        case_path(s, sc1),
        params=other.cases[0].case.resolved(),
        arrays={},
        metrics={k: 1.0 for k in METRICS},
        solver={},
        status="ok",
        reason="",
        extra_attrs=case_attrs(other, other.cases[0]),
    )
    case_path(s, s.cases[2]).parent.mkdir(parents=True, exist_ok=True)
    case_path(s, s.cases[2]).write_bytes(b"\x89HDF\r\n\x1a\ntruncated")
    ds = xr.open_dataset(build(s, history="h"))
    st = ds.status.values.ravel()
    assert st[0] == "ok" and st[1] == "missing" and st[2] == "missing"


def test_merge_uses_the_study_stored_in_the_case_files(product):
    s = product
    for sc in s.cases:
        fake_case(s, sc, 3)
    ref = xr.open_dataset(build(s, history="h"))
    dataset_path(s).unlink()
    path, again = merge(s.output, history="merge")
    assert again.name == "prod" and again.sweep == s.sweep
    ds = xr.open_dataset(path)
    for k in (*METRICS, "tip_y", "support_tension"):
        assert np.array_equal(ds[k].values, ref[k].values, equal_nan=True)
    assert ds.attrs["study"] == s.text and ds.attrs["history"] == "merge"


def test_merge_adopts_the_flat_layout_of_0_1_0(product):
    s = product
    for sc in s.cases:
        fake_case(s, sc, 3)
        case_path(s, sc).replace(s.output / sc.filename)  # where 0.1.0 put them
    path, _ = merge(s.output, history="merge")
    assert not list(s.output.glob("case-*.h5"))
    assert all(case_path(s, sc).is_file() for sc in s.cases)
    assert (xr.open_dataset(path).status.values == "ok").all()


def test_merge_errors(tmp_path):
    with pytest.raises(InputError, match="no such folder"):
        merge(tmp_path / "nope", history="h")
    with pytest.raises(InputError, match="no complete case file"):
        merge(tmp_path, history="h")


def ledger_case(study, sc, writer, n_frames=4, shift=0.0):
    """A case file plus the ledger record of it, as a sweep's rank writes them."""
    metrics = fake_case(study, sc, n_frames)
    t = sc.case.frame_times()[:n_frames]
    metrics = {k: v + shift for k, v in metrics.items()}
    series = {"time": t, "tip_y": -t - sc.index + shift, "support_tension": 0.5 + 0 * t}
    solver = {**SOLVER, "steps": 7, "t_reached": float(t[-1])}
    writer.add(sc.hash, case_path(study, sc), "ok", "", metrics, solver, series)
    return metrics


def test_dataset_from_the_ledger_opens_no_case_file(product, monkeypatch):
    """Metrics and series come from the ledger: no reader of a case file runs, no case file
    is opened (HDF5 or plain), none is checked (the records are believed; chaints verify
    reads the files)."""
    s = product
    w = LedgerWriter(s.output / "records", VERSIONS)
    want = {sc.index: ledger_case(s, sc, w, shift=0.25) for sc in s.cases}
    assert len(list((s.output / "records").glob("*.npz"))) == 0  # not flushed yet
    w.flush()
    for name in ("read_summary", "read_arrays", "complete_summary", "damage"):
        monkeypatch.setattr(casefile, name, lambda *a, **k: pytest.fail("a case file was read"))
    opened = []

    class File(h5py.File):  # every HDF5 open, the case files' among them
        def __init__(self, name, *args, **kw):
            opened.append(Path(name))
            super().__init__(name, *args, **kw)

    plain_open = builtins.open

    def open_(name, *args, **kw):  # and every open() of Python's
        if isinstance(name, (str, Path)):
            opened.append(Path(name))
        return plain_open(name, *args, **kw)

    monkeypatch.setattr(h5py, "File", File)
    monkeypatch.setattr(builtins, "open", open_)
    ds = xr.open_dataset(build(s, history="h"))
    files = {case_path(s, sc) for sc in s.cases}
    assert opened and not files & set(opened)  # the ledger's files were opened, no case's
    for sc in s.cases:
        at = dict(n=sc.coords["n"], opening=sc.coords["opening"])
        assert ds.fall_ratio.sel(**at).item() == want[sc.index]["fall_ratio"]  # the ledger's
        assert ds.steps.sel(**at).item() == 7
        y = ds.tip_y.sel(**at).values
        np.testing.assert_array_equal(y[:4], -np.arange(4) / 500 - sc.index + 0.25)
        assert np.isnan(y[4:]).all() and ds.t_reached.sel(**at).item() == 3 / 500
    assert ds.attrs["petsc_version"] == VERSIONS["petsc_version"]
    assert (ds.status.values == "ok").all()


def test_a_replaced_case_file_outvotes_its_ledger_record(product):
    s = product
    w = LedgerWriter(s.output / "records", VERSIONS)
    for sc in s.cases:
        ledger_case(s, sc, w, shift=0.25)
    w.flush()
    again = fake_case(s, s.cases[0], 6)  # recomputed after the record was written
    ds = xr.open_dataset(build(s, history="h"))
    first = dict(n=s.cases[0].coords["n"], opening=s.cases[0].coords["opening"])
    assert ds.fall_ratio.sel(**first).item() == again["fall_ratio"]  # the file's, not + 0.25
    assert np.isfinite(ds.tip_y.sel(**first).values).sum() == 6
    second = dict(n=s.cases[1].coords["n"], opening=s.cases[1].coords["opening"])
    assert ds.fall_ratio.sel(**second).item() == float(s.cases[1].index) + 0.01 + 0.25


def test_ledger_flushes_by_count_into_new_files(tmp_path):
    from chaints.store import ledger

    f = tmp_path / "case.h5"
    f.write_bytes(b"x")
    w = LedgerWriter(tmp_path / "records", VERSIONS)
    for i in range(ledger.FLUSH_RECORDS + 3):
        w.add(f"{i:012x}", f, "failed", f"reason {i}", {}, {}, {})
    files = sorted((tmp_path / "records").glob("*.npz"))
    assert len(files) == 1  # the first FLUSH_RECORDS, at once
    w.flush()
    files = sorted((tmp_path / "records").glob("*.npz"))
    assert len(files) == 2 and not list((tmp_path / "records").glob(".*"))
    led = ledger.Ledger(tmp_path / "records")
    assert len(led.entries) == ledger.FLUSH_RECORDS + 3
    e = led.entry(f"{5:012x}", f)
    summary = led.summary(e)
    assert summary["status"] == "failed" and summary["reason"] == "reason 5"
    assert np.isnan(summary["metrics"]["t_fall"]) and summary["versions"] == VERSIONS
    f.write_bytes(b"xy")  # another file now: the record no longer vouches for it
    assert led.entry(f"{5:012x}", f) is None


def test_a_ledger_of_0_1_0_has_no_t_reached(product, monkeypatch):
    """Records written before t_reached was a solver statistic: NaN, the rest as recorded."""
    from chaints.store import ledger

    s = product
    old = {k: v for k, v in SOLVER_STATS.items() if k != "t_reached"}
    monkeypatch.setattr(ledger, "SOLVER_STATS", old)
    w = LedgerWriter(s.output / "records", VERSIONS)
    for sc in s.cases:
        ledger_case(s, sc, w)
    w.flush()
    monkeypatch.undo()
    ds = xr.open_dataset(build(s, history="h"))
    assert np.isnan(ds.t_reached.values).all() and (ds.steps.values == 7).all()


def test_the_grid_is_the_studys_whatever_ran(product):
    """No case file at all: every case missing, ``t`` still 0 to t_end, the series NaN."""
    s = product
    np.testing.assert_array_equal(frame_grid(s), s.cases[0].case.frame_times())
    ds = xr.open_dataset(build(s, history="h"))
    np.testing.assert_array_equal(ds.t.values, np.arange(11) / 500)
    assert (ds.status.values == "missing").all() and np.isnan(ds.tip_y.values).all()


@pytest.mark.parametrize("engine", ["h5netcdf", "netcdf4"])
def test_both_engines_read_named_dimensions(product, engine):
    s = product
    for sc in s.cases:
        fake_case(s, sc, 7)
    with xr.open_dataset(build(s, history="h"), engine=engine) as ds:
        assert dict(ds.sizes) == {"n": 2, "opening": 3, "t": 11}
        assert ds.tip_y.dims == ("n", "opening", "t") and ds.fall_ratio.dims == ("n", "opening")
        assert ds.length.dims == () and ds.length.item() == 1.512
        assert ds.t.encoding.get("_FillValue") is None  # CF 2.5.1: none on coordinates
        assert not [d for d in ds.dims if str(d).startswith("phony_dim")]


def test_metadata_of_the_study_overrides_the_defaults(tmp_path):
    meta = {"license": "CC-BY-4.0", "creator_name": "A. Tester", "project": "folded chains"}
    s = StudyFile.parse(
        {"base": {"t_end": 0.01}, "sweep": {"n": [1]}, "metadata": meta}, base_dir=tmp_path
    ).expand()
    s.output.mkdir()
    a = xr.open_dataset(build(s, history="h")).attrs
    assert {k: a[k] for k in meta} == meta
    assert a["keywords"] == KEYWORDS and a["summary"].startswith("Phase metrics")
    # merge rebuilds the study from the folder: the metadata come with it
    from chaints.store.folder import write_study_file

    write_study_file(s)
    path, again = merge(s.output, history="merge")
    assert again.metadata == meta and xr.open_dataset(path).attrs["license"] == "CC-BY-4.0"


class _Vec:
    def getArray(self, readonly: bool = False) -> np.ndarray:
        return np.zeros(1)


class _StepTS:
    """A TS that steps through ``times``: all the recorder needs to place frames."""

    def __init__(self, times) -> None:
        self.times, self.prev = times, 0.0

    def interpolate(self, t, vec) -> None:
        pass

    def getPrevTime(self) -> float:
        return self.prev

    def run(self, monitor) -> None:
        for k, t in enumerate(self.times):
            monitor(self, k, t, _Vec())
            self.prev = t


@pytest.mark.parametrize(
    "fps, t_end", [(2000.0, 0.7), (500.0, 0.6), (3000.0, 1e-3), (7.0, 1.0), (2000 / 3, 0.55)]
)
def test_frame_times_are_the_recorders_bitwise(fps, t_end):
    """Case.frame_times is what the TS monitor writes for a run that reaches t_end."""
    rec = Recorder(fps, lambda u: (0.0,) * 5, lambda u: 0.0, scratch=_Vec())
    steps = np.sort(np.random.default_rng(1).uniform(0, t_end, 37))
    _StepTS([0.0, *steps, t_end]).run(rec)
    want = Case(fps=fps, t_end=t_end).frame_times()
    assert np.array_equal(np.array(rec.times), want)
    assert np.array_equal(want, np.arange(want.size) / fps)  # k / fps, k = 0 .. K
