"""Tip kinematics, paper Figs. 10-13: position, velocity and acceleration of the tip P.

Four panels, several cases overlaid (Fig. 13 when more than one input):

(a) y/L against t / t_ff with the free fall y_ff/L = -(t/t_ff)^2 (eq. 23),
    t_ff = sqrt(2 L / g);
(b) y/L against t [s];
(c) vertical velocity dy/dt [m/s] against t, with free fall -g t;
(d) vertical acceleration over g against t, with free fall -1.

Velocity and acceleration are computed, as in the paper, from the tip
heights at the output frames by Savitzky-Golay filtering
(``scipy.signal.savgol_filter`` with ``deriv = 1, 2`` and ``delta`` = the
frame interval 1/fps; window length in frames and polynomial order are
options). The solver's own values (``/tip/velocity``, and
``/tip/acceleration`` from the model forces) are overlaid as thin lines
(by default for a single case only). Panel (d) has a symmetric-log axis,
linear within +-5 g and logarithmic beyond, because the whip's acceleration
(thousands of g over a fraction of a millisecond) would otherwise flatten
the unfolding, where the tip accelerates at a few g.

Phase shading (docs/model.md, 'Phases and what to measure'; paper section
4), from the case file's ``/metrics`` (:func:`chaints.plot.phases.phases`):

* unfolding   0 <= t < t_whip_start      (white, no shading)
* whipping    t_whip_start <= t <= t_whip_end (the tip's velocity within
                                           45 degrees of horizontal, around
                                           t_fall; mid grey)
* rebounding  t_whip_end < t <= t_end    (light grey)

A metric that is NaN (the run did not reach that phase) ends the shading
there. Shading is drawn for a single case; with several cases each case's
t_fall is marked by a vertical line in that case's line style instead.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.signal import savgol_filter

from ..errors import InputError
from . import style
from .io import CaseData
from .phases import shade_phases

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DEFAULT_WINDOW = 11  # frames: 5.5 ms at the paper's 2000 fps
DEFAULT_ORDER = 3
ACC_LINEAR = 5.0  # panel (d) is linear in [-5 g, 5 g], logarithmic beyond


def _decade_above(x: float) -> float:
    """The smallest 1, 2 or 5 times a power of ten that is >= max(x, ACC_LINEAR)."""
    x = max(float(x), ACC_LINEAR)
    e = math.floor(math.log10(x))
    for m in (1, 2, 5, 10):
        if m * 10**e >= x:
            return m * 10**e
    return 10 ** (e + 1)


# ---------------------------------------------------------------- phases


def phase_note(case: CaseData) -> str:
    start, end = case.metric("t_whip_start"), case.metric("t_whip_end")
    return (
        f"shaded: whipping {start * 1e3:.1f}–{end * 1e3:.1f} ms (dark), "
        f"rebounding > {end * 1e3:.1f} ms (light)"
    )


# ---------------------------------------------------------------- Savitzky-Golay


def frame_interval(t: np.ndarray) -> float:
    """The constant frame interval of ``t``; InputError if frames are not evenly spaced."""
    dt = np.diff(np.asarray(t, dtype=float))
    if dt.size == 0:
        raise InputError("need at least two frames")
    delta = float(np.median(dt))
    if delta <= 0 or np.max(np.abs(dt - delta)) > 1e-6 * delta + 1e-12:
        raise InputError("frames are not evenly spaced: Savitzky-Golay needs a constant frame rate")
    return delta


def savgol_derivatives(
    t: np.ndarray, y: np.ndarray, window: int = DEFAULT_WINDOW, order: int = DEFAULT_ORDER
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smoothed y, dy/dt and d2y/dt2 at the frames (``savgol_filter``, delta = frame interval).

    The filter fits a polynomial of degree ``order`` over ``window`` frames
    (odd) and differentiates it, so a trajectory that is a polynomial of degree
    <= ``order`` is differentiated exactly (to round-off), the edges included
    (``mode='interp'``).
    """
    window, order = int(window), int(order)
    if window % 2 == 0 or window < 3:
        raise InputError(f"--sg-window {window}: must be an odd number of frames >= 3")
    if not 0 < order < window:
        raise InputError(f"--sg-order {order}: must be in [1, {window - 1}] for window {window}")
    if order < 2:
        raise InputError(f"--sg-order {order}: must be >= 2 to give an acceleration")
    y = np.asarray(y, dtype=float)
    if window > y.size:
        raise InputError(f"--sg-window {window}: longer than the record ({y.size} frames)")
    delta = frame_interval(t)
    ys = savgol_filter(y, window, order, deriv=0, mode="interp")
    v = savgol_filter(y, window, order, deriv=1, delta=delta, mode="interp")
    a = savgol_filter(y, window, order, deriv=2, delta=delta, mode="interp")
    return ys, v, a


# ---------------------------------------------------------------- figure


def figure(
    cases: Sequence[CaseData],
    *,
    sg_window: int = DEFAULT_WINDOW,
    sg_order: int = DEFAULT_ORDER,
    solver: bool | None = None,
    **_,
) -> Figure:
    """Figs. 10-13: the four kinematic panels for one or several cases.

    ``solver`` (overlay the solver's own values) defaults to True for one case
    and False for several (the overlay of several noisy accelerations hides
    the filtered curves).
    """
    import matplotlib.pyplot as plt

    if solver is None:
        solver = len(cases) == 1

    with style.figure_style():
        fig, axes = plt.subplots(2, 2, figsize=(7.5, 6.0), constrained_layout=True)
        (ax_a, ax_b), (ax_c, ax_d) = axes
        single = len(cases) == 1
        t_max = max(float(c.time[-1]) for c in cases)
        tau_max = max(float(c.time[-1]) / c.t_ff for c in cases)

        # free-fall references (per the first case's L and g)
        c0 = cases[0]
        tau = np.linspace(0, tau_max, 200)
        tt = np.linspace(0, t_max, 200)
        ff = dict(color="#777777", linestyle=(0, (2, 2)), linewidth=1.2, label="free fall")
        ax_a.plot(tau, -(tau**2), **ff)
        ax_b.plot(tt, -0.5 * c0.g * tt**2 / c0.length, **ff)
        ax_c.plot(tt, -c0.g * tt, **ff)
        ax_d.axhline(-1.0, **ff)

        acc_range = [np.inf, -np.inf]
        solver_peaks = []
        for k, c in enumerate(cases):
            s = style.series(k)
            t = c.time
            y = c["tip/position"][:, 1]
            ys, v, a = savgol_derivatives(t, y, sg_window, sg_order)
            L, g = c.length, c.g
            ax_a.plot(t / c.t_ff, y / L, label=c.label, **s)
            ax_b.plot(t, y / L, label=c.label, **s)
            ax_c.plot(t, v, label="Savitzky–Golay" if single else c.label, **s)
            ax_d.plot(t, a / g, **s)
            acc_range = [
                min(acc_range[0], float(np.min(a / g))),
                max(acc_range[1], float(np.max(a / g))),
            ]
            if solver:
                thin = dict(color=s["color"], linestyle="-", linewidth=0.6, alpha=0.6)
                ax_c.plot(t, c["tip/velocity"][:, 1], label="solver", **thin)
                a_solver = c["tip/acceleration"][:, 1] / g
                ax_d.plot(t, a_solver, **thin)
                solver_peaks.append(a_solver[int(np.argmax(np.abs(a_solver)))])
            if not single and not math.isnan(c.metric("t_fall")):
                for ax, scale in ((ax_a, 1 / c.t_ff), (ax_b, 1), (ax_c, 1), (ax_d, 1)):
                    ax.axvline(
                        c.metric("t_fall") * scale,
                        color=s["color"],
                        linestyle=s["linestyle"],
                        linewidth=0.8,
                        alpha=0.7,
                    )
        if single:
            shade_phases(ax_a, c0, scale=1 / c0.t_ff)
            for ax in (ax_b, ax_c, ax_d):
                shade_phases(ax, c0)

        # symmetric-log scale: linear within +-ACC_LINEAR g (the unfolding, where the tip
        # accelerates faster than g), logarithmic beyond (the whip's thousands of g)
        lo, hi = acc_range
        for peak in solver_peaks:
            lo, hi = min(lo, peak), max(hi, peak)
        ax_d.set_yscale("symlog", linthresh=ACC_LINEAR, linscale=1.5)
        ylo, yhi = -_decade_above(-lo), _decade_above(hi)
        ax_d.set_ylim(ylo, yhi)
        from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator

        ticks = [v for v in (-1e4, -1e3, -1e2, -5, -1, 5, 1e2, 1e3, 1e4) if ylo <= v <= yhi]
        ax_d.yaxis.set_major_locator(FixedLocator(ticks))
        ax_d.yaxis.set_minor_locator(NullLocator())
        ax_d.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}".replace("-", "\u2212")))
        ax_a.set(
            xlabel="normalised time $t/\\sqrt{2L/g}$ [–]",
            ylabel="tip height $y/L$ [–]",
            title="(a) tip height vs. free fall",
            xlim=(0, tau_max),
        )
        ax_b.set(
            xlabel="time $t$ [s]",
            ylabel="tip height $y/L$ [–]",
            title="(b) tip height",
            xlim=(0, t_max),
        )
        ax_c.set(
            xlabel="time $t$ [s]",
            ylabel="vertical velocity $\\dot y$ [m s$^{-1}$]",
            title="(c) vertical velocity",
            xlim=(0, t_max),
        )
        ax_d.set(
            xlabel="time $t$ [s]",
            ylabel="vertical acceleration $\\ddot y/g$ [–]",
            title="(d) vertical acceleration (linear within ±5, log beyond)",
            xlim=(0, t_max),
        )
        ax_a.legend(loc="lower left")
        if single:
            ax_c.legend(loc="lower right")
        note = (
            f"velocity, acceleration: Savitzky–Golay on the frames, window {sg_window} frames, "
            f"order {sg_order}" + ("; thin lines: the solver's own values" if solver else "")
        )
        if single:
            note += "\n" + phase_note(c0)
        else:
            note += "; vertical lines: each case's $t_{fall}$"
        fig.suptitle(note, fontsize=8, y=-0.01, va="top")
    return fig


def plot(cases: Sequence[CaseData], output: str | Path, **options) -> Path:
    """Write :func:`figure` to ``output``."""
    return style.save(figure(cases, **options), output)
