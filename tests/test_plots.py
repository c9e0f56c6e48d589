"""Figures (issue 5): every plot kind on the smoke study's outputs, the Savitzky-Golay
derivatives against analytic trajectories, and bad inputs -> exit status 2.

Inputs are made once per session in a temporary folder: the real sweep of
``studies/smoke.yaml`` (4 cheap cases, a few seconds) gives the case files and
the dataset; a 2-case sweep over n_elements (12, 24) gives the convergence
dataset.
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from chaints.case import InputError
from chaints.cli import main

ROOT = Path(__file__).resolve().parent.parent
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _sweep(study: Path, out: Path) -> Path:
    cmd = [sys.executable, "-m", "chaints.cli", "sweep", str(study), "-o", str(out), "--no-progress"]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr + res.stdout
    (nc,) = out.glob("*.nc")
    return nc


@pytest.fixture(scope="session")
def smoke(tmp_path_factory):
    """(dataset, {(n, opening): case file}) of studies/smoke.yaml, swept into tmp."""
    import xarray as xr

    out = tmp_path_factory.mktemp("smoke")
    nc = _sweep(ROOT / "studies" / "smoke.yaml", out)
    with xr.open_dataset(nc) as ds:
        files = {}
        for n in ds["n"].values:
            for d in ds["opening"].values:
                name = str(ds["case_file"].sel(n=n, opening=d).values)
                files[(float(n), float(d))] = out / name
    assert all(p.exists() for p in files.values())
    return nc, files


@pytest.fixture(scope="session")
def ne_dataset(tmp_path_factory):
    """A dataset swept over n_elements, for the convergence figure."""
    d = tmp_path_factory.mktemp("ne")
    study = d / "ne.yaml"
    study.write_text(textwrap.dedent("""\
        title: test convergence sweep
        base: {t_end: 0.6, stop_after_fall: 0.02, fps: 500}
        sweep:
          n_elements: [12, 24]
        """))
    return _sweep(study, d / "out")


def _png_ok(path: Path) -> None:
    data = Path(path).read_bytes()
    assert data[:8] == PNG_MAGIC, f"{path} is not a PNG"
    assert len(data) > 5000, f"{path} is suspiciously small ({len(data)} bytes)"
    from PIL import Image

    with Image.open(path) as im:
        w, h = im.size
        assert w > 200 and h > 200
        assert np.unique(np.asarray(im.convert("L"))).size > 2  # not blank


def _plot(*args) -> int:
    return main(["plot", *map(str, args)])


# ------------------------------------------------------------------ each kind


def test_sequence(smoke, tmp_path):
    f = smoke[1][(1.0, 0.045)]
    assert _plot("sequence", f, "-o", tmp_path / "seq.png") == 0
    _png_ok(tmp_path / "seq.png")
    assert _plot("sequence", f, "--times-ms", "0,100,300,450", "-o", tmp_path / "seq2.png") == 0
    _png_ok(tmp_path / "seq2.png")


def test_kinematics_one_and_several(smoke, tmp_path):
    files = smoke[1]
    assert _plot("kinematics", files[(1.0, 0.045)], "-o", tmp_path / "k1.png") == 0
    _png_ok(tmp_path / "k1.png")
    assert _plot("kinematics", *files.values(), "--sg-window", "7", "--sg-order", "2",
                 "-o", tmp_path / "k4.png") == 0
    _png_ok(tmp_path / "k4.png")


def test_freefall_from_cases_and_dataset(smoke, tmp_path):
    nc, files = smoke
    assert _plot("freefall", *files.values(), "-o", tmp_path / "ff.png") == 0
    _png_ok(tmp_path / "ff.png")
    assert _plot("freefall", nc, "-o", tmp_path / "ffd.png") == 0
    _png_ok(tmp_path / "ffd.png")


def test_support(smoke, tmp_path):
    files = smoke[1]
    assert _plot("support", files[(1.0, 0.045)], "-o", tmp_path / "s.png") == 0
    _png_ok(tmp_path / "s.png")
    assert _plot("support", files[(1.0, 0.045)], files[(0.5, 0.087)], "-o", tmp_path / "s2.png") == 0
    _png_ok(tmp_path / "s2.png")


def test_energy(smoke, tmp_path):
    assert _plot("energy", smoke[1][(0.5, 0.045)], "-o", tmp_path / "e.png") == 0
    _png_ok(tmp_path / "e.png")


def test_map_heatmap_and_lines(smoke, tmp_path):
    nc = smoke[0]
    assert _plot("map", nc, "--x", "opening", "--y", "n", "-o", tmp_path / "m.png") == 0
    _png_ok(tmp_path / "m.png")
    assert _plot("map", nc, "--metric", "tension_ratio", "--style", "lines", "-o", tmp_path / "ml.png") == 0
    _png_ok(tmp_path / "ml.png")
    assert _plot("map", nc, "--select", "n=1", "-o", tmp_path / "m1.png") == 0
    _png_ok(tmp_path / "m1.png")


def test_convergence(ne_dataset, tmp_path):
    assert _plot("convergence", ne_dataset, "-o", tmp_path / "c.png") == 0
    _png_ok(tmp_path / "c.png")
    assert _plot("convergence", ne_dataset, "--metric", "t_fall", "--reference", "0.5",
                 "-o", tmp_path / "c2.png") == 0
    _png_ok(tmp_path / "c2.png")


def test_animate_gif_and_poster(smoke, tmp_path):
    from PIL import Image

    out = tmp_path / "a.gif"
    assert _plot("animate", smoke[1][(1.0, 0.045)], "-o", out, "--max-frames", "25") == 0
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == 25
    _png_ok(tmp_path / "a.png")  # the poster frame


def test_default_output_next_to_input(smoke, tmp_path):
    import shutil

    f = tmp_path / "case.h5"
    shutil.copy(smoke[1][(1.0, 0.087)], f)
    assert _plot("energy", f) == 0
    _png_ok(tmp_path / "case_energy.png")


# ------------------------------------------------------------------ Savitzky-Golay


def test_savgol_free_fall_exact():
    """y = -g t^2/2 is a polynomial of degree 2 <= order: derivatives exact to round-off."""
    from postprocess.kinematics import savgol_derivatives

    g, fps = 9.81, 500.0
    t = np.arange(0, 0.6 + 1e-12, 1 / fps)
    y = -0.5 * g * t ** 2
    ys, v, a = savgol_derivatives(t, y, window=11, order=3)
    # tolerance: 1e-9 of the largest value (round-off of the filter's convolution)
    assert np.max(np.abs(v + g * t)) < 1e-9 * g * t[-1]
    assert np.max(np.abs(a + g)) < 1e-8 * g
    assert np.max(np.abs(ys - y)) < 1e-12


def test_savgol_cubic_exact_and_smooth_signal_bounded():
    from postprocess.kinematics import savgol_derivatives

    fps = 2000.0
    t = np.arange(0, 0.5 + 1e-12, 1 / fps)
    y = 0.3 - 2.0 * t + 4.0 * t ** 2 - 7.0 * t ** 3
    _, v, a = savgol_derivatives(t, y, window=15, order=3)
    assert np.allclose(v, -2.0 + 8.0 * t - 21.0 * t ** 2, rtol=0, atol=1e-8)
    assert np.allclose(a, 8.0 - 42.0 * t, rtol=0, atol=1e-5)
    # not a polynomial: y = sin(2 pi f t), f = 10 Hz; window 11 at 2000 fps spans 5 ms,
    # order 3: interior error of dy/dt below 1e-4 relative, of d2y/dt2 below 1e-2 relative
    w = 2 * math.pi * 10
    _, v, a = savgol_derivatives(t, np.sin(w * t), window=11, order=3)
    inner = slice(20, -20)
    assert np.max(np.abs(v - w * np.cos(w * t))[inner]) < 1e-4 * w
    assert np.max(np.abs(a + w ** 2 * np.sin(w * t))[inner]) < 1e-2 * w ** 2


@pytest.mark.parametrize("window, order", [(10, 3), (1, 0), (5, 5), (11, 1)])
def test_savgol_bad_options(window, order):
    from postprocess.kinematics import savgol_derivatives

    t = np.linspace(0, 1, 101)
    with pytest.raises(InputError):
        savgol_derivatives(t, t ** 2, window, order)


def test_calkin_march_fall_ratio():
    from postprocess.freefall import calkin_march

    tau, y = calkin_march(4000)
    assert y[-1] == pytest.approx(-1.0)
    assert tau[-1] == pytest.approx(0.84721, abs=2e-5)


# ------------------------------------------------------------------ bad inputs -> exit 2


def _one_line_error(capsys, *args, needle: str) -> None:
    assert _plot(*args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("chaints: error:") and needle in err, err


def test_missing_file(capsys, tmp_path):
    _one_line_error(capsys, "kinematics", tmp_path / "nope.h5", needle="no such file")


def test_unknown_kind(capsys, smoke):
    _one_line_error(capsys, "histogram", smoke[1][(1.0, 0.045)], needle="unknown plot kind 'histogram'")


def test_dataset_without_variable(capsys, smoke, tmp_path):
    import xarray as xr

    with xr.open_dataset(smoke[0]) as ds:
        ds.drop_vars(["tip_y"]).to_netcdf(tmp_path / "no_tip.nc")
    _one_line_error(capsys, "freefall", tmp_path / "no_tip.nc", needle="no variable 'tip_y'")
    _one_line_error(capsys, "map", smoke[0], "--metric", "nope", needle="no variable 'nope'")


def test_dataset_without_dimension(capsys, smoke):
    _one_line_error(capsys, "convergence", smoke[0], needle="no 'n_elements' dimension")


def test_wrong_input_type(capsys, smoke, tmp_path):
    _one_line_error(capsys, "map", smoke[1][(1.0, 0.045)], needle="needs one sweep dataset")
    _one_line_error(capsys, "energy", smoke[0], needle="needs case files")
    junk = tmp_path / "junk.h5"
    junk.write_text("not hdf5")
    _one_line_error(capsys, "support", junk, needle="not an HDF5 case file")
    _one_line_error(capsys, "animate", smoke[1][(1.0, 0.045)], "-o", tmp_path / "a.avi",
                    needle="must end in .gif or .mp4")


def test_exit_status_from_the_command(tmp_path):
    """The installed command really exits 2 with one line on stderr."""
    res = subprocess.run([sys.executable, "-m", "chaints.cli", "plot", "map", str(tmp_path / "x.nc")],
                         capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0 and "no such file" in res.stderr


def test_continuum_marked_only_where_it_applies():
    import xarray as xr

    from postprocess.maps import continuum_applies

    ideal = xr.Dataset(attrs={"k_d": 0.0, "c_d": 0.0, "gap": 0.0, "c_air": 0.0})
    paper = xr.Dataset(attrs={"k_d": 10.5e6, "c_d": 0.79e-4, "gap": 1e-3, "c_air": 0.0})
    assert continuum_applies(ideal, "fall_ratio")
    assert not continuum_applies(ideal, "t_fall")
    assert not continuum_applies(paper, "fall_ratio")
