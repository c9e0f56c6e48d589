"""Fit files and tracks (calibration.spec), the model at the film's times (calibration.track) and
the uncertainties (chaints.calibration.uncertainty): no PETSc."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.optimize import curve_fit

from chaints.calibration.spec import FitFile, Parameter, load_fit, read_track, write_track
from chaints.calibration.track import Track, residuals, tip_at
from chaints.calibration.uncertainty import correlation, covariance, reduced_chi2
from chaints.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
GOOD = {
    "base": {"n_elements": 30, "opening": 0.045},
    "track": "track.csv",
    "fit": {
        "c_d": {"min": 1.0e-5, "max": 1.0e-3, "log": True},
        "t_offset": {"min": -0.005, "max": 0.005},
    },
    "window": [0.0, 0.1],
    "sigma": 1.58e-3,
}


@pytest.fixture
def folder(tmp_path):
    t = np.arange(401) / 2000.0
    write_track(tmp_path / "track.csv", Track(t=t, y=-4.9 * t**2, x=0.045 + 0 * t), "a test")
    return tmp_path


def fit_file(folder, **changes):
    data = {**GOOD, **changes}
    data = {k: v for k, v in data.items() if v is not None}
    path = folder / "fit.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_the_demo_fit_file():
    spec = load_fit(ROOT / "studies" / "fit_synthetic.yaml")
    assert spec.names == ("c_d", "c_c", "t_offset")
    assert spec.parameters[0] == Parameter("c_d", 1e-5, 1e-3, True)
    assert len(spec.track) == 1201 and spec.track.components == ("y", "x")
    assert spec.window == (0.0, 0.6) and spec.sigma == 1.58e-3 and spec.scale == 1.58e-3
    # frames reach the window's end for the earliest release the bounds allow, one frame on
    assert spec.base.t_end == pytest.approx(0.6 + 0.005 + 1 / 2000)
    assert spec.base.stop_after_fall is None and spec.base.n_elements == 30
    assert spec.design_n == 12 and spec.design_seed == 0
    assert spec.output == ROOT / "studies" / "fit_synthetic"
    case = spec.case({"c_d": 3e-4, "c_c": 1e-3, "t_offset": 0.001})
    assert (case.c_d, case.c_c, case.opening) == (3e-4, 1e-3, 0.045)
    assert spec.offset({"t_offset": 0.001}) == 0.001


def test_parameter_maps_its_bounds_onto_the_unit_interval():
    lin, log = Parameter("n", 0.0, 1.0), Parameter("c_d", 1e-5, 1e-3, log=True)
    assert (lin.value(0.0), lin.value(0.25), lin.value(1.0)) == (0.0, 0.25, 1.0)
    assert log.value(0.0) == pytest.approx(1e-5) and log.value(1.0) == pytest.approx(1e-3)
    assert log.value(0.5) == pytest.approx(1e-4)  # the geometric mean
    for p in (lin, log):
        for u in (0.1, 0.5, 0.9):
            assert p.unit(p.value(u)) == pytest.approx(u)
            h = 1e-6
            fd = (p.value(u + h) - p.value(u - h)) / (2 * h)
            assert p.derivative(p.value(u)) == pytest.approx(fd, rel=1e-6)


def test_fixed_offset_and_default_window(folder):
    data = {k: v for k, v in GOOD.items() if k != "window"}
    spec = FitFile.parse(
        {**data, "fit": {"c_d": GOOD["fit"]["c_d"]}, "t_offset": 0.003}, base_dir=folder
    ).spec()
    assert spec.window == (0.0, 0.2) and len(spec.track) == 401
    assert spec.offset(spec.values([0.5])) == 0.003
    assert spec.base.t_end == pytest.approx(0.2 - 0.003 + 1 / 2000)


def test_track_csv_with_comments_and_extra_columns(tmp_path):
    p = tmp_path / "t.csv"
    p.write_text(
        "# tracker export\nframe, t, x, y\n0, 0.0, 0.045, 0.0\n\n1, 0.0005, 0.045, -1e-6\n"
    )
    tr = read_track(p)
    assert list(tr.t) == [0.0, 0.0005] and list(tr.y) == [0.0, -1e-6] and list(tr.x) == [0.045] * 2


def test_write_track_round_trips(tmp_path):
    t = np.arange(5) / 2000.0
    tr = Track(t=t, y=np.sin(t) - 0.1, x=None)
    back = read_track(write_track(tmp_path / "a.csv", tr, "line one\nline two"))
    np.testing.assert_allclose(back.y, tr.y, rtol=1e-9) and back.x is None
    assert (tmp_path / "a.csv").read_text().startswith("# line one\n# line two\nt,y\n")


@pytest.mark.parametrize(
    "csv, message",
    [
        ("t,z\n0,1\n0.1,2\n", "no column 'y' in the header ['t', 'z']"),
        ("t,y\n0,1\n0.1,oops\n", "row 3, column y: value 'oops' is not a number"),
        ("t,y\n0,1\n0.1\n", "row 3, column y: value '' is not a number"),
        ("t,y\n0,1\n0.1,nan\n", "row 3, column y: value 'nan' is not finite"),
        ("t,y\n0,1\n0.2,1\n0.1,1\n", "row 4: t = 0.1 s after 0.2 s: times must increase"),
        ("t,y\n0,1\n", "1 data row(s): a track needs at least 2 frames"),
        ("# nothing\n", "empty: needs a header row naming t and y"),
    ],
)
def test_bad_tracks(tmp_path, csv, message):
    (tmp_path / "track.csv").write_text(csv)
    with pytest.raises(InputError) as err:
        FitFile.parse(GOOD, base_dir=tmp_path, source="f.yaml").spec()
    text = str(err.value)
    where = f"f.yaml: key 'track': {tmp_path / 'track.csv'}: "
    assert text.startswith(where) and message in text, text


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"sigmas": 1}, "key 'sigmas': unknown key (value 1); allowed keys: title, base, output,"),
        ({"fit": None}, "missing 'fit': a fit file needs track (the CSV) and fit"),
        ({"track": 3}, "key 'track': value 3 is not allowed: must be a CSV file's path"),
        ({"track": "nope.csv"}, "key 'track': "),
        (
            {"fit": {"n_elements": {"min": 10, "max": 40}}},
            "key 'fit.n_elements': not a real-valued",
        ),
        ({"fit": {"axial_law": {"min": 0, "max": 1}}}, "key 'fit.axial_law': not a real-valued"),
        (
            {"fit": {"cd": {"min": 0, "max": 1}}},
            "key 'fit.cd': unknown key (value {'min': 0, 'max': 1}); allowed keys: length, mass,",
        ),
        (
            {"fit": {"n": {"min": 0.5, "max": 0.5}}},
            "key 'fit.n': value {'min': 0.5, 'max': 0.5} is not allowed: needs min < max",
        ),
        ({"fit": {"c_d": {"min": 0, "max": 1e-3, "log": True}}}, "log: true needs min > 0"),
        ({"fit": {"n": {"min": 0}}}, "key 'fit.n': value {'min': 0} is not allowed: missing 'max'"),
        (
            {"fit": {"n": {"min": 0, "max": 1.5}}},
            "key 'fit.n.max': value 1.5 is not allowed: it gives an invalid case: "
            "key 'n': value 1.5 is not allowed: must be <= 1",
        ),
        (
            {"fit": {"n": [0, 1]}},
            "key 'fit.n': value [0, 1] is not allowed: must be a mapping with keys min, max, log",
        ),
        ({"fit": {}}, "key 'fit': value {} is not allowed: must map parameters"),
        (
            {"t_offset": 0.001},
            "key 't_offset': value 0.001 is not allowed: it is fitted too (fit: t_offset): "
            "give it either as a fixed value",
        ),
        (
            {"window": [0.1, 0.05]},
            "key 'window': value [0.1, 0.05] is not allowed: must be [start, end]",
        ),
        (
            {"window": [0.3, 0.4]},
            "key 'window': value [0.3, 0.4] is not allowed: it holds 0 frame(s) of the track "
            "(0 to 0.2 s)",
        ),
        ({"sigma": -1}, "key 'sigma': value -1 is not allowed: must be > 0"),
        ({"design": {"n": 0}}, "key 'design.n': value 0 is not allowed: must be >= 1"),
        (
            {"design": {"size": 4}},
            "key 'design.size': unknown key (value 4); allowed keys: n, seed",
        ),
        ({"base": {"opening": 2.0}}, "key 'base.opening': value 2.0 is not allowed"),
        ({"base": "missing.yaml"}, "key 'base': "),
    ],
)
def test_bad_fit_files(folder, changes, message):
    path = fit_file(folder, **changes)
    with pytest.raises(InputError) as err:
        load_fit(path)
    text = str(err.value)
    assert "\n" not in text and text.startswith(f"{path}: "), text
    assert message in text, text


def test_tip_at_is_exact_for_cubic_motion():
    """Hermite interpolation of positions and velocities reproduces a cubic exactly."""
    ft = np.linspace(0.0, 0.1, 11)

    def pos(t):
        return np.column_stack([0.045 + 0.3 * t**3, -4.9 * t**2 + 2 * t**3])

    def vel(t):
        return np.column_stack([0.9 * t**2, -9.8 * t + 6 * t**2])

    t = np.array([-0.01, 0.0, 0.0123, 0.05, 0.0999, 0.1, 0.11])
    got = tip_at(t, ft, pos(ft), vel(ft))
    np.testing.assert_allclose(got[1:-1], pos(t[1:-1]), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(got[0], pos(ft)[0])  # before the release: at rest
    assert np.isnan(got[-1]).all()  # after the run's end


def test_residuals_shift_by_the_offset_and_stack_y_then_x():
    ft = np.linspace(0.0, 0.2, 201)
    p = np.column_stack([0.045 + 0 * ft, -4.9 * ft**2])
    v = np.column_stack([0 * ft, -9.8 * ft])
    film_t = np.arange(0.0, 0.15, 0.01)
    # a film whose release is at film time 0.004 s
    film = Track(t=film_t, y=-4.9 * np.clip(film_t - 0.004, 0, None) ** 2, x=0.045 + 0 * film_t)
    r = residuals(film, ft, p, v, t_offset=0.004, scale=1e-3)
    assert r.shape == (2 * len(film_t),)
    np.testing.assert_allclose(r, 0.0, atol=1e-12)
    r0 = residuals(film, ft, p, v, t_offset=0.0, scale=1e-3)
    expect = (-4.9 * film_t**2 - film.y) / 1e-3
    np.testing.assert_allclose(r0[: len(film_t)], expect, atol=1e-9)
    np.testing.assert_allclose(r0[len(film_t) :], 0.0, atol=1e-12)


def test_covariance_of_a_straight_line_fit_matches_curve_fit():
    rng = np.random.default_rng(3)
    t = np.linspace(0, 1, 40)
    y = 0.3 + 2.0 * t + rng.normal(0, 0.05, t.size)
    popt, pcov = curve_fit(lambda t, a, b: a + b * t, t, y)
    jac = np.column_stack([np.ones_like(t), t])
    r = popt[0] + popt[1] * t - y
    np.testing.assert_allclose(covariance(jac, r, absolute=False), pcov, rtol=1e-6)
    # with residuals in units of the known noise: (J^T J)^-1 of the scaled Jacobian
    absolute = covariance(jac / 0.05, r / 0.05, absolute=True)
    np.testing.assert_allclose(absolute, np.linalg.inv(jac.T @ jac) * 0.05**2, rtol=1e-10)
    corr = correlation(absolute)
    assert corr[0, 0] == corr[1, 1] == 1.0 and -1 < corr[0, 1] < 0
    assert reduced_chi2(r / 0.05, 2) == pytest.approx(float(r @ r) / 0.05**2 / 38)


def test_a_parameter_the_data_does_not_fix_has_infinite_variance():
    t = np.linspace(0, 1, 10)
    jac = np.column_stack([np.ones_like(t), t, np.zeros_like(t)])
    cov = covariance(jac, np.zeros(10), absolute=True)
    assert np.isinf(cov[2, 2]) and np.isfinite(cov[:2, :2]).all()
    np.testing.assert_allclose(cov[:2, :2], np.linalg.inv(jac[:, :2].T @ jac[:, :2]))
    corr = correlation(cov)
    assert math.isnan(corr[2, 2]) and math.isnan(corr[0, 2]) and corr[0, 0] == 1.0
