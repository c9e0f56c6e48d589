"""chaints fit: known parameters recovered from synthetic films, the same fit on 1 and 2 ranks,
failed runs inside a fit, the report (CF) and the command line."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import yaml

import chaints
from chaints.calibration.fit import FAILED_MISS, evaluate, run_fit, synthetic_track
from chaints.calibration.spec import FitFile, load_fit, read_track
from chaints.schema.quantities import PARAMETERS
from chaints.store import casefile

from _sweeputil import assert_cf_clean
from _sweeputil import chaints as cli

pytestmark = pytest.mark.petsc
ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
#: what the two synthetic films of studies/ were made from (their CSV headers say so too)
TRUTH = {
    "fit_synthetic": {"c_d": 2e-4, "c_c": 0.789e-3, "t_offset": 0.002, "n": 1.0},
    "fit_synthetic_n05": {"c_d": 2e-4, "n": 0.5, "t_offset": 0.002},
}


@pytest.fixture(scope="module")
def one_rank(tmp_path_factory):
    out = tmp_path_factory.mktemp("fit1")
    r = cli("fit", STUDIES / "fit_synthetic.yaml", "-o", out, "--json")
    assert r.returncode == 0, r.stderr
    return out, json.loads(r.stdout)


def assert_recovered(summary: dict, truth: dict) -> None:
    """Every fitted parameter within 2 sigma of the truth, sigma a tight bound (< 2 % of it)."""
    for name, value in summary["parameters"].items():
        s = summary["sigma"][name]
        assert abs(value - truth[name]) < 2 * s, (name, value, truth[name], s)
        assert 0 < s < 0.02 * abs(truth[name]), (name, s)
    # the residuals are the film's noise: reduced chi2 about 1 (2400 residuals: +-0.06)
    assert 0.85 < summary["chi2_reduced"] < 1.15, summary


@pytest.mark.parametrize("name", sorted(TRUTH))
def test_the_synthetic_films_are_what_their_headers_say(name):
    """Regenerating each track from its recorded call gives the committed CSV."""
    truth = TRUTH[name]
    film = read_track(STUDIES / f"{name}_track.csv")
    case = chaints.Case(n_elements=30, opening=0.045, c_d=2e-4, n=truth["n"], t_end=0.61)
    again = synthetic_track(case, np.arange(1201) / 2000.0, sigma=1.58e-3, seed=1, t_offset=0.002)
    np.testing.assert_array_equal(film.t, again.t)
    np.testing.assert_allclose(film.y, again.y, rtol=0, atol=1e-8)
    np.testing.assert_allclose(film.x, again.x, rtol=0, atol=1e-8)


@pytest.mark.slow
def test_viscous_film_recovers_c_d_c_c_and_the_release_time(one_rank):
    out, summary = one_rank
    assert summary["status"].startswith("CONVERGED_") and summary["converged"], summary
    assert summary["tao_type"] == "pounders"
    # no warning; at most the note that the best cost had stopped improving
    assert all(n.startswith("stopped at TAO iteration ") for n in summary["notes"]), summary
    assert_recovered(summary, TRUTH["fit_synthetic"])
    assert set(summary["correlation"]) == {"c_d", "c_c", "t_offset"}
    assert summary["correlation"]["c_d"]["c_d"] == 1.0
    # the best-fit case file is a complete case with the fitted values
    best = casefile.read_summary(out / "best.h5")
    assert best["status"] == "ok"
    assert best["params"]["c_d"] == summary["parameters"]["c_d"]
    assert best["params"]["c_c"] == summary["parameters"]["c_c"]


@pytest.mark.slow
def test_report_holds_every_run_and_is_cf(one_rank, tmp_path):
    out, summary = one_rank
    ds = xr.open_dataset(out / "fit.nc")
    assert ds.sizes["evaluation"] == summary["evaluations"] and ds.sizes["t"] == 1201
    assert list(ds.parameter_name.values) == ["c_d", "c_c", "t_offset"]
    assert (ds.stage.values[:12] == "design").all() and "tao" in ds.stage.values
    # the jacobian stage is the last: the solution and two steps per parameter
    assert list(ds.stage.values[-7:]) == ["jacobian"] * 7
    best = int(ds.attrs["best_evaluation"])
    assert float(ds.c_d_fit) == float(ds.c_d[best]) == summary["parameters"]["c_d"]
    assert float(ds.cost[best]) == summary["cost"] == ds.attrs["best_cost"]
    assert float(ds.c_c_sigma) == summary["sigma"]["c_c"]
    assert ds.c_d_fit.attrs["valid_min"] == 1e-5
    assert ds.c_d_fit.attrs["units"] == PARAMETERS["c_d"][0]
    # model = film + residual, and the residuals are one pixel of noise
    np.testing.assert_allclose(ds.model_y - ds.track_y, ds.residual_y, atol=1e-15)
    assert float(np.std(ds.residual_y)) == pytest.approx(1.58e-3, rel=0.1)
    cov = ds.covariance.values
    np.testing.assert_allclose(
        np.sqrt(np.diag(cov)), [summary["sigma"][n] for n in ds.parameter_name.values]
    )
    np.testing.assert_allclose(cov, cov.T, rtol=1e-12)
    assert ds.jacobian_y.dims == ("parameter", "t")
    assert ds.attrs["fit_status"] == summary["status"]
    ds.close()
    assert_cf_clean(out / "fit.nc", tmp_path)


@pytest.mark.mpi
@pytest.mark.slow
def test_two_ranks_give_the_same_fit(one_rank, mpiexec_exe, tmp_path):
    out1, s1 = one_rank
    r = cli("fit", STUDIES / "fit_synthetic.yaml", "-o", tmp_path, "--json", ranks=2)
    assert r.returncode == 0, r.stderr
    s2 = json.loads(r.stdout)
    for key in ("wall", "report", "case_file"):
        s1.pop(key), s2.pop(key)
    assert s1 == s2
    a, b = xr.open_dataset(out1 / "fit.nc"), xr.open_dataset(tmp_path / "fit.nc")
    for name in ("u", "cost", "status", "stage", "c_d", "covariance", "jacobian_y", "model_y"):
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    a.close(), b.close()


@pytest.mark.slow
def test_film_with_n_below_one_recovers_c_d_n_and_the_release_time(tmp_path):
    res = run_fit(STUDIES / "fit_synthetic_n05.yaml", output=tmp_path, progress=False)
    assert res.converged, res
    assert_recovered(res.summary(), TRUTH["fit_synthetic_n05"])
    # c_d and n trade off: the data see their product more than each
    assert res.correlation["c_d"]["n"] < -0.5


def test_a_failed_run_costs_the_failed_miss_and_keeps_its_reason():
    spec = load_fit(STUDIES / "fit_synthetic.yaml")
    spec = dataclasses.replace(spec, base=spec.base.replace(max_steps=20))
    ev = evaluate(spec, np.array([0.5, 0.5, 0.5]), index=3, stage="tao")
    assert ev.status == "failed" and ev.reason.startswith("max_steps 20 reached at t = ")
    m = 2 * 1201
    np.testing.assert_array_equal(ev.residual, np.full(m, FAILED_MISS / 1.58e-3))
    assert ev.cost == pytest.approx(0.5 * m * (FAILED_MISS / 1.58e-3) ** 2)


@pytest.mark.slow
def test_a_fit_goes_on_past_invalid_and_failed_runs(tmp_path):
    """Half of this box is no valid chain (gap >= length / NE): those runs fail, with their
    reason in the report, and the fit still ends at a valid optimum."""
    t = np.arange(101) / 2000.0
    film = synthetic_track(chaints.Case(n_elements=30, gap=2e-3, t_end=0.06), t, sigma=1e-3)
    chaints.calibration.spec.write_track(tmp_path / "track.csv", film)
    spec = FitFile.parse(
        {
            "base": {"n_elements": 30},
            "track": "track.csv",
            "fit": {"gap": {"min": 1e-4, "max": 0.045}, "length": {"min": 1.0, "max": 1.6}},
            "sigma": 1e-3,
            "design": {"n": 8, "seed": 2},
        },
        base_dir=tmp_path,
    ).spec()
    res = run_fit(
        spec, output=tmp_path / "out", petsc_args=["-tao_max_funcs", "25"], progress=False
    )
    ds = xr.open_dataset(res.report)
    failed = ds.status.values == "failed"
    assert failed.any() and (~failed).any()
    assert res.failed == int(failed.sum()) == ds.attrs["failed_evaluations"]
    for reason in ds.reason.values[failed]:
        assert reason.startswith("invalid case: Case.replace: key 'gap': value ") and "l0" in reason
    assert (ds.cost.values[failed] == 0.5 * 2 * 101 * (FAILED_MISS / 1e-3) ** 2).all()
    design = ds.stage.values == "design"
    assert res.cost <= ds.cost.values[design & ~failed].min()
    assert res.parameters["gap"] < res.parameters["length"] / 30
    ds.close()


@pytest.mark.slow
def test_tao_type_from_the_command_line(tmp_path):
    """-tao_type brgn: forward differences for its Jacobian (their runs on other ranks)."""
    r = cli("fit", STUDIES / "fit_synthetic.yaml", "-o", tmp_path, "--json", "-tao_type", "brgn")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["tao_type"] == "brgn" and s["status"].startswith("CONVERGED_"), s
    assert_recovered(s, TRUTH["fit_synthetic"])
    stages = xr.open_dataset(tmp_path / "fit.nc").stage.values
    assert (stages == "derivative").sum() >= 3


@pytest.mark.mpi
@pytest.mark.slow
def test_bad_fit_file_exits_2_with_one_line_naming_the_key(tmp_path):
    data = yaml.safe_load((STUDIES / "fit_synthetic.yaml").read_text())
    data["track"] = str(STUDIES / data["track"])
    data["fit"]["c_c"] = {"min": 3e-3, "max": 1e-4}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    for ranks in (None, 2):
        r = cli("fit", path, ranks=ranks)
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert lines == [
            f"chaints: error: {path}: key 'fit.c_c': value {{'min': 0.003, 'max': 0.0001}} is "
            "not allowed: needs min < max"
        ], r.stderr
