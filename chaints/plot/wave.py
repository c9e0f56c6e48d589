"""The transverse wave the whip sends up the chain, and the buckle before it (paper Fig. 14).

(a) Space-time map of the bending rate: colour ``log10 |thetadot|`` (eq. 21,
    :func:`chaints.model.wave.turn_rate`) at the interior nodes, against time and
    their arc length from the tip, from ``zoom_ms`` before t_whip_start (t_fall
    without it) to the end of the record, or over ``times_ms`` = T0,T1. The
    colour is floored :data:`DECADES` decades below the map's peak. Over it the
    front (``/wave/front``) and, over the whip window, the least-squares line
    through the front's frames there: slope ``wave_speed``, through their mean
    point. The line of slope ``wave_speed_tension`` (eq. 24, sqrt(N / mu) at
    the front) goes through the same point.
(b) The same, from ``zoom_ms`` before t_whip_start to ``zoom_ms`` after t_whip_end.
(c) The chain at the frame nearest t_buckling, x stretched: its falling strand
    (:func:`chaints.model.buckling.strand_deviation`), the strand's chord, and the
    point ``buckling_position`` from the tip.
(d) The strand's distance from its chord against arc length from the tip, at
    that frame and at release, ``buckling_position`` marked.

``buckling_amplitude``, ``_wavelength`` and ``_position`` are measured at the
frame where the bow has grown most, later than t_buckling (its onset); the
position is an arc length from the tip, nearly a material point, so it is
marked on the onset's frame. Without t_buckling, (c) and (d) say so.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InputError
from ..model.buckling import THRESHOLD, strand_deviation
from ..model.wave import arc_from_tip, turn_rate
from . import style
from .io import CaseData

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

DEFAULT_ZOOM_MS = 5.0
DECADES = 4.0  # colour range of the map below its peak
FRONT: dict[str, Any] = {"color": style.COLORS[2], "linestyle": "-", "linewidth": 1.5}
FIT: dict[str, Any] = {"color": "white", "linestyle": "--", "linewidth": 1.5}
TENSION: dict[str, Any] = {"color": "white", "linestyle": ":", "linewidth": 1.5}


def anchor(case: CaseData) -> float:
    """Where the wave starts [s]: t_whip_start, else t_fall, else the start of the record."""
    for key in ("t_whip_start", "t_fall"):
        if not math.isnan(value := case.metric(key)):
            return value
    return float(case.time[0])


def windows(
    case: CaseData, times_ms: Sequence[float] | None, zoom_ms: float
) -> tuple[tuple[float, float], tuple[float, float]]:
    """(start, end) [s] of the map (a) and of the zoom (b), within the record."""
    t0, t1 = float(case.time[0]), float(case.time[-1])
    a, zoom = anchor(case), zoom_ms / 1e3
    if times_ms:
        if len(times_ms) != 2 or not times_ms[0] < times_ms[1]:
            raise InputError("--times-ms: the wave map takes two increasing times T0,T1 (ms)")
        full = times_ms[0] / 1e3, times_ms[1] / 1e3
    else:
        full = a - zoom, t1
    end = case.metric("t_whip_end")
    near = a - zoom, (a if math.isnan(end) else end) + zoom
    return (max(full[0], t0), min(full[1], t1)), (max(near[0], t0), min(near[1], t1))


def _frames(t: np.ndarray, window: tuple[float, float], option: str) -> np.ndarray:
    k = np.flatnonzero((t >= window[0]) & (t <= window[1]))
    if k.size < 2:
        raise InputError(
            f"{option}: fewer than two frames in {window[0] * 1e3:g}-{window[1] * 1e3:g} ms"
        )
    return k


def rate_map(case: CaseData, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time [ms], arc length from the tip [m] and ``|thetadot|`` [rad/s] at the interior nodes
    of ``frames``, each (frames, NE - 1)."""
    X, V = case["nodes/position"][frames], case["nodes/velocity"][frames]
    s = arc_from_tip(X)[:, 1:-1]
    return np.broadcast_to(case.time[frames, None] * 1e3, s.shape), s, np.abs(turn_rate(X, V))


def front_lines(case: CaseData) -> list[tuple[np.ndarray, np.ndarray, dict, str]]:
    """(x [ms], y [m], style, label) of the fitted front and the eq. 24 line over the whip
    window, both through the front's mean point there; none when the metric is NaN."""
    t, front = case.time, case["wave/front"]
    t0, t1 = case.metric("t_whip_start"), case.metric("t_whip_end")
    sel = (t >= t0) & (t <= t1) & np.isfinite(front)
    if not sel.any():
        return []
    t_mean, s_mean = float(np.mean(t[sel])), float(np.mean(front[sel]))
    x = np.array([t0, t1])
    out = []
    for key, look, label in (
        ("wave_speed", FIT, "fit over the whip: c = {:.3g} m/s"),
        ("wave_speed_tension", TENSION, "eq. 24: $\\sqrt{{N/\\mu}}$ = {:.3g} m/s"),
    ):
        c = case.metric(key)
        if not math.isnan(c):
            out.append((x * 1e3, s_mean + c * (x - t_mean), look, label.format(c)))
    return out


def _map_panel(ax: Axes, case: CaseData, data: tuple[np.ndarray, ...], norm):
    """Draw (a) or (b) from the :func:`rate_map` ``data``; returns the colour mesh."""
    ms, s, rate = data
    c = np.log10(np.maximum(rate, 10.0**norm.vmin))  # the floor: zeros have no logarithm
    mesh = ax.pcolormesh(ms, s, c, shading="gouraud", cmap=style.CMAP, norm=norm, rasterized=True)
    ax.plot(case.time * 1e3, case["wave/front"], label="front (/wave/front)", **FRONT)
    for x, y, look, label in front_lines(case):
        ax.plot(x, y, label=label, **look)
    ax.set_xlim(ms[0, 0], ms[-1, 0])
    ax.set_ylim(float(s.min()), float(s.max()))
    ax.grid(False)
    return mesh


def _buckle_panels(ac: Axes, ad: Axes, case: CaseData) -> None:
    """(c) and (d) of the module docstring."""
    t_b = case.metric("t_buckling")
    if math.isnan(t_b):
        ac.axis("off")
        ad.text(
            0.5,
            0.5,
            f"no buckling: the falling strand's bow\nnever grew by {THRESHOLD * 1e3:g} mm",
            ha="center",
            va="center",
            transform=ad.transAxes,
        )
        ad.set_title("(d) buckling of the falling strand")
        return
    t, X = case.time, case["nodes/position"]
    k = int(np.argmin(np.abs(t - t_b)))
    x = X[k]
    arc = arc_from_tip(x)
    pos = case.metric("buckling_position")
    ac.plot(x[:, 0], x[:, 1], color="#999999", linestyle="-", linewidth=1.0, label="chain")
    ac.plot(0.0, 0.0, marker=(3, 0, 180), color="black", markersize=6, linestyle="none")
    ac.set_title(f"(c) the chain at {t[k] * 1e3:.1f} ms")
    ac.set(xlabel="x [m] (stretched)", ylabel="y [m]")
    ad.set_title(
        f"(d) buckling from {t_b * 1e3:.1f} ms: amplitude "
        f"{case.metric('buckling_amplitude') * 1e3:.3g} mm, wavelength "
        f"{case.metric('buckling_wavelength') * 1e3:.3g} mm\n"
        "(amplitude, wavelength and buckle position where the bow grew most)",
        fontsize=9,
    )
    ad.set(xlabel="arc length from the tip [m]", ylabel="distance from the chord [mm]")
    strand = strand_deviation(x)
    if strand is None:
        ad.text(0.5, 0.5, "no falling strand at this frame", ha="center", transform=ad.transAxes)
        return
    start, dev = strand
    ac.plot(
        x[start:, 0],
        x[start:, 1],
        color="black",
        linestyle="-",
        linewidth=2.0,
        label="falling strand",
    )
    ac.plot(*x[[start, -1]].T, color=style.COLORS[1], linestyle="--", linewidth=1.2, label="chord")
    if not math.isnan(pos):
        # arc_from_tip falls along the nodes: interpolate on the reversed chain
        point = [np.interp(pos, arc[::-1], x[::-1, j]) for j in (0, 1)]
        ac.plot(*point, marker="D", color=style.COLORS[2], linestyle="none", label="buckle")
        ad.axvline(
            pos, color=style.COLORS[2], linestyle="--", linewidth=1.2, label="buckle position"
        )
    ac.legend(loc="lower left", fontsize=7.5)
    ad.plot(arc[start:], dev * 1e3, color="black", linestyle="-", label=f"{t[k] * 1e3:.1f} ms")
    rest = strand_deviation(X[0])
    if rest is not None:
        ad.plot(
            arc_from_tip(X[0])[rest[0] :],
            rest[1] * 1e3,
            color="#777777",
            linestyle=":",
            label=f"{t[0] * 1e3:.0f} ms (release)",
        )
    ad.axhline(0.0, color="#777777", linewidth=0.6)
    ad.legend(loc="best")


def figure(
    case: CaseData,
    *,
    times_ms: Sequence[float] | None = None,
    zoom_ms: float = DEFAULT_ZOOM_MS,
    **_,
) -> Figure:
    """The four panels of the module docstring."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize

    full, near = windows(case, times_ms, zoom_ms)
    frames = _frames(case.time, full, "--times-ms")
    zoom = _frames(case.time, near, "--zoom-ms")
    data = rate_map(case, frames)
    peak = float(np.max(data[2]))
    top = math.log10(peak) if peak > 0 else 0.0
    norm = Normalize(top - DECADES, top)
    with style.figure_style():
        fig, ax = plt.subplot_mosaic(
            [["map", "map", "zoom"], ["chain", "dev", "dev"]],
            figsize=(10.0, 7.5),
            constrained_layout=True,
            gridspec_kw={"height_ratios": [1.2, 1]},
        )
        mesh = _map_panel(ax["map"], case, data, norm)
        _map_panel(ax["zoom"], case, rate_map(case, zoom), norm)
        bar = fig.colorbar(mesh, ax=[ax["map"], ax["zoom"]], pad=0.01)
        bar.set_label("$\\log_{10}|\\dot\\theta|$ [rad s$^{-1}$]")
        ax["map"].set(
            xlabel="time $t$ [ms]",
            ylabel="arc length from the tip [m]",
            title=f"(a) {case.label}: bending rate along the chain",
        )
        ax["zoom"].set(xlabel="time $t$ [ms]", title=f"(b) the whip ± {zoom_ms:g} ms")
        ax["zoom"].legend(loc="upper left", fontsize=7.5)
        _buckle_panels(ax["chain"], ax["dev"], case)
    return fig


def plot(case: CaseData, output: str | Path, **options) -> Path:
    """Write :func:`figure` to ``output``."""
    return style.save(figure(case, **options), output)
