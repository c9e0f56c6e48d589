"""Outside tools on the outputs: IOOS compliance-checker (CF 1.10) on sweep datasets, xarray's
combine of two studies, and the readers (chaints.store.readers). Synthetic files: no PETSc."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

import chaints
from chaints.errors import InputError

import synthetic
from _sweeputil import assert_cf_clean


@pytest.mark.slow
def test_product_dataset_with_failed_and_missing_cases_is_cf(tmp_path):
    _, nc = synthetic.sweep(
        tmp_path / "p",
        {"n": [0.5, 1.0], "opening": [0.045, 0.087]},
        base={"stop_after_fall": 0.02},
        failed=(1,),
        missing=(2,),
    )
    assert_cf_clean(nc, tmp_path)


@pytest.mark.slow
def test_zip_dataset_with_a_dependent_parameter_is_cf(tmp_path):
    _, nc = synthetic.sweep(
        tmp_path / "z", {"opening": [0.045, 0.087], "k_c": [5e5, 9e5]}, combine="zip", name="z"
    )
    assert_cf_clean(nc, tmp_path)


def two_studies(tmp_path, n_b=(0.5, 1.0)):
    """Study A sweeps n at d_o = 0.045 m, study B at 0.087 m: their datasets."""
    a = synthetic.sweep(tmp_path, {"n": [0.5, 1.0]}, base={"opening": 0.045}, name="a")
    b = synthetic.sweep(tmp_path, {"n": list(n_b)}, base={"opening": 0.087}, name="b")
    return a, b


def test_two_studies_combine_by_coords(tmp_path):
    """The call of docs/studies.md, "Combining studies"."""
    (sa, a), (sb, b) = two_studies(tmp_path)
    parts = [chaints.open_study(p, promote=["opening"]) for p in (a, b)]
    ds = xr.combine_by_coords(parts, join="outer", combine_attrs="drop_conflicts")
    assert dict(ds.sizes) == {"opening": 2, "n": 2, "t": 111}
    assert ds.fall_ratio.dims == ("opening", "n") and ds.tip_y.dims == ("opening", "n", "t")
    assert list(ds.opening.values) == [0.045, 0.087] and ds.opening.attrs["units"] == "m"
    for study in (sa, sb):
        for sc in study.cases:
            at = {"opening": sc.case.opening, "n": sc.case.n}
            assert ds.fall_ratio.sel(at).item() == synthetic.fall_ratio(sc.case)
            m = synthetic.Motion(sc.case)
            np.testing.assert_array_equal(ds.tip_y.sel(at).values, m.tip_y(m.time))
    # what both share stays a scalar coordinate; what differs (the study text) is dropped
    assert ds.length.dims == () and ds.length.item() == 1.512
    assert ds.attrs["Conventions"] == "CF-1.10, ACDD-1.3" and "study" not in ds.attrs


def test_combine_fills_a_grid_the_studies_cover_in_part(tmp_path):
    _, (_, b) = two_studies(tmp_path, n_b=(0.5, 0.75, 1.0))
    a = tmp_path / "a" / "a.nc"
    parts = [chaints.open_study(p, promote="opening") for p in (a, b)]
    ds = xr.combine_by_coords(parts, join="outer", combine_attrs="drop_conflicts")
    assert dict(ds.sizes) == {"opening": 2, "n": 3, "t": 111}
    assert np.isnan(ds.fall_ratio.sel(opening=0.045, n=0.75).item())
    assert np.isfinite(ds.fall_ratio.sel(opening=0.087, n=0.75).item())


def test_open_study_promotes_scalar_parameters_only(tmp_path):
    _, nc = synthetic.sweep(tmp_path, {"n": [0.5, 1.0]})
    ds = chaints.open_study(nc)
    assert ds.opening.dims == () and ds.n.dims == ("n",)
    promoted = chaints.open_study(nc, promote=["opening", "length"])
    assert promoted.fall_ratio.dims == ("opening", "length", "n")  # in the order given
    with pytest.raises(InputError, match=r"promote: 'n' is not a scalar parameter .*opening"):
        chaints.open_study(nc, promote=["n"])
    with pytest.raises(InputError, match="promote: 'nope' is not a scalar parameter"):
        chaints.open_study(nc, promote="nope")


@pytest.mark.parametrize("engine", ["h5netcdf", "netcdf4"])
def test_open_case_named_dimensions(tmp_path, engine):
    path = tmp_path / "one.h5"
    m = synthetic.case_file(path)
    tree = chaints.open_case(path, engine=engine)
    dims = {str(d) for node in tree.subtree for d in node.dataset.dims}
    assert dims == {"t", "node", "element", "component"}
    tip = tree["tip"].dataset["position"]
    assert tip.dims == ("t", "component")
    np.testing.assert_array_equal(tree["t"].values, m.time)
    # bit for bit the value written (the motion's array over the frames: numpy < 2 may round
    # a scalar evaluation at t = 0.3 otherwise)
    (k,) = np.flatnonzero(m.time == 0.3)
    assert tip.sel(t=0.3, component="y").item() == m.tip_y(m.time)[k]
