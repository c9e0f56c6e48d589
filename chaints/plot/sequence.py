"""Unfolding sequence, paper Figs. 8, 9 and 15: chain shapes at chosen times, side by side.

One panel per time, equal axes shared by all panels, the chain drawn
through its nodes with the tip P marked. Dotted verticals at x = 0 (the
support O) and x = d_o (where P was released), a dash-dotted one at d_o/2
(the paper's Figs. 8, 9); the time in ms above each panel. Times are the
nearest output frames to those asked for (``--times-ms``), or ``panels``
frames evenly spaced over the whole record.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from . import style
from .io import CaseData

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DEFAULT_PANELS = 8


def frame_indices(t: np.ndarray, times_ms: Sequence[float] | None, panels: int) -> list[int]:
    """Indices of the frames nearest ``times_ms`` (or ``panels`` evenly spaced frames)."""
    if times_ms:
        lo, hi = t[0] * 1e3, t[-1] * 1e3
        bad = [x for x in times_ms if not lo - 1e-9 <= x <= hi + 1e-9]
        if bad:
            raise InputError(f"--times-ms {bad[0]:g}: outside the record [{lo:g}, {hi:g}] ms")
        return [int(np.argmin(np.abs(t * 1e3 - x))) for x in times_ms]
    if panels < 1:
        raise InputError(f"--panels {panels}: must be >= 1")
    return [int(round(x)) for x in np.linspace(0, len(t) - 1, panels)]


def figure(
    case: CaseData, *, times_ms: Sequence[float] | None = None, panels: int = DEFAULT_PANELS, **_
) -> Figure:
    """Figs. 8, 9, 15: one panel per frame of :func:`frame_indices`."""
    import matplotlib.pyplot as plt

    t = case.time
    pos = case["nodes/position"]
    idx = frame_indices(t, times_ms, panels)
    d_o, L = case.opening, case.length
    xs = pos[idx, :, 0]
    ys = pos[idx, :, 1]
    pad = 0.04 * L
    xlim = (min(xs.min(), 0.0) - pad, max(xs.max(), d_o) + pad)
    ylim = (min(ys.min(), -L) - pad, max(ys.max(), 0.0) + pad)
    width = xlim[1] - xlim[0]
    height = ylim[1] - ylim[0]
    n = len(idx)
    panel_w = max(0.55, 5.2 * width / height)  # inches per panel at 5.2 in of height
    with style.figure_style():
        fig, axes = plt.subplots(
            1,
            n,
            figsize=(min(panel_w * n + 1.0, 16), 6.0),
            sharey=True,
            squeeze=False,
            constrained_layout=True,
        )
        for ax, i in zip(axes[0], idx, strict=True):
            ax.axvline(0.0, color="#555555", linestyle=":", linewidth=1.0)
            ax.axvline(d_o, color="#555555", linestyle=":", linewidth=1.0)
            ax.axvline(d_o / 2, color="#555555", linestyle="-.", linewidth=0.8)
            ax.plot(
                pos[i, :, 0],
                pos[i, :, 1],
                color="black",
                linestyle="-",
                linewidth=1.4,
                solid_capstyle="round",
            )
            ax.plot(
                pos[i, -1, 0],
                pos[i, -1, 1],
                "o",
                color="black",
                markersize=4,
                markerfacecolor="white",
                markeredgewidth=1.2,
            )
            ax.plot(0, 0, marker=(3, 0, 180), color="black", markersize=6)
            ax.set_title(f"{t[i] * 1e3:.0f} ms")
            ax.set_xlim(*xlim)
            ax.set_ylim(*ylim)
            ax.set_aspect("equal", adjustable="box")
            ax.grid(False)
            ax.tick_params(axis="x", labelrotation=90, labelsize=7.5)
            ax.set_xlabel("x [m]", fontsize=8.5)
        axes[0][0].set_ylabel("y [m]")
        fig.suptitle(
            f"{case.label}: unfolding sequence\n"
            f"dotted: x = 0 and x = $d_o$ = {d_o * 1e3:.0f} mm; dash-dotted: $d_o/2$; "
            f"open circle: tip P",
            fontsize=10,
        )
    return fig


def plot(case: CaseData, output: str | Path, **options) -> Path:
    """Write :func:`figure` to ``output``."""
    return style.save(figure(case, **options), output)
