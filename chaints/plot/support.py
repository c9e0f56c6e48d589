"""Force on the support O over time: ``|F_O| / (M g)`` and its components.

``/support/force`` is the force of the chain on O (docs/model.md, 'Force
on the support'); its vertical part is negative (the chain pulls O down).
Left: the whole record; right: a zoom of ``zoom_ms`` either side of the peak of
``|F_O|``, which is marked (value and time) with the metrics ``tension_max`` and
``t_tension_max`` (the solver's value, located between frames) unless
the frames disagree with it by more than 25 %, in which case the frames'
peak is marked and the metric quoted beside it. For one case the components F_Ox/(Mg), F_Oy/(Mg) are
drawn as well and the phases are shaded (see :mod:`chaints.plot.kinematics`);
for several cases only ``|F_O|/(Mg)`` is overlaid. At rest ``|F_O|`` is about half
the weight (O carries one strand of the U).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import style
from .io import CaseData
from .phases import shade_phases

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DEFAULT_ZOOM_MS = 10.0


def figure(cases: Sequence[CaseData], *, zoom_ms: float = DEFAULT_ZOOM_MS, **_) -> Figure:
    """The whole record and the zoom on the peak (module docstring)."""
    import matplotlib.pyplot as plt

    single = len(cases) == 1
    with style.figure_style():
        fig, (ax, az) = plt.subplots(
            1,
            2,
            figsize=(8.0, 3.8),
            constrained_layout=True,
            gridspec_kw={"width_ratios": [1.6, 1]},
        )
        peaks = []
        for k, c in enumerate(cases):
            s = style.series(k)
            t = c.time
            F = c["support/force"] / (c.mass * c.g)
            mag = np.hypot(F[:, 0], F[:, 1])
            lab = "$|F_O|/(Mg)$" if single else c.label
            for a in (ax, az):
                a.plot(t * 1e3, mag, label=lab, **s)
                if single:
                    a.plot(
                        t * 1e3,
                        F[:, 0],
                        color=style.COLORS[1],
                        linestyle="--",
                        linewidth=1.2,
                        label="$F_{Ox}/(Mg)$",
                    )
                    a.plot(
                        t * 1e3,
                        F[:, 1],
                        color=style.COLORS[2],
                        linestyle="-.",
                        linewidth=1.2,
                        label="$F_{Oy}/(Mg)$",
                    )
            # the peak: the metric (located by the solver between frames) when the frames
            # agree with it; otherwise the frames' own peak, and the metric is only quoted
            i = int(np.argmax(mag))
            t_fr, pk_fr = float(t[i]), float(mag[i])
            t_pk = c.metric("t_tension_max")
            pk = c.metric("tension_max") / (c.mass * c.g)
            text = f"peak {pk:.1f} Mg\nat {t_pk * 1e3:.1f} ms"
            if math.isnan(t_pk) or not pk <= 1.25 * pk_fr:
                if not math.isnan(t_pk):
                    text = (
                        f"frames: peak {pk_fr:.1f} Mg at {t_fr * 1e3:.1f} ms\n"
                        f"(solver between frames: {pk:.4g} Mg at {t_pk * 1e3:.1f} ms)"
                    )
                else:
                    text = f"peak {pk_fr:.1f} Mg\nat {t_fr * 1e3:.1f} ms"
                t_pk, pk = t_fr, pk_fr
            peaks.append(t_pk)
            for a in (ax, az):
                a.plot(
                    t_pk * 1e3,
                    pk,
                    marker=style.MARKERS[k % 7],
                    color=s["color"],
                    markerfacecolor="white",
                    markersize=6,
                    linestyle="none",
                    zorder=5,
                )
            az.text(
                0.97,
                0.62 - 0.16 * k,
                text,
                transform=az.transAxes,
                fontsize=7.5,
                ha="right",
                va="top",
                color=s["color"],
                bbox=dict(facecolor="white", edgecolor="none", alpha=0.85, pad=1),
            )
        if single:
            shade_phases(ax, cases[0], scale=1e3)
            shade_phases(az, cases[0], scale=1e3, names=())
        t0 = min(peaks)
        t1 = max(peaks)
        az.set_xlim((t0 * 1e3 - zoom_ms), (t1 * 1e3 + zoom_ms))
        ax.set_xlim(0, max(float(c.time[-1]) for c in cases) * 1e3)
        ax.set(
            xlabel="time $t$ [ms]",
            ylabel="support force / $Mg$ [–]",
            title="force of the chain on the support O",
        )
        az.set(xlabel="time $t$ [ms]", title=f"zoom: ±{zoom_ms:g} ms around the peak")
        ax.legend(loc="upper left")
    return fig


def plot(cases: Sequence[CaseData], output: str | Path, **options) -> Path:
    """Write :func:`figure` to ``output``."""
    return style.save(figure(cases, **options), output)
