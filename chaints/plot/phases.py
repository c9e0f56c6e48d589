"""Phases of the fall (paper section 4): tip height and speed against time, every event marked.

Left: the whole record; right: a zoom on the whip, from ``zoom_ms`` before the
first of t_vmax, t_whip_start, t_fall, t_whip_end to ``zoom_ms`` after the
last, frames as dots. Top: the tip height y; bottom: the tip speed ``|v|`` and the
vertical velocity v_y, the solver's (``/tip/velocity``). The phases, from the
case file's ``/metrics``:

* unfolding   0 <= t < t_whip_start (white);
* whipping    t_whip_start <= t <= t_whip_end: the tip's velocity within 45
              degrees of horizontal (mid grey);
* rebounding  t > t_whip_end (light grey).

A NaN boundary ends the shading there (without t_whip_end the whipping lasts
to the end of the record); the kinematics, support and energy figures shade
the same phases. Every event of :data:`EVENTS` is a dotted vertical
line in each panel, named on a top axis where the names can be read: the
whip's four (:data:`WHIP_EVENTS`) in the zoom, the others in the whole
record. Markers: the lowest point (t_fall, y_tip_min), the peak speed
(t_vmax, v_tip_max) and the rebound apex (t_rebound_apex, y_tip_min +
rebound_height), the rebound height drawn as a double arrow up from y_tip_min.
NaN events are not drawn. Below the figure: the events' times and the case
file's notes (the phases the run did not reach).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import style
from .io import CaseData

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: event metric -> its name on the figure, in the order of a fall
EVENTS = {
    "t_buckling": "$t_{buckling}$",
    "t_vmax": "$t_{vmax}$",
    "t_whip_start": "$t_{whip,start}$",
    "t_fall": "$t_{fall}$",
    "t_whip_end": "$t_{whip,end}$",
    "t_rebound_apex": "$t_{apex}$",
}
#: the events the zoom is about (milliseconds apart: unreadable on the whole record)
WHIP_EVENTS = ("t_vmax", "t_whip_start", "t_fall", "t_whip_end")
DEFAULT_ZOOM_MS = 5.0
EVENT_LINE: dict[str, Any] = {"color": "#333333", "linestyle": ":", "linewidth": 0.9}
MARKER: dict[str, Any] = {
    "color": "black",
    "markerfacecolor": "white",
    "markersize": 6,
    "linestyle": "none",
}


def phases(case: CaseData) -> list[tuple[str, float, float]]:
    """(name, start, end) of the phases present in the record, per the module docstring."""
    t0, t1 = float(case.time[0]), float(case.time[-1])
    start, end = case.metric("t_whip_start"), case.metric("t_whip_end")
    first = next((b for b in (start, end) if not math.isnan(b)), t1)
    out = [("unfolding", t0, min(first, t1))]
    if not math.isnan(start) and start < t1:
        out.append(("whipping", start, t1 if math.isnan(end) else min(end, t1)))
    if not math.isnan(end) and end < t1:
        out.append(("rebounding", end, t1))
    return out


def events(case: CaseData) -> dict[str, float]:
    """The events of :data:`EVENTS` inside the record [s], by metric name (NaN ones left out)."""
    t0, t1 = float(case.time[0]), float(case.time[-1])
    return {k: v for k in EVENTS if t0 <= (v := case.metric(k)) <= t1}


def zoom_window(case: CaseData, zoom_ms: float) -> tuple[float, float] | None:
    """(start, end) [s] of the zoom, within the record; None when no whip event is."""
    whip = [v for k, v in events(case).items() if k in WHIP_EVENTS]
    if not whip:
        return None
    t0, t1 = float(case.time[0]), float(case.time[-1])
    return max(min(whip) - zoom_ms / 1e3, t0), min(max(whip) + zoom_ms / 1e3, t1)


def _limits(values: list[np.ndarray], inside: np.ndarray) -> tuple[float, float]:
    """y limits of the zoom: the curves' range over the frames ``inside``, 8 % margins."""
    lo = min(float(np.min(v[inside])) for v in values)
    hi = max(float(np.max(v[inside])) for v in values)
    pad = 0.08 * (hi - lo) or 0.05 * max(abs(hi), 1.0)
    return lo - pad, hi + pad


def _mark_events(ah: Axes, av: Axes, ev: dict[str, float], named: list[str]) -> None:
    """Dotted lines at every event on both panels; the ``named`` ones named above ``ah``."""
    for t in ev.values():
        for ax in (ah, av):
            ax.axvline(t * 1e3, **EVENT_LINE)
    top = ah.secondary_xaxis("top")
    top.set_xticks([ev[k] * 1e3 for k in named], [EVENTS[k] for k in named])
    top.tick_params(axis="x", labelrotation=90, labelsize=8, length=3)


def shade_phases(
    ax: Axes,
    case: CaseData,
    scale: float = 1.0,
    names: tuple[str, ...] = ("unfolding", "rebounding"),
    top: bool = True,
) -> None:
    """Shade the phases of ``case`` on ``ax`` (time axis multiplied by ``scale``) and name
    those in ``names`` at the top of the axes (or at the foot)."""
    for name, a, b in phases(case):
        if name != "unfolding":
            ax.axvspan(a * scale, b * scale, color=style.PHASE_SHADES[name], lw=0, zorder=0)
        if name in names:
            ax.text(
                (a + b) / 2 * scale,
                0.98 if top else 0.02,
                name,
                transform=ax.get_xaxis_transform(),
                ha="center",
                va="top" if top else "bottom",
                fontsize=8,
                color="#444444",
                clip_on=True,
            )


def note(case: CaseData) -> str:
    """The text below the figure: every event's time, the whip's duration, the notes."""
    ev = events(case)
    parts = [f"{EVENTS[k]} {t * 1e3:.1f} ms" for k, t in ev.items()]
    lines = ["events: " + (", ".join(parts) if parts else "none in the record")]
    duration, height = case.metric("whip_duration"), case.metric("rebound_height")
    extra = []
    if not math.isnan(duration):
        extra.append(f"whip duration {duration * 1e3:.2f} ms")
    if not math.isnan(height):
        extra.append(f"rebound height {height:.3g} m")
    if extra:
        lines.append("; ".join(extra))
    lines += [f"note: {n}" for n in case.notes]
    return "\n".join(lines)


def figure(case: CaseData, *, zoom_ms: float = DEFAULT_ZOOM_MS, **_) -> Figure:
    """The four panels of the module docstring."""
    import matplotlib.pyplot as plt

    t = case.time
    ms = t * 1e3
    y = case["tip/position"][:, 1]
    v = case["tip/velocity"]
    speed = np.hypot(v[:, 0], v[:, 1])
    ev = events(case)
    window = zoom_window(case, zoom_ms)
    y_min, v_max = case.metric("y_tip_min"), case.metric("v_tip_max")
    apex = y_min + case.metric("rebound_height")
    points = [  # (panel row, event, value, marker) of the markers
        (0, "t_fall", y_min, "v"),
        (0, "t_rebound_apex", apex, "^"),
        (1, "t_vmax", v_max, "o"),
    ]
    with style.figure_style():
        fig, axes = plt.subplots(
            2,
            2,
            figsize=(9.0, 6.2),
            sharex="col",
            constrained_layout=True,
            gridspec_kw={"width_ratios": [1.6, 1]},
        )
        for col, zoom in ((0, False), (1, True)):
            ah, av = axes[0][col], axes[1][col]
            if zoom and window is None:
                for a in (ah, av):
                    a.text(0.5, 0.5, "no whip in the record", ha="center", transform=a.transAxes)
                continue
            dots = {"marker": ".", "markersize": 3} if zoom else {}
            ah.plot(ms, y, color="black", label="tip height $y$", **dots)
            av.plot(ms, speed, color="black", label="tip speed $|v|$", **dots)
            av.plot(
                ms,
                v[:, 1],
                color=style.COLORS[1],
                linestyle="--",
                linewidth=1.2,
                label="vertical velocity $v_y$",
                **dots,
            )
            for row, key, value, marker in points:
                if key in ev and not math.isnan(value):
                    axes[row][col].plot(ev[key] * 1e3, value, marker=marker, **MARKER, zorder=5)
            named = [k for k in ev if (k in WHIP_EVENTS) == zoom]
            _mark_events(ah, av, ev, named)
            shade_phases(ah, case, 1e3, names=())
            # the whipping is named in the zoom only: on the whole record it is a sliver
            shade_phases(
                av, case, 1e3, ("whipping",) if zoom else ("unfolding", "rebounding"), top=False
            )
            if zoom:
                assert window is not None  # a zoom without a whip was skipped above
                inside = (t >= window[0]) & (t <= window[1])
                ah.set_xlim(window[0] * 1e3, window[1] * 1e3)
                ah.set_ylim(*_limits([y], inside))
                av.set_ylim(*_limits([speed, v[:, 1]], inside))
            else:
                ah.set_xlim(ms[0], ms[-1])
                if "t_rebound_apex" in ev and not math.isnan(apex):
                    x = ev["t_rebound_apex"] * 1e3
                    ah.plot([ev.get("t_fall", t[0]) * 1e3, x], [y_min, y_min], **EVENT_LINE)
                    ah.annotate(
                        "",
                        xy=(x, apex),
                        xytext=(x, y_min),
                        arrowprops={"arrowstyle": "<->", "color": "black", "lw": 1.0},
                    )
                    ah.annotate(  # left of the arrow: the rebound's rise is to its left
                        f"rebound height\n{apex - y_min:.3g} m",
                        xy=(x, (y_min + apex) / 2),
                        xytext=(-4, 0),
                        textcoords="offset points",
                        ha="right",
                        va="center",
                        fontsize=8,
                        bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.85, "pad": 1},
                    )
        axes[0][0].set(ylabel="tip height $y$ [m]", title=f"{case.label}: phases of the fall")
        axes[0][1].set_title(f"zoom: the whip ± {zoom_ms:g} ms")
        axes[1][0].set(xlabel="time $t$ [ms]", ylabel="tip velocity [m s$^{-1}$]")
        axes[1][1].set_xlabel("time $t$ [ms]")
        axes[1][0].legend(loc="upper left")
        fig.suptitle(note(case), fontsize=8, y=-0.01, va="top")
    return fig


def plot(case: CaseData, output: str | Path, **options) -> Path:
    """Write :func:`figure` to ``output``."""
    return style.save(figure(case, **options), output)
