"""A small robustness sample from the parameter box (studies/robustness.yaml in little):
every case ends ok, per element and with reference_elements, under mpiexec -n 2."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from chaints.schema.box import BOX, outside_box
from chaints.schema.study import load_study

from _sweeputil import chaints, write_study

#: coarse chains that stop just after the fall: the whip and its lock are in every run
BASE = {"t_end": 1.0, "stop_after_fall": 0.005, "fps": 100}
#: the box's keys of studies/robustness.yaml over the whole box, but NE <= 40 and eps >=
#: 3e-4, which keep the Coulomb-like corner (n = 0) to seconds
KEYS = ("opening", "n", "eps", "gap", "c_c", "c_d", "k_d", "k_c")
LOG = {"eps", "gap", "c_c", "c_d", "k_d", "k_c", "n_elements", "opening"}


def box_range(key: str, **limits: float) -> dict:
    b = BOX[key]
    lo, hi = limits.get("low", b.low), limits.get("high", b.high)
    if key == "opening":
        lo, hi = lo * 1.512, hi * 1.512
    if key == "gap":  # the box is in l0: up to its high end at the sample's finest NE, 40
        lo, hi = 1e-5, hi * 1.512 / 40  # log: the smallest play sampled (0 is in the box too)
    return {"min": lo, "max": hi, "log": key in LOG}


def ranges(rescaled: bool) -> dict:
    out = {"n_elements": box_range("n_elements", high=40)}
    for key in KEYS:
        out[key] = box_range(key, low=3e-4) if key == "eps" else box_range(key)
    if rescaled:  # given for the paper's chain: per element inside the box for NE 6-40
        s_lo, s_hi = 6 / 100, 40 / 100
        out["k_c"] = {"min": BOX["k_c"].low / s_lo, "max": BOX["k_c"].high / s_hi, "log": True}
        out["c_c"] = {"min": BOX["c_c"].low / s_lo, "max": BOX["c_c"].high / s_hi, "log": True}
        # play per l0 does not change with the rescaling: l0 of the reference chain
        out["gap"] = {"min": 1e-6, "max": BOX["gap"].high * 1.512 / 100, "log": True}
    return out


@pytest.mark.mpi
@pytest.mark.petsc
@pytest.mark.parametrize("rescaled", [False, True], ids=["per-element", "reference_elements"])
@pytest.mark.slow
def test_every_case_of_a_small_box_sample_ends_ok(tmp_path, rescaled):
    # v_ref per element is v_ref NE_ref / NE: 0.4 m/s given is 1 to 6.7 m/s at NE 40 to 6
    base = {**BASE, **({"reference_elements": 100, "v_ref": 0.4} if rescaled else {})}
    data = {
        "base": base,
        "sample": {"method": "lhs", "n": 6, "seed": 15, "ranges": ranges(rescaled)},
    }
    path = write_study(tmp_path, "box", data)
    study = load_study(path)
    assert all(outside_box(sc.case) == [] for sc in study.cases)  # the sample is in the box
    r = chaints("sweep", path, ranks=2)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "warning" not in r.stderr
    ds = xr.open_dataset(tmp_path / "box" / "box.nc").load()
    assert ds.sizes["case"] == 6
    assert list(ds.status.values) == ["ok"] * 6, list(ds.reason.values)
    assert np.isfinite(ds.t_fall.values).all()  # each reached the fall
