"""The dataset layout from case files (synthetic files: no simulation), and merge."""

from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr

from chaints import casefile
from chaints.dataset import SERIES, build, dataset_path, merge
from chaints.errors import InputError
from chaints.ledger import LedgerWriter
from chaints.quantities import METRICS, PARAMETERS, SOLVER_STATS
from chaints.store import case_attrs, case_path
from chaints.study import make_study

from synthetic import SOLVER

VERSIONS = {
    "chaints_version": "0.1.0",
    "petsc_version": "3.26.1",
    "petsc4py_version": "3.26.1",
    "mpi_library": "MPICH Version: 4.3.1",
    "mpi4py_version": "4.1.0",
}


def fake_case(study, sc, n_frames, fps=500.0, status="ok", reason="", versions=VERSIONS):
    t = np.arange(n_frames) / fps
    pos = np.stack([0.01 * t, -t - sc.index], axis=1)
    force = np.stack([0.3 + 0 * t, 0.4 + 0 * t], axis=1)  # |F| = 0.5
    metrics = {k: float(sc.index) + i / 100 for i, k in enumerate(METRICS)}
    solver = {**SOLVER, "steps": 100 + sc.index}
    casefile.write(
        case_path(study, sc),
        params=sc.case.resolved(),
        arrays={"time": t, "tip/position": pos, "support/force": force},
        metrics=metrics,
        solver=solver,
        status=status,
        reason=reason,
        extra_attrs={**versions, **case_attrs(study, sc, [])},
    )
    return metrics


@pytest.fixture
def product(tmp_path):
    s = make_study(
        {"base": {"n_elements": 20}, "sweep": {"n": [0, 1], "opening": [0.045, 0.087, 0.128]}},
        base_dir=tmp_path,
        name="prod",
        text="sweep: ...\n",
    )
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
    assert dict(ds.sizes) == {"n": 2, "opening": 3, "time": 5 + 4}
    assert list(ds.n.values) == [0.0, 1.0] and list(ds.opening.values) == [0.045, 0.087, 0.128]
    for key in ("n", "opening"):
        assert (ds[key].attrs["units"], ds[key].attrs["long_name"]) == PARAMETERS[key]
    assert ds.time.attrs["units"] == "s" and ds.time.dtype == float
    for k, (units, long_name) in {**METRICS, **SOLVER_STATS, **SERIES}.items():
        assert ds[k].attrs["units"] == units and ds[k].attrs["long_name"] == long_name
        assert ds[k].dtype == float
    for k in METRICS:
        assert ds[k].dims == ("n", "opening")
    for sc in s.cases[:-1]:
        at = dict(n=sc.coords["n"], opening=sc.coords["opening"])
        assert ds.fall_ratio.sel(**at).item() == written[sc.index]["fall_ratio"]
        assert ds.steps.sel(**at).item() == 100 + sc.index
        y = ds.tip_y.sel(**at).values
        nf = 5 + sc.index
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
    # global attributes: CF, provenance, non-swept parameters
    a = ds.attrs
    assert a["Conventions"] == "CF-1.10" and a["history"].endswith("chaints sweep prod.yaml")
    assert a["study"] == "sweep: ...\n" and a["title"] == "prod"
    # the versions the case files recorded; a study run with two PETSc versions says so
    assert a["petsc_version"] == "3.25.0; 3.26.1"
    for k in ("chaints_version", "petsc4py_version", "mpi_library", "mpi4py_version"):
        assert a[k] == VERSIONS[k]
    assert a["length"] == 1.512 and a["g"] == 9.81 and a["mass"] == 0.031
    assert a["n_elements"] == 20 and a["k_contact"] == a["k_c"] and a["max_wall"] == "none"
    assert "n" not in a and "opening" not in a


def test_zip_layout_and_dependent_parameter(tmp_path):
    s = make_study(
        {"sweep": {"k_c": [5e5, 9e5], "opening": [0.045, 0.087]}, "combine": "zip"},
        base_dir=tmp_path,
        name="z",
    )
    s.output.mkdir()
    for sc in s.cases:
        fake_case(s, sc, n_frames=4, fps=500.0 if sc.index == 0 else 250.0)
    ds = xr.open_dataset(build(s, history="h"))
    assert dict(ds.sizes) == {"case": 2, "time": 6}  # union of 0..3/500 and 0..3/250
    assert ds.k_c.dims == ("case",) and list(ds.opening.values) == [0.045, 0.087]
    assert ds.t_fall.dims == ("case",) and ds.tip_y.dims == ("case", "time")
    # k_contact follows the swept k_c: a variable, not a global attribute
    assert "k_contact" not in ds.attrs and list(ds.k_contact.values) == [5e5, 9e5]
    y1 = ds.tip_y.isel(case=1).values
    assert np.isfinite(y1).sum() == 4
    assert ds.tip_y.isel(case=1).sel(time=0.012).item() == pytest.approx(-0.012 - 1)


def test_stale_and_foreign_files_are_not_taken(product):
    s = product
    sc0, sc1 = s.cases[:2]
    fake_case(s, sc0, 5)
    # a file under sc1's name holding another case, and a truncated file
    other = make_study({"sweep": {"n": [0.5]}}, base_dir=s.output.parent, name="prod")
    casefile.write(
        case_path(s, sc1),
        params=other.cases[0].case.resolved(),
        arrays={},
        metrics={k: 1.0 for k in METRICS},
        solver={},
        status="ok",
        reason="",
        extra_attrs=case_attrs(other, other.cases[0], []),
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


def ledger_case(study, sc, writer, n_frames=4, shift=0.0, fps=500.0):
    """A case file plus the ledger record of it, as a sweep's rank writes them."""
    metrics = fake_case(study, sc, n_frames, fps=fps)
    t = np.arange(n_frames) / fps
    metrics = {k: v + shift for k, v in metrics.items()}
    series = {"time": t, "tip_y": -t - sc.index + shift, "support_tension": 0.5 + 0 * t}
    writer.add(sc.hash, case_path(study, sc), "ok", "", metrics, {**SOLVER, "steps": 7}, series)
    return metrics


def test_dataset_from_the_ledger_opens_no_case_file(product, monkeypatch):
    s = product
    w = LedgerWriter(s.output / "records", VERSIONS)
    want = {sc.index: ledger_case(s, sc, w, shift=0.25) for sc in s.cases}
    assert len(list((s.output / "records").glob("*.npz"))) == 0  # not flushed yet
    w.flush()
    for name in ("read_summary", "read_arrays", "complete_summary"):
        monkeypatch.setattr(casefile, name, lambda *a, **k: pytest.fail("a case file was read"))
    ds = xr.open_dataset(build(s, history="h"))
    for sc in s.cases:
        at = dict(n=sc.coords["n"], opening=sc.coords["opening"])
        assert ds.fall_ratio.sel(**at).item() == want[sc.index]["fall_ratio"]  # the ledger's
        assert ds.steps.sel(**at).item() == 7
        np.testing.assert_array_equal(
            ds.tip_y.sel(**at).values, -np.arange(4) / 500 - sc.index + 0.25
        )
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
    from chaints import ledger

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
