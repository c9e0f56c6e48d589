"""Sampled study designs (``sample:``): sizes, bounds, log and integer ranges, seeds, each
method's space filling, bad sample specs (one line naming the key), the zip-like expansion,
its dataset and figures (synthetic case files), and one real sweep under mpiexec -n 2."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import xarray as xr
from scipy.stats import qmc

from chaints.errors import InputError
from chaints.schema.quantities import PARAMETERS
from chaints.schema.study import StudyFile, from_definition, load_study, sample_values
from chaints.store.dataset import build, merge
from chaints.store.folder import case_attrs, case_path, read_study, write_study_file
from chaints.store.status import study_status

import synthetic
from _sweeputil import chaints, write_study

RANGES = {
    "opening": {"min": 0.01, "max": 0.5},
    "n": {"min": 0.0, "max": 1.0},
    "c_d": {"min": 1.0e-5, "max": 1.0e-3, "log": True},
    "n_elements": {"min": 8, "max": 200, "log": True},
}
FLOATS = ("opening", "n", "c_d")
METHODS = ("lhs", "sobol", "halton", "random")


def sampled(method="lhs", n=64, seed=1, ranges=None, base=None, **extra):
    spec = {"method": method, "n": n, "seed": seed, "ranges": ranges or RANGES, **extra}
    return StudyFile.parse({"base": base or {"n_elements": 40}, "sample": spec}).expand()


def unit(study, key) -> np.ndarray:
    """A float key's values mapped back onto [0, 1) (linearly, or in log)."""
    r = study.sample["ranges"][key]
    x, lo, hi = np.array(study.sweep[key]), r["min"], r["max"]
    if r["log"]:
        x, lo, hi = np.log(x), math.log(lo), math.log(hi)
    return (x - lo) / (hi - lo)


@pytest.mark.parametrize("method", METHODS)
def test_sizes_bounds_and_types(method):
    s = sampled(method)
    assert len(s.cases) == 64 and list(s.sweep) == list(RANGES)
    for key, r in RANGES.items():
        v = s.sweep[key]
        assert len(v) == 64 and min(v) >= r["min"] and max(v) <= r["max"], key
        assert all(type(x) is (int if key == "n_elements" else float) for x in v), key
    for sc in s.cases:  # each case has its point's values
        assert sc.coords == {k: s.sweep[k][sc.index] for k in RANGES}
        assert sc.case.n_elements == sc.coords["n_elements"] and sc.case.c_d == sc.coords["c_d"]


def test_log_range_is_uniform_in_log():
    s = sampled("random", n=4000, ranges={"c_d": RANGES["c_d"]})
    below = np.mean(np.array(s.sweep["c_d"]) < 1e-4)  # the geometric mean of the range
    assert abs(below - 0.5) < 0.05  # linear in c_d would put 9 % below it
    lhs = sampled("lhs", ranges={"c_d": RANGES["c_d"]})  # one point per decile of log c_d
    assert sorted(np.floor(unit(lhs, "c_d") * 64).astype(int)) == list(range(64))


def test_integer_keys_round_with_even_ends():
    s = sampled("random", n=4000, ranges={"n_elements": {"min": 8, "max": 11}, "n": RANGES["n"]})
    counts = np.bincount(s.sweep["n_elements"], minlength=12)[8:]
    assert counts.sum() == 4000 and (abs(counts - 1000) < 100).all()  # ends as likely: 1/4 each
    log = sampled("lhs", n=64).sweep["n_elements"]
    assert min(log) >= 8 and max(log) <= 200
    assert np.mean(np.array(log) < 40) == pytest.approx(0.5, abs=0.05)  # 40 = sqrt(8 * 200)


@pytest.mark.parametrize("method", METHODS)
def test_seed_reproducible_bitwise_and_seeds_differ(method):
    a, b, c = sampled(method, seed=7), sampled(method, seed=7), sampled(method, seed=8)
    for key in RANGES:
        assert np.array(a.sweep[key]).tobytes() == np.array(b.sweep[key]).tobytes()
    assert [x.hash for x in a.cases] == [x.hash for x in b.cases]
    assert a.sweep["opening"] != c.sweep["opening"]


def test_unscrambled_sequences_ignore_the_seed():
    a = sampled("sobol", seed=1, scramble=False)
    assert a.sweep == sampled("sobol", seed=2, scramble=False).sweep
    assert a.cases[0].coords["opening"] == 0.01  # Sobol's first point: the origin


@pytest.mark.parametrize("scramble", [True, False])
def test_lhs_one_point_per_stratum_in_every_dimension(scramble):
    s = sampled("lhs", n=64, scramble=scramble)
    for key in FLOATS:
        assert sorted(np.floor(unit(s, key) * 64).astype(int)) == list(range(64)), key
    rnd = sampled("random", n=64)
    assert len(set(np.floor(unit(rnd, "opening") * 64).astype(int))) < 64  # random does not


@pytest.mark.parametrize("method", ["sobol", "halton"])
def test_low_discrepancy_below_random(method):
    def disc(s):
        return qmc.discrepancy(np.column_stack([unit(s, k) for k in FLOATS]))

    randoms = [disc(sampled("random", n=64, seed=seed)) for seed in range(5)]
    assert disc(sampled(method, n=64)) < 0.5 * min(randoms)


def test_zip_like_expansion_and_definition():
    s = sampled("halton", n=10)
    assert s.dims == ("case",) and s.shape == (10,) and s.combine == "zip"
    assert [sc.sweep_index for sc in s.cases] == [(i,) for i in range(10)]
    assert s.sample == {
        "method": "halton",
        "n": 10,
        "seed": 1,
        "scramble": True,
        "ranges": {k: {"log": False, **r} for k, r in RANGES.items()},
    }
    defn = json.loads(s.definition_json())
    assert [k for k, _ in defn["sample"]["ranges"]] == list(RANGES)  # the columns' order
    again = from_definition(defn, output=s.output)
    assert [c.hash for c in again.cases] == [c.hash for c in s.cases]
    assert again.sample == s.sample and again.dims == ("case",)
    assert sample_values(again.sample) == s.sweep  # the stored spec redraws the stored cases


def test_rounding_to_equal_cases_is_an_error():
    with pytest.raises(InputError, match="sample: case n_elements=9 is not allowed: it repeats"):
        sampled("lhs", n=8, ranges={"n_elements": {"min": 8, "max": 10}})
    # equal integers are fine while another key differs
    s = sampled("lhs", n=8, ranges={"n_elements": {"min": 8, "max": 10}, "n": RANGES["n"]})
    assert len(set(s.sweep["n_elements"])) < 8 and len({c.hash for c in s.cases}) == 8


SPEC = "sample: {method: lhs, n: 4, seed: 1, ranges: {n: {min: 0, max: 1}}}\n"
BAD = {
    "with_sweep": (SPEC + "sweep: {n: [1]}\n", "sweep and sample are exclusive"),
    "with_combine": (
        SPEC + "combine: zip\n",
        "key 'combine': value 'zip' is not allowed: a sample is one case per point",
    ),
    "not_a_mapping": (
        "sample: lhs\n",
        "key 'sample': value 'lhs' is not allowed: must be a mapping",
    ),
    "unknown_key": (
        "sample: {method: lhs, n: 4, seed: 1, ranges: {n: {min: 0, max: 1}}, m: 2}\n",
        "key 'sample.m': unknown key (value 2); allowed keys: method, n, seed, scramble, ranges",
    ),
    "no_seed": ("sample: {method: lhs, n: 4, ranges: {n: {min: 0, max: 1}}}\n", "missing 'seed'"),
    "bad_method": (
        SPEC.replace("lhs", "grid"),
        "key 'sample.method': value 'grid' is not allowed: "
        "must be one of 'lhs', 'sobol', 'halton' or 'random'",
    ),
    "n_zero": (
        SPEC.replace("n: 4", "n: 0"),
        "key 'sample.n': value 0 is not allowed: must be >= 1",
    ),
    "n_float": (
        SPEC.replace("n: 4", "n: 4.0"),
        "key 'sample.n': value 4.0 is not allowed: must be an integer",
    ),
    "sobol_not_power_of_2": (
        SPEC.replace("lhs", "sobol").replace("n: 4", "n: 100"),
        "key 'sample.n': value 100 is not allowed: sobol needs a power of 2 (e.g. 64 or 128",
    ),
    "seed_negative": (
        SPEC.replace("seed: 1", "seed: -1"),
        "key 'sample.seed': value -1 is not allowed: must be >= 0",
    ),
    "seed_text": (
        SPEC.replace("seed: 1", "seed: one"),
        "key 'sample.seed': value 'one' is not allowed: must be an integer",
    ),
    "scramble_text": (
        SPEC.replace("seed: 1", "seed: 1, scramble: maybe"),
        "key 'sample.scramble': value 'maybe' is not allowed: must be true or false",
    ),
    "scramble_random": (
        SPEC.replace("lhs", "random").replace("seed: 1", "seed: 1, scramble: true"),
        "key 'sample.scramble': value True is not allowed: method random does not scramble",
    ),
    "ranges_empty": (
        SPEC.replace("{n: {min: 0, max: 1}}", "{}"),
        "key 'sample.ranges': value {} is not allowed: must be a mapping of case keys",
    ),
    "unknown_case_key": (
        SPEC.replace("{n: {", "{nn: {"),
        "key 'sample.ranges.nn': unknown key (value {'min': 0, 'max': 1}); allowed keys: length,",
    ),
    "text_key": (
        SPEC.replace("{n: {min: 0, max: 1}}", "{axial_law: {min: 0, max: 1}}"),
        "key 'sample.ranges.axial_law': value {'min': 0, 'max': 1} is not allowed: "
        "cannot be sampled (not a number)",
    ),
    "ts_type": (
        SPEC.replace("{n: {min: 0, max: 1}}", "{ts_type: {min: 0, max: 1}}"),
        "key 'sample.ranges.ts_type': value {'min': 0, 'max': 1} is not allowed: cannot be sampled",
    ),
    "petsc": (
        SPEC.replace("{n: {min: 0, max: 1}}", "{petsc: {min: 0, max: 1}}"),
        "key 'sample.ranges.petsc': value {'min': 0, 'max': 1} is not allowed: cannot be sampled",
    ),
    "range_list": (
        SPEC.replace("{n: {min: 0, max: 1}}", "{n: [0, 1]}"),
        "key 'sample.ranges.n': value [0, 1] is not allowed: "
        "must be a mapping with keys min, max, log",
    ),
    "range_bad_key": (
        SPEC.replace("max: 1}", "max: 1, num: 3}"),
        "key 'sample.ranges.n.num': unknown key (value 3); allowed keys: min, max, log",
    ),
    "range_no_max": (
        SPEC.replace(", max: 1", ""),
        "key 'sample.ranges.n': value {'min': 0} is not allowed: missing 'max'",
    ),
    "range_text": (
        SPEC.replace("max: 1", "max: one"),
        "key 'sample.ranges.n.max': value 'one' is not allowed: must be a finite number",
    ),
    "min_not_below_max": (
        SPEC.replace("min: 0, max: 1", "min: 1, max: 1"),
        "key 'sample.ranges.n': value {'min': 1, 'max': 1} is not allowed: needs min < max",
    ),
    "log_text": (
        SPEC.replace("max: 1}", "max: 1, log: yes please}"),
        "key 'sample.ranges.n.log': value 'yes please' is not allowed: must be true or false",
    ),
    "log_non_positive": (
        SPEC.replace("max: 1}", "max: 1, log: true}"),
        "key 'sample.ranges.n': value {'min': 0, 'max': 1, 'log': True} is not allowed: "
        "log: true needs min > 0",
    ),
    "integer_key_float_bound": (
        SPEC.replace("{n: {min: 0, max: 1}}", "{n_elements: {min: 8.5, max: 20}}"),
        "key 'sample.ranges.n_elements.min': value 8.5 is not allowed: "
        "n_elements is an integer key",
    ),
    "case_out_of_range": (
        SPEC.replace("max: 1}", "max: 2}"),
        "sample case n=",  # the case validation names the sampled case and the key
    ),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_sample(tmp_path, name):
    text, expect = BAD[name]
    p = write_study(tmp_path, name, text)
    with pytest.raises(InputError) as err:
        load_study(p)
    msg = str(err.value)
    assert expect in msg and "\n" not in msg and msg.startswith(str(p)), msg


@pytest.mark.slow
def test_bad_sample_cli_exit_2(tmp_path):
    p = write_study(tmp_path, "bad", BAD["sobol_not_power_of_2"][0])
    r = chaints("sweep", p)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith(f"chaints: error: {p}: ") and BAD["sobol_not_power_of_2"][1] in line
    assert not (tmp_path / "bad").exists()  # nothing ran


# ------------------------------------------------------------ its dataset (synthetic)


@pytest.fixture(scope="module")
def synthetic_sample(tmp_path_factory):
    """A sampled study with synthetic case files (case 3 failed, case 5 missing) and its dataset."""
    folder = tmp_path_factory.mktemp("sampled")
    data = {
        "base": synthetic.BASE,
        "sample": {
            "method": "lhs",
            "n": 12,
            "seed": 3,
            "ranges": {
                "opening": {"min": 0.03, "max": 0.12},
                "n": {"min": 0.5, "max": 1.0},
                "n_elements": {"min": 8, "max": 14},
            },
        },
    }
    study = StudyFile.parse(
        data, base_dir=folder, name="smp", text="synthetic sampled study\n"
    ).expand()
    study.output.mkdir()
    for sc in study.cases:
        if sc.index != 5:
            synthetic.write_case(
                case_path(study, sc),
                sc.case,
                status="failed" if sc.index == 3 else "ok",
                reason="max_steps 5 reached" if sc.index == 3 else "",
                extra_attrs=case_attrs(study, sc),
            )
    return study, build(study, history="synthetic")


def test_dataset_has_the_sampled_keys_along_case(synthetic_sample):
    study, nc = synthetic_sample
    ds = xr.open_dataset(nc).load()
    assert ds.fall_ratio.dims == ("case",) and ds.sizes["case"] == 12
    assert list(ds.case.values) == list(range(12))
    for key in ("opening", "n", "n_elements"):
        assert ds[key].dims == ("case",) and list(ds[key].values) == study.sweep[key]
        units, long_name = PARAMETERS[key]
        assert ds[key].attrs["long_name"] == long_name and ds[key].attrs.get("units") == units
    assert ds.tip_y.dims == ("case", "t") and ds.attrs["combine"] == "zip"
    assert list(ds.status.values).count("ok") == 10
    assert ds.status.values[3] == "failed" and ds.status.values[5] == "missing"
    expect = [synthetic.fall_ratio(sc.case) for sc in study.cases]
    ok = ds.status.values != "missing"
    np.testing.assert_allclose(ds.fall_ratio.values[ok], np.array(expect)[ok], rtol=1e-12)


def test_merge_and_status_rebuild_the_sampled_cases(synthetic_sample, tmp_path):
    study, nc = synthetic_sample
    again = read_study(study.output)  # from the case files' definition
    assert [c.hash for c in again.cases] == [c.hash for c in study.cases]
    assert again.sample == study.sample
    write_study_file(study)
    assert [c.hash for c in read_study(study.output).cases] == [c.hash for c in study.cases]
    st = study_status(again)
    assert (st.cases, st.ok, st.failed, st.remaining) == (12, 10, 1, 1)
    path, _ = merge(study.output, history="merge")
    a, b = xr.open_dataset(nc).load(), xr.open_dataset(path).load()
    for k in ("fall_ratio", "status", "opening", "n_elements", "tip_y"):
        assert a[k].equals(b[k]), k


def test_map_of_a_sample_draws_points(synthetic_sample):
    import matplotlib.pyplot as plt

    from chaints.plot import io, maps

    study, nc = synthetic_sample
    ds = io.load_dataset(nc)
    fig = maps.map_figure(ds, source=nc, x_key="opening")
    (line,) = fig.axes[0].lines
    assert line.get_linestyle() == "None" and list(line.get_xdata()) == study.sweep["opening"]
    plt.close(fig)
    fig = maps.map_figure(ds, source=nc, x_key="opening", y_key="n_elements")
    ax = fig.axes[0]
    points, crosses = ax.collections
    ok = [i for i in range(12) if i not in (3, 5)]
    assert points.get_offsets().tolist() == [
        [study.sweep["opening"][i], study.sweep["n_elements"][i]] for i in ok
    ]
    np.testing.assert_allclose(
        points.get_array(), [synthetic.fall_ratio(study.cases[i].case) for i in ok], rtol=1e-12
    )
    assert len(crosses.get_offsets()) == 2 and ax.get_legend().texts[0].get_text() == (
        "failed, missing"
    )
    assert ax.get_ylabel() == "number of elements NE [–]"
    plt.close(fig)
    with pytest.raises(InputError, match="no coordinate 'gap' along 'case'"):
        maps.map_figure(ds, source=nc, y_key="gap")


@pytest.mark.slow
def test_freefall_of_a_sample(synthetic_sample, tmp_path, monkeypatch):
    """`chaints plot freefall` and `map` of a sample: a curve per case, the cases as points."""
    from chaints.cli import main
    from chaints.plot import style

    study, nc = synthetic_sample
    figures, save = [], style.save
    monkeypatch.setattr(style, "save", lambda fig, out: figures.append(fig) or save(fig, out))
    assert main(["plot", "freefall", str(nc), "-o", str(tmp_path / "f.png")]) == 0
    args = ["--x", "opening", "--y", "n", "-o", str(tmp_path / "m.png")]
    assert main(["plot", "map", str(nc), *args]) == 0
    for name in ("f.png", "m.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    freefall, points = (fig.axes[0] for fig in figures)
    curves = [ln for ln in freefall.lines if ln.get_label().startswith("case = ")]
    assert [ln.get_label() for ln in curves] == [f"case = {i}" for i in range(12)]
    for ln, sc in zip(curves, study.cases, strict=True):
        m = synthetic.Motion(sc.case)  # the tip's y / L against t / t_ff; the missing one NaN
        want = m.tip_y(m.time) / m.L if sc.index != 5 else np.full(m.time.size, np.nan)
        np.testing.assert_allclose(ln.get_xdata(), m.time / m.t_ff, rtol=1e-12)
        np.testing.assert_allclose(ln.get_ydata(), want, rtol=1e-9)
    marks = [ln.get_xydata()[0] for ln in freefall.lines if ln.get_linestyle() == "None"]
    want = [[synthetic.fall_ratio(sc.case), -1.0] for sc in study.cases if sc.index != 5]
    np.testing.assert_allclose(marks, want, rtol=1e-12)  # t_fall at the lowest point
    ok = [sc for sc in study.cases if sc.index not in (3, 5)]
    dots, crosses = points.collections
    assert dots.get_offsets().tolist() == [[sc.coords["opening"], sc.coords["n"]] for sc in ok]
    np.testing.assert_allclose(dots.get_array(), [synthetic.fall_ratio(sc.case) for sc in ok])
    assert len(crosses.get_offsets()) == 2  # the failed case and the missing one


# ------------------------------------------------------------ a real sweep


@pytest.mark.mpi
@pytest.mark.petsc
@pytest.mark.slow
def test_sampled_sweep_under_mpi(tmp_path):
    data = {
        "title": "sampled",
        "base": {"n_elements": 10, "t_end": 0.6, "stop_after_fall": 0.005, "fps": 100},
        "sample": {
            "method": "lhs",
            "n": 4,
            "seed": 2,
            "ranges": {
                "opening": {"min": 0.03, "max": 0.08},
                "n": {"min": 0.5, "max": 1.0},
                "n_elements": {"min": 8, "max": 12},
            },
        },
    }
    p = write_study(tmp_path, "smp", data)
    study = load_study(p)
    r = chaints("sweep", p, ranks=2)
    assert r.returncode == 0, r.stdout + r.stderr
    ds = xr.open_dataset(tmp_path / "smp" / "smp.nc").load()
    assert ds.fall_ratio.dims == ("case",) and ds.sizes["case"] == 4
    for key in ("opening", "n", "n_elements"):
        assert list(ds[key].values) == study.sweep[key] and ds[key].dims == ("case",)
        assert ds[key].attrs["long_name"] == PARAMETERS[key][1]
    assert (ds.status.values == "ok").all() and np.isfinite(ds.fall_ratio.values).all()
    # resumed: nothing to run; status and merge from the folder alone
    r = chaints("sweep", p, ranks=2)
    assert r.returncode == 0 and "4 already done, 0 to run" in r.stdout + r.stderr, r.stdout
    r = chaints("status", tmp_path / "smp", "--json")
    st = json.loads(r.stdout)
    assert (st["cases"], st["ok"], st["remaining"]) == (4, 4, 0)
    assert chaints("merge", tmp_path / "smp").returncode == 0
    merged = xr.open_dataset(tmp_path / "smp" / "smp.nc").load()
    assert merged.fall_ratio.equals(ds.fall_ratio) and merged.opening.equals(ds.opening)
