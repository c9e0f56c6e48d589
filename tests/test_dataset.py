"""The dataset layout from case files (synthetic files: no simulation), and merge."""

from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr

from chaints import casefile
from chaints.dataset import SERIES, build, dataset_path, merge
from chaints.errors import InputError
from chaints.quantities import METRICS, PARAMETERS, SOLVER_STATS
from chaints.store import case_attrs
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
        study.output / sc.filename,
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
    assert ds.case_file.sel(n=1.0, opening=0.128).item() == s.cases[-1].filename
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
        s.output / sc1.filename,
        params=other.cases[0].case.resolved(),
        arrays={},
        metrics={k: 1.0 for k in METRICS},
        solver={},
        status="ok",
        reason="",
        extra_attrs=case_attrs(other, other.cases[0], []),
    )
    (s.output / s.cases[2].filename).write_bytes(b"\x89HDF\r\n\x1a\ntruncated")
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


def test_merge_errors(tmp_path):
    with pytest.raises(InputError, match="no such folder"):
        merge(tmp_path / "nope", history="h")
    with pytest.raises(InputError, match="no complete case file"):
        merge(tmp_path, history="h")
