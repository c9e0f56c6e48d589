"""The case file is netCDF-4: named dimensions for netCDF-C, h5netcdf and xarray (no PETSc)."""

from __future__ import annotations

import math

import h5py
import netCDF4
import numpy as np
import pytest
import xarray as xr

from chaints.schema.case import Case
from chaints.schema.quantities import METRICS, PARAMETERS
from chaints.store import casefile

NE, FPS, FRAMES = 6, 400.0, 9


def write(path, **kw):
    case = Case(n_elements=NE, fps=FPS, opening=0.1)
    t = np.arange(FRAMES) / FPS
    rng = np.random.default_rng(1)
    arrays = {
        name: rng.normal(
            size=tuple(
                {"t": FRAMES, "node": NE + 1, "element": NE, "component": 2}[d] for d in dims
            )
        )
        for name, (_, _, dims) in casefile.DATASETS.items()
    }
    arrays["t"] = t
    metrics = {k: float(i) for i, k in enumerate(METRICS)}
    metrics["t_rebound_apex"] = math.nan
    casefile.write(
        path,
        params=case.resolved(),
        arrays=kw.get("arrays", arrays),
        metrics=metrics,
        solver={"steps": 12, "ts_type": "bdf", "t_reached": 0.02},
        status="ok",
        reason="",
        extra_attrs={"case_hash": "abc", "sweep_index": [0, 1]},
        effective=case.model_params(),
        notes=["the rebound apex was not reached"],
    )
    return case, arrays, metrics


@pytest.mark.parametrize("engine", ["h5netcdf", "netcdf4"])
def test_every_array_has_named_dimensions_and_coordinates(tmp_path, engine):
    path = tmp_path / "c.h5"
    _, arrays, _ = write(path)
    tree = xr.open_datatree(path, engine=engine)
    root = tree.to_dataset()
    assert dict(root.sizes) == {"t": FRAMES, "node": NE + 1, "element": NE, "component": 2}
    assert list(root.component.values) == ["x", "y"] and list(root.node.values) == list(range(7))
    assert root.t.attrs["units"] == "s" and "axis" not in root.t.attrs
    np.testing.assert_array_equal(root.t.values, np.arange(FRAMES) / FPS)  # exactly k / fps
    for name, (units, long_name, dims) in casefile.DATASETS.items():
        if name == "t":
            continue
        group, var = name.split("/")
        da = tree[group][var]
        assert da.dims == dims and not any(d.startswith("phony") for d in da.dims), name
        assert da.attrs["units"] == units and da.attrs["long_name"] == long_name
        np.testing.assert_array_equal(da.values, arrays[name])
    tip = tree["tip"]["position"].sel(t=4 / FPS, component="y")
    assert float(tip) == arrays["tip/position"][4, 1]
    assert root.attrs["Conventions"] == "CF-1.10" and root.attrs["layout_version"] == 2
    assert root.attrs["history"] and root.attrs["source"].startswith("chaints")


@pytest.mark.parametrize("engine", ["h5netcdf", "netcdf4"])
def test_metrics_and_parameters_are_scalar_variables_with_units(tmp_path, engine):
    path = tmp_path / "c.h5"
    case, _, metrics = write(path)
    tree = xr.open_datatree(path, engine=engine)
    m = tree["metrics"].to_dataset()
    for k, (units, long_name) in METRICS.items():
        assert m[k].dims == () and m[k].attrs == {"units": units, "long_name": long_name}
    assert float(m.t_fall) == metrics["t_fall"] and math.isnan(float(m.t_rebound_apex))
    assert m.attrs["notes"] == "the rebound apex was not reached"
    p = tree["parameters"].to_dataset()
    assert float(p.opening) == 0.1 and p.opening.attrs["units"] == PARAMETERS["opening"][0]
    assert str(p.axial_law.values) == case.axial_law and str(p.max_wall.values) == "none"
    assert float(tree["model"]["omega_ref"]) == case.model_params()["omega_ref"]


def test_netcdf_c_sees_the_dimensions(tmp_path):
    path = tmp_path / "c.h5"
    write(path)
    with netCDF4.Dataset(path) as nc:
        assert list(nc.dimensions) == ["t", "node", "element", "component"]
        assert nc["nodes"]["position"].dimensions == ("t", "node", "component")
        assert nc["elements"]["tension"].dimensions == ("t", "element")
        assert nc["metrics"]["t_fall"].dimensions == ()


def test_summary_round_trip(tmp_path):
    path = tmp_path / "c.h5"
    case, arrays, metrics = write(path)
    s = casefile.complete_summary(path)
    assert s["params"] == {k: v for k, v in case.resolved().items() if k in PARAMETERS}
    assert s["metrics"].keys() == metrics.keys()
    assert all(s["metrics"][k] == v or math.isnan(v) for k, v in metrics.items())
    assert s["solver"] == {"steps": 12, "ts_type": "bdf", "t_reached": 0.02}
    assert s["notes"] == ["the rebound apex was not reached"] and s["status"] == "ok"
    assert s["attrs"]["case_hash"] == "abc" and s["attrs"]["sweep_index"] == "[0, 1]"
    got = casefile.read_arrays(path, ["t", "wave/front", "nodes/position"])
    np.testing.assert_array_equal(got["nodes/position"], arrays["nodes/position"])


def test_a_failed_case_without_trajectories(tmp_path):
    path = tmp_path / "f.h5"
    write(path, arrays={})
    assert casefile.read_arrays(path) == {}
    tree = xr.open_datatree(path, engine="h5netcdf")
    assert "nodes" not in tree.children and float(tree["metrics"]["t_fall"]) == 0.0


def test_layout_1_files_are_still_read(tmp_path):
    """chaints 0.1.0 wrote plain HDF5: parameters and metrics as attributes."""
    path = tmp_path / "old.h5"
    with h5py.File(path, "w") as h5:
        h5.attrs.update({"layout_version": 1, "n_elements": 10, "opening": 0.045, "status": "ok"})
        h5.attrs.update({"reason": "", "stop_after_fall": "none", "complete": 1})
        h5["time"] = np.arange(3) / 500
        mg = h5.create_group("metrics")
        mg.attrs.update({"t_fall": 0.5, "units": '{"t_fall": "s"}'})
        h5.create_group("solver").attrs["steps"] = 7
    s = casefile.complete_summary(path)
    assert s["params"] == {"n_elements": 10, "opening": 0.045, "stop_after_fall": None}
    assert s["metrics"] == {"t_fall": 0.5} and s["solver"] == {"steps": 7}
    assert s["notes"] == []
    np.testing.assert_array_equal(casefile.read_arrays(path, ["t"])["t"], np.arange(3) / 500)
