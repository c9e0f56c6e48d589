"""Figures (issues 5 and 11): what each plot kind draws, compared with its input's numbers.

Most inputs are synthetic (:mod:`synthetic`: case files and sweep datasets
whose content is a formula; no PETSc). Each figure is built by its module's
figure function, or captured as the ``chaints plot`` command saves it, and
the data of its artists (lines, filled areas, images, shaded spans, texts and
labels that carry meaning) are compared with values computed here from the
formulas. The Savitzky-Golay derivatives are checked against analytic
trajectories and bad inputs against exit status 2 with one line.

The tests marked ``petsc`` run each kind end to end through the command on
the real sweep of ``studies/smoke.yaml`` (4 cheap cases, a few seconds; a
2-case sweep over n_elements for convergence), with one check of the
plotted data against the file.
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
import xarray as xr
from matplotlib.colors import to_hex
from matplotlib.text import Annotation
from numpy.testing import assert_allclose, assert_array_equal
from PIL import Image
from scipy.integrate import quad
from scipy.signal import savgol_filter

from chaints.cli import main
from chaints.errors import InputError
from chaints.model.wave import arc_from_tip, turn_rate
from chaints.plot import (
    energy,
    fit,
    freefall,
    io,
    kinematics,
    maps,
    phases,
    sequence,
    style,
    support,
    wave,
)
from chaints.store import casefile

import synthetic

ROOT = Path(__file__).resolve().parent.parent
WHIPPING, REBOUNDING = "#bbbbbb", "#e6e6e6"  # phase shades (chaints.plot.style.PHASE_SHADES)
OPENINGS = (0.045, 0.087, 0.128, 0.2)
LABELS = ["$d_o$ = 0.045 m", "$d_o$ = 0.087 m", "$d_o$ = 0.128 m", "$d_o$ = 0.2 m"]


# ------------------------------------------------------------------ helpers


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


@pytest.fixture
def saved(monkeypatch):
    """The figures ``chaints plot`` writes through :func:`chaints.plot.style.save`, in order."""
    figures = []
    real = style.save

    def save(fig, output):
        figures.append(fig)
        return real(fig, output)

    monkeypatch.setattr(style, "save", save)
    return figures


def _plot(*args) -> int:
    return main(["plot", *map(str, args)])


def xy(line) -> np.ndarray:
    return np.asarray(line.get_xydata(), dtype=float)


def assert_line(line, x, y, rtol=1e-12, atol=0.0) -> None:
    """``line`` is the curve (x, y), point by point (NaN where y is NaN)."""
    d = xy(line)
    assert d.shape == (len(x), 2), (d.shape, len(x))
    assert_allclose(d[:, 0], x, rtol=rtol, atol=atol)
    assert_allclose(d[:, 1], y, rtol=rtol, atol=atol)


def labelled(ax) -> dict:
    """Lines of ``ax`` by legend label (unlabelled lines left out)."""
    return {ln.get_label(): ln for ln in ax.lines if not ln.get_label().startswith("_")}


def series(ax) -> list:
    """Labelled lines of ``ax`` in drawing order, the reference curves (free fall, ...) left out."""
    return [
        ln
        for ln in ax.lines
        if not ln.get_label().startswith("_")
        and ln.get_label() != "free fall"
        and not ln.get_label().startswith("ideal chain")
    ]


def markers(ax) -> np.ndarray:
    """The points drawn as markers without a line (t_fall, peaks), one row each."""
    return np.array(
        [xy(ln)[0] for ln in ax.lines if ln.get_linestyle() == "None" and len(ln.get_xdata()) == 1]
    )


def vlines(ax) -> list[float]:
    """x of the vertical lines across ``ax`` (axvline)."""
    return sorted(
        float(ln.get_xdata()[0])
        for ln in ax.lines
        if ln.get_transform() is ax.get_xaxis_transform() and list(ln.get_ydata()) == [0, 1]
    )


def spans(ax) -> list[tuple[float, float, str]]:
    """(x0, x1, colour) of the shaded vertical spans of ``ax`` (axvspan)."""
    out = []
    for p in ax.patches:
        x = p.get_patch_transform().transform(p.get_path().vertices)[:, 0]
        out.append((float(x.min()), float(x.max()), to_hex(p.get_facecolor())))
    return out


def assert_phases(ax, m: synthetic.Motion, scale: float = 1.0) -> None:
    """Shaded: whipping t_whip_start to t_whip_end, rebounding from there to the end
    (``scale`` on time)."""
    got = spans(ax)
    assert [c for *_, c in got] == [WHIPPING, REBOUNDING]
    ws, we = m.t_whip_start, m.t_whip_end
    assert_allclose(
        [s[:2] for s in got], np.array([[ws, we], [we, m.time[-1]]]) * scale, rtol=1e-12
    )


def fill_curves(coll, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, lower, upper) of a ``fill_between`` over ``n`` points: its polygon runs from
    (x0, upper0) along the lower curve, then back along the upper one."""
    (path,) = coll.get_paths()
    v = path.vertices
    assert len(v) == 2 * n + 3, len(v)
    lower, upper = v[1 : n + 1], v[n + 2 : 2 * n + 2][::-1]
    assert_array_equal(lower[:, 0], upper[:, 0])
    return lower[:, 0], lower[:, 1], upper[:, 1]


def grid_of(study, value) -> np.ndarray:
    """``value(study case)`` on the study's grid (NaN where ``value`` gives None)."""
    out = np.full(study.shape, np.nan)
    for sc in study.cases:
        v = value(sc)
        out[sc.sweep_index] = np.nan if v is None else v
    return out


def tension_ratio(case) -> float:
    """The synthetic tension_ratio metric, sqrt(1.09) (0.5 + A)."""
    return math.sqrt(1.09) * (0.5 + synthetic.tension_peak(case))


# ------------------------------------------------------------------ synthetic inputs


@pytest.fixture(scope="module")
def one(tmp_path_factory):
    """One case file (d_o = 45 mm) and its motion."""
    path = tmp_path_factory.mktemp("one") / "one.h5"
    return path, synthetic.case_file(path)


@pytest.fixture(scope="module")
def several(tmp_path_factory):
    """Four case files differing in opening (:data:`OPENINGS`), with their motions."""
    d = tmp_path_factory.mktemp("several")
    return [
        (d / f"case{k}.h5", synthetic.case_file(d / f"case{k}.h5", opening=o))
        for k, o in enumerate(OPENINGS)
    ]


GRID_FAILED, GRID_MISSING = 2, 5  # (n 0.5, d_o 0.128) failed; (n 1, d_o 0.128) has no file


@pytest.fixture(scope="module")
def grid(tmp_path_factory):
    """A sweep over n x opening, with one failed and one missing case: (study, dataset)."""
    return synthetic.sweep(
        tmp_path_factory.mktemp("grid"),
        {"n": [0.5, 1.0], "opening": [0.045, 0.087, 0.128]},
        failed=(GRID_FAILED,),
        missing=(GRID_MISSING,),
    )


@pytest.fixture(scope="module")
def ideal_ne(tmp_path_factory):
    """NE (unsorted) x opening for the ideal chain (no dashpots, no gap): the continuum applies."""
    return synthetic.sweep(
        tmp_path_factory.mktemp("ideal"),
        {"n_elements": [20, 10, 40], "opening": [0.045, 0.087]},
        base={"k_d": 0.0, "c_d": 0.0, "gap": 0.0},
        name="ideal",
    )


@pytest.fixture(scope="module")
def paper_ne(tmp_path_factory):
    """NE alone with the paper's dissipation: no continuum reference."""
    return synthetic.sweep(
        tmp_path_factory.mktemp("paper"), {"n_elements": [10, 20, 40]}, name="paper"
    )


# ------------------------------------------------------------------ sequence


def test_sequence_panels_are_the_chain_at_the_nearest_frames(one, saved, tmp_path):
    path, m = one
    t, fps = m.time, 200.0
    (c,) = io.load_cases([path])
    times_ms = [0, 101, 298, 452]
    frames = [round(x / 1e3 * fps) for x in times_ms]  # 0, 20, 60, 90
    fig = sequence.figure(c, times_ms=times_ms)
    assert len(fig.axes) == 4
    nodes = m.nodes(t[frames])
    pad = 0.04 * m.L
    xlim = (min(nodes[..., 0].min(), 0.0) - pad, max(nodes[..., 0].max(), m.d_o) + pad)
    ylim = (min(nodes[..., 1].min(), -m.L) - pad, max(nodes[..., 1].max(), 0.0) + pad)
    titles = ["0 ms", "100 ms", "300 ms", "450 ms"]
    for ax, i, shape, title in zip(fig.axes, frames, nodes, titles, strict=True):
        assert ax.get_title() == title
        (chain,) = [ln for ln in ax.lines if len(ln.get_xdata()) == m.case.n_elements + 1]
        assert_line(chain, shape[:, 0], shape[:, 1])
        assert_allclose(markers(ax), [[m.d_o, m.tip_y(t[i])]], rtol=1e-12)  # the tip P
        assert_allclose(vlines(ax), [0.0, m.d_o / 2, m.d_o])
        assert_allclose(ax.get_xlim(), xlim)
        assert_allclose(ax.get_ylim(), ylim)
    assert fig.axes[0].get_ylabel() == "y [m]" and fig.axes[-1].get_xlabel() == "x [m]"
    assert fig.get_suptitle().startswith("one ($d_o$ = 0.045 m): unfolding sequence\n")
    assert "$d_o$ = 45 mm" in fig.get_suptitle()

    # evenly spaced panels, through the command: frames round(k (n - 1) / (panels - 1))
    assert _plot("sequence", path, "--panels", "3", "-o", tmp_path / "seq.png") == 0
    assert (tmp_path / "seq.png").is_file()
    (fig,) = saved
    assert [ax.get_title() for ax in fig.axes] == ["0 ms", "275 ms", "550 ms"]
    assert len(sequence.figure(c).axes) == 8


# ------------------------------------------------------------------ kinematics


def test_kinematics_one_case(one):
    path, m = one
    (c,) = io.load_cases([path])
    fig = kinematics.figure([c])
    ax_a, ax_b, ax_c, ax_d = fig.axes
    t, L, g, t_ff = m.time, m.L, m.g, m.t_ff
    tt = np.linspace(0, t[-1], 200)

    la = labelled(ax_a)
    assert set(la) == {"free fall", c.label} and c.label == "one ($d_o$ = 0.045 m)"
    assert_line(la[c.label], t / t_ff, m.tip_y(t) / L)
    assert_line(la["free fall"], tt / t_ff, -((tt / t_ff) ** 2))  # eq. 23
    lb = labelled(ax_b)
    assert_line(lb[c.label], t, m.tip_y(t) / L)
    assert_line(lb["free fall"], tt, -0.5 * g * tt**2 / L)
    # (c): the filtered velocity of a cubic is exact; the solver's is the file's
    lc = labelled(ax_c)
    assert set(lc) == {"free fall", "Savitzky–Golay", "solver"}
    assert_line(lc["Savitzky–Golay"], t, m.tip_v(t), rtol=0, atol=1e-9)
    assert_line(lc["solver"], t, m.tip_v(t))
    assert_line(lc["free fall"], tt, -g * tt)
    # (d): filtered acceleration, the solver's (with its whip), free fall at -1
    sg, solver = [ln for ln in ax_d.lines if ln.get_label() != "free fall"]
    assert_line(sg, t, m.tip_a(t) / g, rtol=0, atol=1e-6)
    assert_line(solver, t, m.solver_a(t) / g)
    assert list(labelled(ax_d)["free fall"].get_ydata()) == [-1.0, -1.0]
    assert 200 < np.max(m.solver_a(t) / g) < 500 and np.min(m.tip_a(t) / g) > -5
    assert ax_d.get_yscale() == "symlog" and ax_d.get_ylim() == (-5.0, 500.0)

    assert_phases(ax_a, m, 1 / t_ff)
    for ax in (ax_b, ax_c, ax_d):
        assert_phases(ax, m)
        assert [x.get_text() for x in ax.texts] == ["unfolding", "rebounding"]
    assert_allclose(ax_a.get_xlim(), (0, t[-1] / t_ff))
    for ax in (ax_b, ax_c, ax_d):
        assert_allclose(ax.get_xlim(), (0, t[-1]))
    assert (ax_a.get_xlabel(), ax_a.get_ylabel()) == (
        "normalised time $t/\\sqrt{2L/g}$ [–]",
        "tip height $y/L$ [–]",
    )
    assert ax_c.get_ylabel() == "vertical velocity $\\dot y$ [m s$^{-1}$]"
    assert ax_d.get_ylabel() == "vertical acceleration $\\ddot y/g$ [–]"
    assert fig.get_suptitle() == (
        "velocity, acceleration: Savitzky–Golay on the frames, window 11 frames, order 3; "
        "thin lines: the solver's own values\n"
        f"shaded: whipping {m.t_whip_start * 1e3:.1f}–{m.t_whip_end * 1e3:.1f} ms (dark), "
        f"rebounding > {m.t_whip_end * 1e3:.1f} ms (light)"
    )


@pytest.mark.slow
def test_kinematics_several_cases_through_the_command(several, saved, tmp_path):
    paths = [p for p, _ in several]
    assert (
        _plot("kinematics", *paths, "--sg-window", "7", "--sg-order", "2", "-o", tmp_path / "k.png")
        == 0
    )
    assert (tmp_path / "k.png").is_file()
    ax_a, ax_b, ax_c, ax_d = saved[0].axes
    assert [ln.get_label() for ln in series(ax_a)] == LABELS
    for ax in (ax_b, ax_c):
        assert [ln.get_label() for ln in series(ax)] == LABELS  # no solver overlay by default
    for (_, m), la, lb, lc, ld in zip(
        several,
        series(ax_a),
        series(ax_b),
        series(ax_c),
        [ln for ln in ax_d.lines if ln.get_label() != "free fall" and len(ln.get_xdata()) > 2],
        strict=True,
    ):
        t, y = m.time, m.tip_y(m.time)
        assert_line(la, t / m.t_ff, y / m.L)
        assert_line(lb, t, y / m.L)
        assert_line(lc, t, savgol_filter(y, 7, 2, deriv=1, delta=t[1], mode="interp"), rtol=1e-10)
        assert_line(
            ld, t, savgol_filter(y, 7, 2, deriv=2, delta=t[1], mode="interp") / m.g, rtol=1e-9
        )
    # no shading: each case's t_fall is a vertical line instead
    t_fall = sorted(m.T for _, m in several)
    assert_allclose(vlines(ax_a), np.array(t_fall) / several[0][1].t_ff, rtol=1e-12)
    for ax in (ax_a, ax_b, ax_c, ax_d):
        assert not ax.patches
    for ax in (ax_b, ax_c, ax_d):
        assert_allclose(vlines(ax), t_fall, rtol=1e-12)
    assert saved[0].get_suptitle() == (
        "velocity, acceleration: Savitzky–Golay on the frames, window 7 frames, order 2; "
        "vertical lines: each case's $t_{fall}$"
    )

    assert _plot("kinematics", *paths, "--solver", "-o", tmp_path / "k2.png") == 0
    assert [ln.get_label() for ln in saved[1].axes[2].lines].count("solver") == 4


# ------------------------------------------------------------------ freefall


def _calkin_march_time(depth: float) -> float:
    """t / t_ff when the tip of the ideal chain is ``depth`` L below O: the integral of
    dx / v with v^2 = g x (2L - x) / (L - x), x = u L (0 at the start: scipy < 1.16's
    weighted quad refuses an empty interval)."""
    if depth == 0:
        return 0.0
    return quad(lambda u: math.sqrt((1 - u) / (2 - u)), 0.0, depth, weight="alg", wvar=(-0.5, 0.0))[
        0
    ] / math.sqrt(2.0)


def test_freefall_cases_against_free_fall_and_the_ideal_chain(several):
    cases = io.load_cases([p for p, _ in several])
    fig = freefall.figure(cases)
    (ax,) = fig.axes
    assert [ln.get_label() for ln in series(ax)] == LABELS
    for ln, (_, m) in zip(series(ax), several, strict=True):
        assert_line(ln, m.time / m.t_ff, m.tip_y(m.time) / m.L)
    assert_allclose(markers(ax), [[m.T / m.t_ff, -1.0] for _, m in several], rtol=1e-12)
    tau_max = min(max(m.time[-1] / m.t_ff for _, m in several), 1.3)
    ff = labelled(ax)["free fall"]
    assert ff.get_xdata()[0] == 0 and ff.get_xdata()[-1] == pytest.approx(tau_max, rel=1e-12)
    assert_allclose(ff.get_ydata(), -(ff.get_xdata() ** 2))
    (ideal,) = [ln for label, ln in labelled(ax).items() if label.startswith("ideal chain")]
    assert ideal.get_label().endswith("$t_{fall}/t_{ff}$ = 0.8472")
    tau, y = ideal.get_xdata(), ideal.get_ydata()
    assert y[0] == 0 and y[-1] == pytest.approx(-1.0) and np.all(np.diff(y) < 0)
    assert_allclose(tau, [_calkin_march_time(-v) for v in y], rtol=0, atol=1e-4)
    assert _calkin_march_time(1.0) == pytest.approx(freefall.CONTINUUM_FALL_RATIO, abs=1e-5)
    assert -1.0 in [ln.get_ydata()[0] for ln in ax.lines if list(ln.get_xdata()) == [0, 1]]
    assert_allclose(ax.get_xlim(), (0, tau_max))
    assert_allclose(ax.get_ylim(), (-1.15, 0.05))
    assert (ax.get_xlabel(), ax.get_ylabel()) == (
        "normalised time $t/\\sqrt{2L/g}$ [–]",
        "tip height $y/L$ [–]",
    )
    assert tuple(fig.get_size_inches()) == (9.0, 4.2)  # > 3 series: legend outside
    assert tuple(freefall.figure(cases[:3]).get_size_inches()) == (6.0, 4.2)


def test_freefall_from_a_dataset(grid):
    study, nc = grid
    fig = freefall.dataset_figure(io.load_dataset(nc), source=nc)
    (ax,) = fig.axes
    lines = series(ax)
    assert [ln.get_label() for ln in lines] == [
        f"$n$ = {sc.coords['n']:g}, $d_o$ = {sc.coords['opening']:g} m" for sc in study.cases
    ]
    for ln, sc in zip(lines, study.cases, strict=True):
        m = synthetic.Motion(sc.case)
        y = m.tip_y(m.time) / m.L if sc.index != GRID_MISSING else np.full(m.time.size, np.nan)
        assert_line(ln, m.time / m.t_ff, y, rtol=1e-9)
    assert_allclose(
        markers(ax),
        [[synthetic.fall_ratio(sc.case), -1.0] for sc in study.cases if sc.index != GRID_MISSING],
        rtol=1e-12,
    )
    assert ax.get_title().endswith("(synth.nc)")
    one_n = freefall.dataset_figure(io.load_dataset(nc), source=nc, select={"n": "1"})
    assert [ln.get_label() for ln in series(one_n.axes[0])] == LABELS[:3]


# ------------------------------------------------------------------ support


def test_support_one_case_with_the_peak_from_the_metric(one):
    path, m = one
    (c,) = io.load_cases([path])
    fig = support.figure([c], zoom_ms=5)
    ax, az = fig.axes
    t = m.time
    F = m.force(t) / (m.M * m.g)
    peak = tension_ratio(m.case)
    for a in (ax, az):
        lines = labelled(a)
        assert set(lines) == {"$|F_O|/(Mg)$", "$F_{Ox}/(Mg)$", "$F_{Oy}/(Mg)$"}
        assert_line(lines["$|F_O|/(Mg)$"], t * 1e3, np.hypot(F[:, 0], F[:, 1]))
        assert_line(lines["$F_{Ox}/(Mg)$"], t * 1e3, F[:, 0])
        assert_line(lines["$F_{Oy}/(Mg)$"], t * 1e3, F[:, 1])
        assert_allclose(markers(a), [[m.T * 1e3, peak]], rtol=1e-12)
        assert_phases(a, m, 1e3)
    assert abs(F[0, 1]) == pytest.approx(0.5)  # at rest O carries half the weight
    assert [x.get_text() for x in az.texts] == [f"peak {peak:.1f} Mg\nat {m.T * 1e3:.1f} ms"]
    assert_allclose(az.get_xlim(), (m.T * 1e3 - 5, m.T * 1e3 + 5))
    assert_allclose(ax.get_xlim(), (0, t[-1] * 1e3))
    assert az.get_title() == "zoom: ±5 ms around the peak"
    assert ax.get_ylabel() == "support force / $Mg$ [–]"


@pytest.mark.parametrize(
    "tension_scale, metrics",
    [(2.0, {}), (1.0, {"t_tension_max": math.nan, "tension_max": math.nan})],
    ids=["metric-disagrees", "metric-missing"],
)
def test_support_peak_from_the_frames(tmp_path, tension_scale, metrics):
    path = tmp_path / "case.h5"
    m = synthetic.case_file(path, tension_scale=tension_scale, metrics=metrics)
    fig = support.figure(io.load_cases([path]))
    ax, az = fig.axes
    t = m.time
    mag = np.hypot(*(m.force(t) / (m.M * m.g)).T)
    i = int(np.argmax(mag))
    assert abs(t[i] - m.T) <= 0.5 / 200
    for a in (ax, az):
        assert_allclose(markers(a), [[t[i] * 1e3, mag[i]]], rtol=1e-12)
    if metrics:
        text = f"peak {mag[i]:.1f} Mg\nat {t[i] * 1e3:.1f} ms"
    else:
        solver = 2 * tension_ratio(m.case)
        text = (
            f"frames: peak {mag[i]:.1f} Mg at {t[i] * 1e3:.1f} ms\n"
            f"(solver between frames: {solver:.4g} Mg at {m.T * 1e3:.1f} ms)"
        )
    assert [x.get_text() for x in az.texts] == [text]
    assert_allclose(az.get_xlim(), (t[i] * 1e3 - 10, t[i] * 1e3 + 10))


def test_support_several_cases(several):
    two = several[:2]
    fig = support.figure(io.load_cases([p for p, _ in two]))
    ax, az = fig.axes
    for a in (ax, az):
        assert [ln.get_label() for ln in series(a)] == LABELS[:2]  # |F_O| only
        for ln, (_, m) in zip(series(a), two, strict=True):
            assert_line(ln, m.time * 1e3, np.hypot(*(m.force(m.time) / (m.M * m.g)).T))
        assert_allclose(markers(a), [[m.T * 1e3, tension_ratio(m.case)] for _, m in two])
        assert not a.patches
    assert_allclose(az.get_xlim(), (two[0][1].T * 1e3 - 10, two[1][1].T * 1e3 + 10))


# ------------------------------------------------------------------ energy


def test_energy_stack_released_energy_and_closure(one):
    path, m = one
    (c,) = io.load_cases([path])
    fig = energy.figure(c)
    ax, ar = fig.axes
    t, mJ = m.time, 1e3
    e = m.energies(t)
    ek, ug, wd = e["energy/kinetic"], e["energy/gravity"], e["energy/dissipated"]
    ua, ub = e["energy/axial"], e["energy/bending"]
    elastic = (ua - ua[0]) + (ub - ub[0])
    released = -(ug - ug[0])
    assert [p.get_label() for p in ax.collections] == [
        "kinetic $E_k$",
        "elastic stored $\\Delta(U_a+U_b)$",
        "dissipated work $W_d$",
    ]
    bottoms, tops = [0 * t, ek, ek + elastic], [ek, ek + elastic, ek + elastic + wd]
    for layer, lo, hi in zip(ax.collections, bottoms, tops, strict=True):
        x, got_lo, got_hi = fill_curves(layer, t.size)
        assert_allclose(x, t * mJ, rtol=1e-12)
        assert_allclose(got_lo, lo * mJ, rtol=1e-12, atol=1e-12)
        assert_allclose(got_hi, hi * mJ, rtol=1e-12, atol=1e-12)
    line = labelled(ax)["gravitational energy released $-\\Delta U_g$"]
    assert_line(line, t * mJ, released * mJ, atol=1e-12)
    # the stack meets the released energy up to the closure error, which the lower panel shows
    top = fill_curves(ax.collections[-1], t.size)[2]
    assert_allclose(top - released * mJ, m.closure(t) * mJ, rtol=0, atol=1e-10)
    closure, zero = ar.lines
    assert_line(closure, t * mJ, m.closure(t) * mJ, rtol=1e-9, atol=1e-12)
    assert list(zero.get_ydata()) == [0.0, 0.0]
    assert ax.get_ylim()[0] == pytest.approx(1.2 * elastic.min() * mJ) and elastic.min() < 0
    assert_allclose(ar.get_xlim(), (0, t[-1] * mJ))
    assert_phases(ax, m, 1e3)
    assert_phases(ar, m, 1e3)
    assert ax.get_title() == "one ($d_o$ = 0.045 m): energy ledger"
    assert (ax.get_ylabel(), ar.get_ylabel()) == ("energy [mJ]", "closure [mJ]")


def test_default_output_next_to_input(tmp_path, capsys, saved):
    synthetic.case_file(tmp_path / "case.h5")
    assert _plot("energy", tmp_path / "case.h5") == 0
    assert capsys.readouterr().out.strip() == f"written: {tmp_path / 'case_energy.png'}"
    assert (tmp_path / "case_energy.png").is_file()
    assert saved[0].axes[0].get_title() == "case ($d_o$ = 0.045 m): energy ledger"


# ------------------------------------------------------------------ phases


def top_names(ax) -> tuple[list[float], list[str]]:
    """Positions and texts of the events named on the top axis of ``ax``."""
    (top,) = ax.child_axes
    return list(top.get_xticks()), [x.get_text() for x in top.get_xticklabels()]


def arrows(ax) -> list:
    """The annotations of ``ax`` that draw an arrow."""
    return [x for x in ax.texts if isinstance(x, Annotation) and x.arrow_patch is not None]


def test_phases_shading_events_and_markers(one):
    path, m = one
    (c,) = io.load_cases([path])
    fig = phases.figure(c)
    ah, zh, av, zv = fig.axes
    t, T, ms = m.time, m.T, m.time * 1e3
    ws, we = m.t_whip_start, m.t_whip_end
    # the synthetic tip velocity is 45 degrees below, then above horizontal at the metrics
    assert m.solver_vx(ws) == pytest.approx(m.tip_v(ws)) and m.tip_v(ws) < 0
    assert -m.solver_vx(we) == pytest.approx(m.tip_v(we)) and m.tip_v(we) > 0
    for a in (ah, zh):
        assert_line(labelled(a)["tip height $y$"], ms, m.tip_y(t))
    for a in (av, zv):
        lines = labelled(a)
        assert_line(lines["tip speed $|v|$"], ms, np.hypot(m.solver_vx(t), m.tip_v(t)))
        assert_line(lines["vertical velocity $v_y$"], ms, m.tip_v(t))
    for a in (ah, zh, av, zv):
        got = spans(a)
        assert [col for *_, col in got] == [WHIPPING, REBOUNDING]
        assert_allclose([s[:2] for s in got], np.array([[ws, we], [we, t[-1]]]) * 1e3, rtol=1e-12)
        # every event but the rebound apex, which the synthetic tip never reaches
        assert_allclose(vlines(a), np.array([T / 4, T / 2, ws, T, we]) * 1e3, rtol=1e-12)
    x, names = top_names(ah)
    assert names == ["$t_{buckling}$"]
    assert_allclose(x, [T / 4 * 1e3], rtol=1e-12)
    x, names = top_names(zh)
    assert names == ["$t_{vmax}$", "$t_{whip,start}$", "$t_{fall}$", "$t_{whip,end}$"]
    assert_allclose(x, np.array([T / 2, ws, T, we]) * 1e3, rtol=1e-12)
    for a in (ah, zh):  # the lowest point
        assert_allclose(markers(a), [[T * 1e3, -m.L]], rtol=1e-12)
    assert 1.5 * m.L / T == pytest.approx(np.hypot(m.solver_vx(T / 2), m.tip_v(T / 2)))
    for a in (av, zv):  # the peak speed, on the speed curve
        assert_allclose(markers(a), [[T / 2 * 1e3, 1.5 * m.L / T]], rtol=1e-12)
    assert not arrows(ah)
    assert [x.get_text() for x in av.texts] == ["unfolding", "rebounding"]
    assert [x.get_text() for x in zv.texts] == ["whipping"]
    assert_allclose(ah.get_xlim(), (0, t[-1] * 1e3))
    assert_allclose(zh.get_xlim(), (T / 2 * 1e3 - 5, we * 1e3 + 5), rtol=1e-12)
    inside = (t >= T / 2 - 5e-3) & (t <= we + 5e-3)
    lo, hi = m.tip_y(t[inside]).min(), m.tip_y(t[inside]).max()
    assert_allclose(zh.get_ylim(), (lo - 0.08 * (hi - lo), hi + 0.08 * (hi - lo)))
    assert zh.get_title() == "zoom: the whip ± 5 ms"
    assert ah.get_title() == "one ($d_o$ = 0.045 m): phases of the fall"
    assert fig.get_suptitle() == (
        f"events: $t_{{buckling}}$ {T / 4 * 1e3:.1f} ms, $t_{{vmax}}$ {T / 2 * 1e3:.1f} ms, "
        f"$t_{{whip,start}}$ {ws * 1e3:.1f} ms, $t_{{fall}}$ {T * 1e3:.1f} ms, "
        f"$t_{{whip,end}}$ {we * 1e3:.1f} ms\n"
        f"whip duration {synthetic.TURN * T * 1e3:.2f} ms\n"
        "note: the rebound apex was not reached by t = 0.55 s: t_rebound_apex, rebound_height NaN"
    )


def test_phases_rebound_apex_and_height(tmp_path, saved):
    path = tmp_path / "apex.h5"
    apex, h = 0.53, 0.2
    m = synthetic.case_file(path, metrics={"t_rebound_apex": apex, "rebound_height": h})
    assert _plot("phases", path, "--zoom-ms", "2", "-o", tmp_path / "p.png") == 0
    ah, zh, *_ = saved[0].axes
    assert_allclose(
        vlines(ah), np.array([m.T / 4, m.T / 2, m.t_whip_start, m.T, m.t_whip_end, apex]) * 1e3
    )
    assert top_names(ah)[1] == ["$t_{buckling}$", "$t_{apex}$"]
    assert_allclose(markers(ah), [[m.T * 1e3, -m.L], [apex * 1e3, h - m.L]], rtol=1e-12)
    (arrow,) = arrows(ah)
    assert_allclose([arrow.xy, arrow.xyann], [[apex * 1e3, h - m.L], [apex * 1e3, -m.L]])
    (base,) = [ln for ln in ah.lines if list(ln.get_ydata()) == [-m.L, -m.L]]
    assert_allclose(base.get_xdata(), [m.T * 1e3, apex * 1e3])  # y_tip_min, from t_fall
    (label,) = [x for x in ah.texts if x.get_text() == "rebound height\n0.2 m"]
    assert_allclose(label.xy, [apex * 1e3, h / 2 - m.L])
    assert_allclose(zh.get_xlim(), (m.T / 2 * 1e3 - 2, m.t_whip_end * 1e3 + 2), rtol=1e-12)
    assert "; rebound height 0.2 m" in saved[0].get_suptitle()


NAN = math.nan


@pytest.mark.parametrize(
    "missing, shaded",
    [
        ({"t_whip_start": NAN}, [("t_whip_end", "end", REBOUNDING)]),
        ({"t_whip_end": NAN}, [("t_whip_start", "end", WHIPPING)]),
        ({"t_whip_start": NAN, "t_whip_end": NAN, "t_buckling": NAN}, []),
    ],
    ids=["no-whip-start", "no-whip-end", "no-whip"],
)
def test_phases_missing_events_not_drawn(tmp_path, missing, shaded):
    path = tmp_path / "case.h5"
    m = synthetic.case_file(path, metrics=missing)
    fig = phases.figure(io.load_cases([path])[0])
    times = {"t_whip_start": m.t_whip_start, "t_whip_end": m.t_whip_end, "end": m.time[-1]}
    events = {"t_buckling": m.T / 4, "t_vmax": m.T / 2, "t_fall": m.T, **times}
    drawn = sorted(v for k, v in events.items() if k != "end" and k not in missing)
    for a in fig.axes:
        got = spans(a)
        assert [col for *_, col in got] == [col for *_, col in shaded]
        want = [[times[start] * 1e3, times[end] * 1e3] for start, end, _ in shaded]
        assert_allclose([s[:2] for s in got], want)
        assert_allclose(vlines(a), np.array(drawn) * 1e3)
    ah, zh = fig.axes[:2]
    assert top_names(ah)[1] == ([] if "t_buckling" in missing else ["$t_{buckling}$"])
    assert len(top_names(zh)[1]) == 4 - len(missing.keys() - {"t_buckling"})


def test_phases_nothing_reached(tmp_path):
    path = tmp_path / "case.h5"
    synthetic.case_file(path, metrics=dict.fromkeys(phases.EVENTS, NAN))
    fig = phases.figure(io.load_cases([path])[0])
    ah, zh, av, zv = fig.axes
    for a in fig.axes:
        assert not spans(a) and not vlines(a)
    assert not markers(ah).size and not arrows(ah)
    assert (
        [x.get_text() for x in zh.texts]
        == [x.get_text() for x in zv.texts]
        == ["no whip in the record"]
    )
    assert not zh.lines
    assert fig.get_suptitle().startswith("events: none in the record\n")


# ------------------------------------------------------------------ wave


def rate(m: synthetic.Motion, frames) -> np.ndarray:
    """|thetadot| of the synthetic nodes at ``frames`` (the helper of chaints.model.wave)."""
    t = m.time[frames]
    return np.abs(turn_rate(m.nodes(t), m.node_velocities(t)))


def assert_map(ax, m: synthetic.Motion, frames, top: float) -> None:
    """``ax`` shows log10 |thetadot| at the interior nodes of ``frames``, floored 4 decades
    below ``top``, against time [ms] and arc length from the tip."""
    (mesh,) = ax.collections
    t = m.time[frames]
    xy_ = mesh.get_coordinates()
    assert_allclose(xy_[..., 0], np.broadcast_to(t[:, None] * 1e3, xy_.shape[:2]))
    assert_allclose(xy_[..., 1], arc_from_tip(m.nodes(t))[:, 1:-1])
    assert_allclose(mesh.get_array(), np.log10(np.maximum(rate(m, frames), 10 ** (top - 4))))
    assert (mesh.norm.vmin, mesh.norm.vmax) == pytest.approx((top - 4, top))
    assert_allclose(ax.get_xlim(), (t[0] * 1e3, t[-1] * 1e3))


def test_wave_map_front_and_fitted_speed(one):
    path, m = one
    (c,) = io.load_cases([path])
    fig = wave.figure(c)
    a_map, a_zoom, *_ = fig.axes
    t, ws, we = m.time, m.t_whip_start, m.t_whip_end
    full = np.flatnonzero(t >= ws - 5e-3)
    near = np.flatnonzero((t >= ws - 5e-3) & (t <= we + 5e-3))
    top = math.log10(rate(m, full).max())
    assert_map(a_map, m, full, top)
    assert_map(a_zoom, m, near, top)  # the same colours
    assert np.isfinite(m.front(t)).sum() == np.sum(t >= ws) and m.front(ws) == 0.1 * m.L
    whip = (t >= ws) & (t <= we)
    t_mean, s_mean = t[whip].mean(), m.front(t[whip]).mean()
    for ax in (a_map, a_zoom):
        lines = labelled(ax)
        assert_line(lines["front (/wave/front)"], t * 1e3, m.front(t))
        fit = lines["fit over the whip: c = 10 m/s"]
        # the front is straight: its fitted line is the front itself over the whip window
        assert_line(fit, [ws * 1e3, we * 1e3], m.front([ws, we]), rtol=1e-12)
        c_n = m.front_speed()
        (tension,) = [ln for k, ln in lines.items() if k.startswith("eq. 24:")]
        assert tension.get_label() == f"eq. 24: $\\sqrt{{N/\\mu}}$ = {c_n:.3g} m/s"
        for line, speed in ((fit, synthetic.WAVE_SPEED), (tension, c_n)):
            x, y = xy(line).T
            assert (y[1] - y[0]) / (x[1] - x[0]) * 1e3 == pytest.approx(speed, rel=1e-12)
            assert np.interp(t_mean * 1e3, x, y) == pytest.approx(s_mean, rel=1e-12)
    assert a_map.get_ylabel() == "arc length from the tip [m]"
    assert a_map.get_title() == "(a) one ($d_o$ = 0.045 m): bending rate along the chain"
    assert a_zoom.get_title() == "(b) the whip ± 5 ms"
    assert fig.axes[-1].get_ylabel() == "$\\log_{10}|\\dot\\theta|$ [rad s$^{-1}$]"


def test_wave_buckle_snapshot_and_profile(one):
    path, m = one
    fig = wave.figure(io.load_cases([path])[0])
    ac, ad = fig.axes[2:4]
    k = round(m.T / 4 * 200.0)  # the frame nearest t_buckling = T / 4
    tk = m.time[k]
    (x,) = m.nodes(tk)
    lines = labelled(ac)
    assert_line(lines["chain"], x[:, 0], x[:, 1])
    # the falling strand: the nodes past the bottom's corner, straight up to the tip
    depth = (m.L - m.tip_y(tk)) / 2
    first = int(np.ceil((depth + m.d_o) / m.spacing))
    assert_line(lines["falling strand"], x[first:, 0], x[first:, 1])
    assert_allclose(lines["falling strand"].get_xdata(), m.d_o)
    assert_line(lines["chord"], x[[first, -1], 0], x[[first, -1], 1])
    # the buckle 0.2 L below the tip on the straight strand
    assert_allclose(xy(lines["buckle"]), [[m.d_o, m.tip_y(tk) - 0.2 * m.L]], rtol=1e-12)
    assert ac.get_title() == f"(c) the chain at {tk * 1e3:.1f} ms"
    prof = labelled(ad)
    s = (m.case.n_elements - np.arange(first, m.case.n_elements + 1)) * m.spacing
    assert_line(prof[f"{tk * 1e3:.1f} ms"], s, np.zeros_like(s), atol=1e-12)
    (x0,) = m.nodes(0.0)  # at release: the same straight strand, L / 2 long
    first0 = int(np.ceil((m.L / 2 + m.d_o) / m.spacing))
    s0 = (m.case.n_elements - np.arange(first0, m.case.n_elements + 1)) * m.spacing
    assert_line(prof["0 ms (release)"], s0, np.zeros_like(s0), atol=1e-12)
    assert list(prof["buckle position"].get_xdata()) == [0.2 * m.L] * 2
    assert ad.get_title() == (
        f"(d) buckling from {m.T / 4 * 1e3:.1f} ms: amplitude 5 mm, wavelength "
        f"{0.3 * m.L * 1e3:.3g} mm\n"
        "(amplitude, wavelength and buckle position where the bow grew most)"
    )


def test_wave_without_buckling_or_speeds_through_the_command(tmp_path, saved):
    path = tmp_path / "case.h5"
    gone = ("t_buckling", "buckling_position", "buckling_amplitude", "buckling_wavelength")
    m = synthetic.case_file(
        path, metrics=dict.fromkeys((*gone, "wave_speed", "wave_speed_tension"), NAN)
    )
    out = tmp_path / "w.png"
    assert _plot("wave", path, "--times-ms", "400,520", "--zoom-ms", "10", "-o", out) == 0
    assert out.is_file()
    a_map, a_zoom, ac, ad, _ = saved[0].axes
    t = m.time
    full = np.flatnonzero((t >= 0.4) & (t <= 0.52))
    near = np.flatnonzero((t >= m.t_whip_start - 0.01) & (t <= m.t_whip_end + 0.01))
    top = math.log10(rate(m, full).max())
    assert_map(a_map, m, full, top)
    assert_map(a_zoom, m, near, top)
    for ax in (a_map, a_zoom):  # the front only: no speeds to draw
        assert list(labelled(ax)) == ["front (/wave/front)"]
    assert not ac.axison and not ac.lines
    assert [x.get_text() for x in ad.texts] == [
        "no buckling: the falling strand's bow\nnever grew by 3 mm"
    ]


# ------------------------------------------------------------------ map


def test_map_heatmap_is_the_metric_grid(grid):
    study, nc = grid
    fig = maps.map_figure(io.load_dataset(nc), source=nc, x_key="opening", y_key="n")
    ax, colorbar = fig.axes
    (im,) = ax.images
    values = grid_of(study, lambda sc: synthetic.fall_ratio(sc.case))  # rows n, columns d_o
    bad = np.zeros(values.shape, dtype=bool)
    bad[0, 2] = bad[1, 2] = True  # GRID_FAILED, GRID_MISSING
    z = im.get_array()
    assert z.shape == (2, 3) and im.origin == "lower"
    assert_array_equal(np.ma.getmaskarray(z), bad)
    assert_allclose(z.data[~bad], values[~bad], rtol=1e-12)
    texts = {tuple(x.get_position()): x.get_text() for x in ax.texts}
    expected = {(i, j): f"{values[j, i]:#.3g}" for j in range(2) for i in range(3) if not bad[j, i]}
    assert texts == {**expected, (2, 0): "failed", (2, 1): "missing"}
    assert sorted((p.get_x(), p.get_y()) for p in ax.patches if p.get_hatch() == "xx") == [
        (1.5, -0.5),
        (1.5, 0.5),
    ]
    assert [x.get_text() for x in ax.get_xticklabels()] == ["0.045", "0.087", "0.128"]
    assert [x.get_text() for x in ax.get_yticklabels()] == ["0.5", "1"]
    assert ax.get_xlabel() == "opening $d_o$ [m]"
    assert ax.get_ylabel() == "dissipation exponent $n$ [–]"
    assert colorbar.get_ylabel() == "fall ratio $t_{fall}/t_{ff}$ [–]"
    assert ax.get_title() == "fall ratio $t_{fall}/t_{ff}$ — synth.nc"


@pytest.mark.slow
def test_map_lines_selection_and_zip_through_the_command(grid, saved, tmp_path):
    study, nc = grid

    def metric(value):
        return grid_of(study, lambda sc: None if sc.index == GRID_MISSING else value(sc.case))

    tension = metric(tension_ratio)
    assert (
        _plot("map", nc, "--metric", "tension_ratio", "--style", "lines", "-o", tmp_path / "l.png")
        == 0
    )
    (ax,) = saved[-1].axes
    assert [ln.get_label() for ln in ax.lines] == LABELS[:3]  # one line per d_o
    for k, ln in enumerate(ax.lines):
        assert_line(ln, [0.5, 1.0], tension[:, k])
    assert (ax.get_xlabel(), ax.get_ylabel()) == (
        "dissipation exponent $n$ [–]",
        "peak $|F_O|/(Mg)$ [–]",
    )

    fall = metric(synthetic.fall_ratio)
    assert _plot("map", nc, "--select", "n=1", "-o", tmp_path / "s.png") == 0
    (ax,) = saved[-1].axes
    (line,) = ax.lines
    assert_line(line, [0.045, 0.087, 0.128], fall[1])
    assert ax.get_xlabel() == "opening $d_o$ [m]"

    zs, znc = synthetic.sweep(
        tmp_path,
        {"opening": [0.045, 0.087, 0.128], "n": [0.5, 0.75, 1.0]},
        combine="zip",
        name="zip",
    )
    assert _plot("map", znc, "-o", tmp_path / "z.png") == 0
    (ax,) = saved[-1].axes
    (line,) = ax.lines
    assert_line(line, [0.045, 0.087, 0.128], [synthetic.fall_ratio(sc.case) for sc in zs.cases])
    assert ax.get_title() == "fall_ratio — zip.nc"


def test_map_marks_the_continuum_for_the_ideal_chain(ideal_ne):
    study, nc = ideal_ne
    fig = maps.map_figure(io.load_dataset(nc), source=nc, select={"opening": "0.045"})
    (ax,) = fig.axes
    data, continuum = ax.lines
    assert_line(data, [20, 10, 40], [synthetic.CONTINUUM + 0.5 / ne for ne in (20, 10, 40)])
    assert continuum.get_label() == "continuum (Calkin & March) 0.84721"
    assert list(continuum.get_ydata()) == [0.84721, 0.84721]


# ------------------------------------------------------------------ convergence


def test_convergence_to_the_continuum(ideal_ne):
    study, nc = ideal_ne
    fig = maps.convergence_figure(io.load_dataset(nc), source=nc)
    ax, ae = fig.axes
    ne = np.array([10, 20, 40])  # sorted, though swept 20, 10, 40
    dist = {d: 0.5 / ne + 0.3 * (d - 0.045) for d in (0.045, 0.087)}
    lines = labelled(ax)
    assert set(lines) == {*LABELS[:2], "continuum (Calkin & March) 0.84721"}
    for d, label in zip(dist, LABELS[:2], strict=True):
        assert_line(lines[label], ne, synthetic.CONTINUUM + dist[d])
    assert list(lines["continuum (Calkin & March) 0.84721"].get_ydata()) == [0.84721, 0.84721]
    for ln, d in zip(ae.lines, dist, strict=True):
        assert_line(ln, ne, dist[d], rtol=1e-9)
    for a in (ax, ae):
        assert a.get_xscale() == "log"
        assert [x.get_text() for x in a.get_xticklabels()] == ["10", "20", "40"]
        assert_allclose(a.get_xlim(), (10 / 1.15, 40 * 1.15))
    assert ae.get_yscale() == "log"
    assert ax.get_title() == "(a) fall ratio $t_{fall}/t_{ff}$ against NE"
    assert ae.get_title() == "(b) distance to continuum (Calkin & March)"
    assert ae.get_ylabel() == "|fall_ratio − reference| [–]"


def test_convergence_to_a_reference_and_to_the_finest_ne(paper_ne, saved, tmp_path):
    study, nc = paper_ne
    ne = np.array([10, 20, 40])
    ratio = synthetic.CONTINUUM + 0.5 / ne
    t_fall = ratio * study.cases[0].case.free_fall_time
    assert (
        _plot(
            "convergence", nc, "--metric", "t_fall", "--reference", "0.5", "-o", tmp_path / "c.png"
        )
        == 0
    )
    ax, ae = saved[-1].axes
    lines = labelled(ax)
    assert set(lines) == {"t_fall", "reference 0.5"}
    assert_line(lines["t_fall"], ne, t_fall)
    (err,) = ae.lines
    assert_line(err, ne, np.abs(t_fall - 0.5), rtol=1e-9)
    assert ae.get_ylabel() == "|t_fall − reference| [s]"

    fig = maps.convergence_figure(io.load_dataset(nc), source=nc)  # no continuum here
    ax, ae = fig.axes
    (line,) = ax.lines
    assert line.get_label() == "fall_ratio"
    assert_line(line, ne, ratio)
    (err,) = ae.lines  # the finest NE left out
    assert_line(err, ne[:-1], ratio[:-1] - ratio[-1], rtol=1e-9)
    assert ae.get_title() == "(b) distance to the finest NE"


# ------------------------------------------------------------------ animate


def _poster_is_frame(fig, m: synthetic.Motion, i: int, label: str) -> None:
    (ax,) = fig.axes
    t = m.time
    (chain,) = [ln for ln in ax.lines if len(ln.get_xdata()) == m.case.n_elements + 1]
    node = m.nodes(t[i])[0]
    assert_line(chain, node[:, 0], node[:, 1])
    (tip,) = [ln for ln in ax.lines if ln.get_marker() == "o"]
    assert_allclose(xy(tip), [[m.d_o, m.tip_y(t[i])]], rtol=1e-12)
    (trail,) = [ln for ln in ax.lines if ln.get_linestyle() == "--"]
    assert_line(trail, np.full(i + 1, m.d_o), m.tip_y(t[: i + 1]))
    (title,) = ax.texts
    assert title.get_text() == f"{label}\nt = {t[i] * 1e3:6.1f} ms"


@pytest.mark.slow
def test_animate_frames_and_poster(tmp_path, saved):
    path = tmp_path / "small.h5"
    m = synthetic.case_file(path, fps=50.0)  # 28 frames, every 20 ms
    out = tmp_path / "a.gif"
    assert _plot("animate", path, "-o", out, "--max-frames", "10", "--fps", "10") == 0
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == 10 and im.info["duration"] == 100
    assert (tmp_path / "a.png").is_file()
    (poster,) = saved  # the poster: the frame nearest t_fall
    _poster_is_frame(poster, m, round(m.T * 50.0), "small ($d_o$ = 0.045 m)")

    # fewer frames than --max-frames: every one; no t_fall: the poster is the last frame
    m = synthetic.case_file(tmp_path / "nofall.h5", fps=50.0, metrics={"t_fall": math.nan})
    assert _plot("animate", tmp_path / "nofall.h5", "-o", out, "--max-frames", "1000") == 0
    with Image.open(out) as im:
        assert im.n_frames == m.time.size == 28 and im.info["duration"] == 50
    _poster_is_frame(saved[1], m, m.time.size - 1, "nofall ($d_o$ = 0.045 m)")


# ------------------------------------------------------------------ Savitzky-Golay


def test_savgol_free_fall_exact():
    """y = -g t^2/2 is a polynomial of degree 2 <= order: derivatives exact to round-off."""
    from chaints.plot.kinematics import savgol_derivatives

    g, fps = 9.81, 500.0
    t = np.arange(0, 0.6 + 1e-12, 1 / fps)
    y = -0.5 * g * t**2
    ys, v, a = savgol_derivatives(t, y, window=11, order=3)
    # tolerance: 1e-9 of the largest value (round-off of the filter's convolution)
    assert np.max(np.abs(v + g * t)) < 1e-9 * g * t[-1]
    assert np.max(np.abs(a + g)) < 1e-8 * g
    assert np.max(np.abs(ys - y)) < 1e-12


def test_savgol_cubic_exact_and_smooth_signal_bounded():
    from chaints.plot.kinematics import savgol_derivatives

    fps = 2000.0
    t = np.arange(0, 0.5 + 1e-12, 1 / fps)
    y = 0.3 - 2.0 * t + 4.0 * t**2 - 7.0 * t**3
    _, v, a = savgol_derivatives(t, y, window=15, order=3)
    assert np.allclose(v, -2.0 + 8.0 * t - 21.0 * t**2, rtol=0, atol=1e-8)
    assert np.allclose(a, 8.0 - 42.0 * t, rtol=0, atol=1e-5)
    # not a polynomial: y = sin(2 pi f t), f = 10 Hz; window 11 at 2000 fps spans 5 ms,
    # order 3: interior error of dy/dt below 1e-4 relative, of d2y/dt2 below 1e-2 relative
    w = 2 * math.pi * 10
    _, v, a = savgol_derivatives(t, np.sin(w * t), window=11, order=3)
    inner = slice(20, -20)
    assert np.max(np.abs(v - w * np.cos(w * t))[inner]) < 1e-4 * w
    assert np.max(np.abs(a + w**2 * np.sin(w * t))[inner]) < 1e-2 * w**2


@pytest.mark.parametrize("window, order", [(10, 3), (1, 0), (5, 5), (11, 1)])
def test_savgol_bad_options(window, order):
    from chaints.plot.kinematics import savgol_derivatives

    t = np.linspace(0, 1, 101)
    with pytest.raises(InputError):
        savgol_derivatives(t, t**2, window, order)


def test_calkin_march_fall_ratio():
    from chaints.plot.freefall import calkin_march

    tau, y = calkin_march(4000)
    assert y[-1] == pytest.approx(-1.0)
    assert tau[-1] == pytest.approx(0.84721, abs=2e-5)


def test_continuum_marked_only_where_it_applies():
    from chaints.plot.maps import continuum_applies

    ideal = xr.Dataset(coords={"k_d": 0.0, "c_d": 0.0, "gap": 0.0, "c_air": 0.0})
    paper = xr.Dataset(coords={"k_d": 10.5e6, "c_d": 0.79e-4, "gap": 1e-3, "c_air": 0.0})
    swept = xr.Dataset(coords={"k_d": [0.0, 1.0], "c_d": 0.0, "gap": 0.0, "c_air": 0.0})
    assert continuum_applies(ideal, "fall_ratio")
    assert not continuum_applies(ideal, "t_fall")
    assert not continuum_applies(paper, "fall_ratio")
    assert not continuum_applies(swept, "fall_ratio")


# ------------------------------------------------------------------ bad inputs -> exit 2


def _one_line_error(capsys, *args, needle: str) -> None:
    assert _plot(*args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("chaints: error:") and needle in err, err


def test_missing_file(capsys, tmp_path):
    _one_line_error(capsys, "kinematics", tmp_path / "nope.h5", needle="no such file")


def test_unknown_kind(capsys, one):
    _one_line_error(capsys, "histogram", one[0], needle="unknown plot kind 'histogram'")


def test_time_outside_the_record(capsys, one):
    _one_line_error(
        capsys,
        "sequence",
        one[0],
        "--times-ms",
        "0,900",
        needle="--times-ms 900: outside the record [0, 550] ms",
    )


def test_wave_bad_window(capsys, one):
    _one_line_error(
        capsys,
        "wave",
        one[0],
        "--times-ms",
        "500",
        needle="--times-ms: the wave map takes two increasing times T0,T1 (ms)",
    )
    _one_line_error(
        capsys, "wave", one[0], "--times-ms", "501,502", needle="--times-ms: fewer than two frames"
    )


def test_dataset_without_variable(capsys, grid, tmp_path):
    nc = grid[1]
    with xr.open_dataset(nc) as ds:
        ds.drop_vars(["tip_y"]).to_netcdf(tmp_path / "no_tip.nc")
    _one_line_error(capsys, "freefall", tmp_path / "no_tip.nc", needle="no variable 'tip_y'")
    _one_line_error(capsys, "map", nc, "--metric", "nope", needle="no variable 'nope'")


def test_dataset_without_dimension(capsys, grid):
    _one_line_error(capsys, "convergence", grid[1], needle="no 'n_elements' dimension")


def test_wrong_input_type(capsys, one, grid, tmp_path):
    _one_line_error(capsys, "map", one[0], needle="needs one sweep dataset")
    _one_line_error(capsys, "energy", grid[1], needle="needs case files")
    junk = tmp_path / "junk.h5"
    junk.write_text("not hdf5")
    _one_line_error(capsys, "support", junk, needle="not an HDF5 case file")
    _one_line_error(
        capsys, "animate", one[0], "-o", tmp_path / "a.avi", needle="must end in .gif or .mp4"
    )


@pytest.mark.slow
def test_exit_status_from_the_command(tmp_path):
    """The installed command really exits 2 with one line on stderr."""
    cmd = [sys.executable, "-m", "chaints.cli", "plot", "map", str(tmp_path / "x.nc")]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0 and "no such file" in res.stderr


# ------------------------------------------------------------------ end to end (PETSc)


def _sweep(study: Path, out: Path) -> Path:
    cmd = [
        sys.executable,
        "-m",
        "chaints.cli",
        "sweep",
        str(study),
        "-o",
        str(out),
        "--no-progress",
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr + res.stdout
    (nc,) = out.glob("*.nc")
    return nc


@pytest.fixture(scope="session")
def smoke(tmp_path_factory):
    """(dataset, {(n, opening): case file}) of studies/smoke.yaml, swept into tmp."""
    out = tmp_path_factory.mktemp("smoke")
    nc = _sweep(ROOT / "studies" / "smoke.yaml", out)
    with xr.open_dataset(nc) as ds:
        files = {
            (float(n), float(d)): out / str(ds["case_file"].sel(n=n, opening=d).values)
            for n in ds["n"].values
            for d in ds["opening"].values
        }
    assert all(p.exists() for p in files.values())
    return nc, files


@pytest.fixture(scope="session")
def ne_dataset(tmp_path_factory):
    """A dataset swept over n_elements, for the convergence figure."""
    d = tmp_path_factory.mktemp("ne")
    study = d / "ne.yaml"
    study.write_text(
        textwrap.dedent("""\
        title: test convergence sweep
        base: {t_end: 0.6, stop_after_fall: 0.02, fps: 500}
        sweep:
          n_elements: [12, 24]
        """)
    )
    return _sweep(study, d / "out")


def _read(path: Path) -> tuple[dict, dict]:
    """The arrays of a case file, and its parameters with its metrics."""
    arrays = casefile.read_arrays(
        path,
        [
            "t",
            "nodes/position",
            "tip/position",
            "tip/velocity",
            "support/force",
            "wave/front",
            "energy/kinetic",
            "energy/gravity",
            "energy/axial",
            "energy/bending",
            "energy/dissipated",
        ],
    )
    s = casefile.read_summary(path)
    return arrays, {**s["params"], **s["metrics"]}


@pytest.mark.petsc
@pytest.mark.slow
def test_sequence_end_to_end(smoke, saved, tmp_path):
    f = smoke[1][(1.0, 0.045)]
    assert _plot("sequence", f, "--times-ms", "0,100,300,450", "-o", tmp_path / "seq.png") == 0
    a, _ = _read(f)
    frames = [int(np.argmin(np.abs(a["t"] - x / 1e3))) for x in (0, 100, 300, 450)]
    for ax, i in zip(saved[0].axes, frames, strict=True):
        (chain,) = [ln for ln in ax.lines if len(ln.get_xdata()) == a["nodes/position"].shape[1]]
        assert_array_equal(xy(chain), a["nodes/position"][i])


@pytest.mark.petsc
@pytest.mark.slow
def test_kinematics_end_to_end(smoke, saved, tmp_path):
    files = list(smoke[1].values())
    assert (
        _plot("kinematics", *files, "--sg-window", "7", "--sg-order", "2", "-o", tmp_path / "k.png")
        == 0
    )
    for ln, f in zip(series(saved[0].axes[0]), files, strict=True):
        a, at = _read(f)
        assert_line(
            ln,
            a["t"] / math.sqrt(2 * at["length"] / at["g"]),
            a["tip/position"][:, 1] / at["length"],
        )


@pytest.mark.petsc
@pytest.mark.slow
def test_freefall_end_to_end(smoke, saved, tmp_path):
    nc = smoke[0]
    assert _plot("freefall", nc, "-o", tmp_path / "ff.png") == 0
    with xr.open_dataset(nc) as ds:
        tip = ds["tip_y"].stack(_case=("n", "opening")).transpose("_case", "t").values
        L = ds["length"].item()
        x = ds["t"].values / math.sqrt(2 * L / ds["g"].item())
    for ln, y in zip(series(saved[0].axes[0]), tip, strict=True):
        assert_line(ln, x, y / L)


@pytest.mark.petsc
@pytest.mark.slow
def test_support_end_to_end(smoke, saved, tmp_path):
    f = smoke[1][(1.0, 0.045)]
    assert _plot("support", f, "-o", tmp_path / "s.png") == 0
    a, at = _read(f)
    F = a["support/force"] / (at["mass"] * at["g"])
    line = labelled(saved[0].axes[0])["$|F_O|/(Mg)$"]
    assert_line(line, a["t"] * 1e3, np.hypot(F[:, 0], F[:, 1]))


@pytest.mark.petsc
@pytest.mark.slow
def test_energy_end_to_end(smoke, saved, tmp_path):
    f = smoke[1][(0.5, 0.045)]
    assert _plot("energy", f, "-o", tmp_path / "e.png") == 0
    a, _ = _read(f)
    ug = a["energy/gravity"]
    line = labelled(saved[0].axes[0])["gravitational energy released $-\\Delta U_g$"]
    assert_line(line, a["t"] * 1e3, -(ug - ug[0]) * 1e3)


@pytest.mark.petsc
@pytest.mark.slow
def test_phases_end_to_end(smoke, saved, tmp_path):
    f = smoke[1][(1.0, 0.045)]
    assert _plot("phases", f, "-o", tmp_path / "p.png") == 0
    a, at = _read(f)
    ah, _, av, _ = saved[0].axes
    assert_line(labelled(av)["tip speed $|v|$"], a["t"] * 1e3, np.hypot(*a["tip/velocity"].T))
    assert spans(ah)[0][:2] == pytest.approx((at["t_whip_start"] * 1e3, at["t_whip_end"] * 1e3))


@pytest.mark.petsc
@pytest.mark.slow
def test_wave_end_to_end(smoke, saved, tmp_path):
    f = smoke[1][(1.0, 0.045)]
    assert _plot("wave", f, "-o", tmp_path / "w.png") == 0
    a, _ = _read(f)
    line = labelled(saved[0].axes[0])["front (/wave/front)"]
    assert_line(line, a["t"] * 1e3, a["wave/front"])


@pytest.mark.petsc
@pytest.mark.slow
def test_map_end_to_end(smoke, saved, tmp_path):
    nc = smoke[0]
    assert _plot("map", nc, "--x", "opening", "--y", "n", "-o", tmp_path / "m.png") == 0
    with xr.open_dataset(nc) as ds:
        expected = ds["fall_ratio"].transpose("n", "opening").values
        ok = ds["status"].transpose("n", "opening").values == "ok"
    z = saved[0].axes[0].images[0].get_array()
    assert_array_equal(np.ma.getmaskarray(z), ~ok)
    assert_array_equal(z.data[ok], expected[ok])


@pytest.mark.petsc
@pytest.mark.slow
def test_convergence_end_to_end(ne_dataset, saved, tmp_path):
    assert _plot("convergence", ne_dataset, "-o", tmp_path / "c.png") == 0
    with xr.open_dataset(ne_dataset) as ds:
        ne, ratio = ds["n_elements"].values, ds["fall_ratio"].values
    assert_line(labelled(saved[0].axes[0])["fall_ratio"], ne, ratio)


@pytest.mark.petsc
@pytest.mark.slow
def test_animate_end_to_end(smoke, saved, tmp_path):
    f = smoke[1][(1.0, 0.045)]
    out = tmp_path / "a.gif"
    assert _plot("animate", f, "-o", out, "--max-frames", "25") == 0
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == 25
    a, at = _read(f)
    i = int(np.argmin(np.abs(a["t"] - at["t_fall"])))
    (chain,) = [
        ln for ln in saved[0].axes[0].lines if len(ln.get_xdata()) == a["nodes/position"].shape[1]
    ]
    assert_array_equal(xy(chain), a["nodes/position"][i])


# ------------------------------------------------------------------ fit (a fit's report)

FIT_PARAMETERS = {
    "c_d": {"min": 1e-5, "max": 1e-3, "log": True},
    "t_offset": {"min": -0.005, "max": 0.005},
}
#: (stage, status, unit coordinates) of the runs of the synthetic fit; run 3 failed
FIT_RUNS = [
    ("design", "ok", (0.2, 0.3)),
    ("design", "ok", (0.8, 0.6)),
    ("tao", "ok", (0.5, 0.5)),
    ("tao", "failed", (0.9, 0.1)),
    ("derivative", "ok", (0.501, 0.5)),
    ("jacobian", "ok", (0.5, 0.5)),
]


def fit_report(folder: Path, *, with_x: bool = True, sigma: float | None = 1e-3):
    """A fit's output folder with a synthetic report (``chaints.calibration.report.write``): a
    parabolic fall filmed at 21 frames, six runs (one failed), the last one the best."""
    from chaints.calibration import report as fitreport
    from chaints.calibration import spec as fitspec
    from chaints.calibration.runs import Evaluation, Solution
    from chaints.calibration.track import Track

    folder.mkdir(parents=True, exist_ok=True)
    t = np.linspace(0.0, 0.1, 21)
    track = Track(t=t, y=-4.9 * t**2, x=0.045 + 0.1 * t if with_x else None)
    fitspec.write_track(folder / "track.csv", track)
    data = {"track": "track.csv", "fit": FIT_PARAMETERS}
    if sigma is not None:
        data["sigma"] = sigma
    spec = fitspec.FitFile.parse(data, base_dir=folder).spec()
    m = len(t) * len(track.components)
    rng = np.random.default_rng(1)
    history = []
    for i, (stage, status, u) in enumerate(FIT_RUNS):
        miss = 10.0 if status == "failed" else 1e-3 * (1 + abs(i - 5)) * rng.standard_normal(m)
        r = np.full(m, 1.0) * miss / spec.scale
        history.append(
            Evaluation(
                index=i,
                stage=stage,
                u=np.array(u),
                values=spec.values(u),
                status=status,
                reason="diverged" if status == "failed" else "",
                cost=0.5 * float(r @ r),
                residual=r,
                wall=1.0,
            )
        )
    k = len(spec.names)
    cov = np.diag([1e-12, 4e-8])
    solution = Solution(
        best=history[-1],
        jacobian=np.ones((m, k)),
        covariance=cov,
        correlation=np.eye(k),
        status="CONVERGED_GRTOL",
        converged=True,
        tao_type="pounders",
        iterations=5,
        wall=1.0,
    )
    fitreport.write(folder / "fit.nc", spec, history, solution)
    with xr.open_dataset(folder / "fit.nc") as ds:
        return ds.load()


@pytest.mark.slow
def test_fit_figure_through_the_command_from_the_folder(tmp_path, saved, capsys):
    folder = tmp_path / "fit_out"
    ds = fit_report(folder)
    assert _plot("fit", folder) == 0
    out = folder / "fit.png"
    assert capsys.readouterr().out.strip() == f"written: {out}"
    with Image.open(out) as im:
        assert im.format == "PNG"
    fig = saved[0]
    ay, ax_, ar, ac = fig.axes  # y, x, residuals, cost
    ms = ds["t"].values * 1e3
    assert_line(labelled(ay)["best-fit model y"], ms, ds["model_y"].values)
    assert_line(labelled(ay)["filmed tip y"], ms, ds["track_y"].values)
    assert_line(labelled(ax_)["best-fit model x"], ms, ds["model_x"].values)
    res = {ln.get_label().split(":")[0]: ln for ln in ar.lines if "rms" in ln.get_label()}
    assert_line(res["y"], ms, ds["residual_y"].values * 1e3)
    assert_line(res["x"], ms, ds["residual_x"].values * 1e3)
    # the +-sigma band: sigma = 1 mm
    (band,) = ar.patches
    ys = band.get_patch_transform().transform(band.get_path().vertices)[:, 1]
    assert_allclose([ys.min(), ys.max()], [-1.0, 1.0], rtol=1e-12)
    # the cost panel: each ok run under its stage, the failed one a cross of its own
    assert ac.get_yscale() == "log"
    cost, stage = ds["cost"].values, ds["stage"].values
    lines = labelled(ac)
    failed = lines["failed"]
    assert failed.get_marker() == "x" and failed.get_linestyle() == "None"
    assert_line(failed, [3], [cost[3]])
    for name in ("design", "tao", "derivative", "jacobian"):
        idx = [i for i in range(len(cost)) if stage[i] == name and i != 3]
        assert_line(lines[name], idx, cost[idx])
    assert lines["failed"].get_color() not in {lines[n].get_color() for n in ("design", "tao")}
    assert_line(lines["best"], [5], [cost[5]])
    # the text: every parameter with its value, sigma and units, and the status
    head = fig._suptitle.get_text()
    assert "CONVERGED_GRTOL" in head and "pounders" in head and "1 failed" in head
    c_d = float(ds["c_d_fit"])
    units = io.units_text(ds["c_d_fit"].attrs["units"])
    assert f"$c_d$ = ({c_d / 1e-4:.3f} ± 0.010)·10$^{{-4}}$ {units}," in head, head
    assert "$t_{offset}$ = (0.0 ± 2.0)·10$^{-4}$ s" in head, head


def test_fit_figure_without_x_from_the_report(tmp_path, saved, capsys):
    ds = fit_report(tmp_path / "fit_out", with_x=False, sigma=None)
    nc = tmp_path / "fit_out" / "fit.nc"
    assert _plot("fit", nc) == 0
    out = tmp_path / "fit_out" / "fit_fit.png"
    assert capsys.readouterr().out.strip() == f"written: {out}" and out.is_file()
    ay, ar, ac = saved[0].axes
    assert_line(labelled(ay)["best-fit model y"], ds["t"].values * 1e3, ds["model_y"].values)
    assert not ar.patches  # sigma estimated: no band
    assert [ln.get_label().split(":")[0] for ln in ar.lines if "rms" in ln.get_label()] == ["y"]
    assert "failed" in labelled(ac)
    assert "σ estimated from the residuals" in saved[0]._suptitle.get_text()


def test_fit_shades_the_best_runs_phases_on_film_time(tmp_path, saved):
    folder = tmp_path / "fit_out"
    ds = fit_report(folder)
    m = synthetic.case_file(folder / "best.h5")
    fig = fit.figure(fit.load(folder))
    off = float(ds["t_offset_fit"])
    ws, we = m.t_whip_start, m.t_whip_end
    got = spans(fig.axes[0])
    assert [c for *_, c in got] == [WHIPPING, REBOUNDING]
    expected = (np.array([[ws, we], [we, m.time[-1]]]) + off) * 1e3
    assert_allclose([s[:2] for s in got], expected, rtol=1e-12)


def test_fit_offset_fixed_comes_from_the_definition(tmp_path):
    fit_report(tmp_path / "f")
    with xr.open_dataset(tmp_path / "f" / "fit.nc") as ds:
        ds = ds.load()
    ds = ds.drop_vars(["t_offset_fit"])
    ds.attrs["fit_definition"] = '{"t_offset": 0.0125}'
    assert fit.FitData(tmp_path / "f" / "fit.nc", ds).t_offset == 0.0125


@pytest.mark.parametrize(
    "value, sigma, text",
    [
        (7.912e-5, 1.23e-6, "(7.91 ± 0.12)·10$^{-5}$"),
        (0.8123, 0.0234, "0.812 ± 0.023"),
        (12.34, 4.5, "12.3 ± 4.5"),
        (0.5, math.nan, "0.5 ± ?"),
    ],
)
def test_fit_value_text(value, sigma, text):
    assert fit.value_text(value, sigma) == text


def test_fit_bad_inputs(capsys, tmp_path, one):
    empty = tmp_path / "empty"
    empty.mkdir()
    _one_line_error(capsys, "fit", empty, needle=f"{empty}: folder has no fit.nc")
    _one_line_error(capsys, "fit", tmp_path / "nope", needle="no such file or folder")
    _one_line_error(capsys, "fit", one[0], needle="is a case file")
    _one_line_error(capsys, "fit", empty, empty, needle="takes one fit's output folder")
    assert not (empty / "fit.png").exists()
