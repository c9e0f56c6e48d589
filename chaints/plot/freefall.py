"""Fall against free fall for several cases, paper Fig. 16.

Tip height y/L against t / t_ff (t_ff = sqrt(2 L / g)) for each case, with
free fall y_ff/L = -(t/t_ff)^2 (eq. 23) and the energy-conserving continuum
chain of Calkin & March (docs/model.md, 'Physics checks'), whose tip reaches
y = -L at t/t_ff = 0.84721. Each case's fall time t_fall (the tip's lowest
point) is marked. Inputs: case files, or a sweep dataset (its ``tip_y``
variable).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.integrate import cumulative_trapezoid

from ..errors import InputError
from . import io, style
from .io import CaseData

if TYPE_CHECKING:
    from matplotlib.figure import Figure

CONTINUUM_FALL_RATIO = 0.84721


def calkin_march(n: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """(t/t_ff, y/L) of the ideal folded chain, v^2 = g x (2L - x)/(L - x), up to x = L.

    With x = L w^2 the fall time is t/t_ff = sqrt(2) * int_0^sqrt(x/L)
    sqrt((1 - w^2)/(2 - w^2)) dw, a smooth integrand (no singularity).
    """
    w = np.linspace(0.0, 1.0, n)
    f = np.sqrt((1 - w**2) / (2 - w**2))
    tau = math.sqrt(2.0) * cumulative_trapezoid(f, w, initial=0.0)
    return tau, -(w**2)


def _finish(fig, ax, tau_max: float, n_series: int = 1) -> None:
    tau = np.linspace(0, tau_max, 200)
    ax.plot(
        tau, -(tau**2), color="#777777", linestyle=(0, (2, 2)), linewidth=1.2, label="free fall"
    )
    tc, yc = calkin_march()
    ax.plot(
        tc,
        yc,
        color="#777777",
        linestyle="-",
        linewidth=0.9,
        label=f"ideal chain (Calkin & March), $t_{{fall}}/t_{{ff}}$ = {CONTINUUM_FALL_RATIO:.4f}",
    )
    ax.set(
        xlabel="normalised time $t/\\sqrt{2L/g}$ [–]",
        ylabel="tip height $y/L$ [–]",
        xlim=(0, tau_max),
        ylim=(-1.15, 0.05),
    )
    ax.axhline(-1.0, color="#999999", linewidth=0.6)
    if n_series > 3:  # keep the curves clear: legend outside, on the right
        fig.set_size_inches(9.0, 4.2)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    else:
        ax.legend(loc="upper right")


def figure(cases: Sequence[CaseData], **_) -> Figure:
    """Fig. 16 from case files: one line per case of its ``/tip/position``."""
    import matplotlib.pyplot as plt

    with style.figure_style():
        fig, ax = plt.subplots(figsize=(6.0, 4.2), constrained_layout=True)
        tau_max = 0.0
        for k, c in enumerate(cases):
            s = style.series(k)
            tau = c.time / c.t_ff
            ax.plot(tau, c["tip/position"][:, 1] / c.length, label=c.label, **s)
            tf = c.metric("t_fall")
            if not math.isnan(tf):
                ax.plot(
                    tf / c.t_ff,
                    c.metric("y_tip_min") / c.length,
                    marker=style.MARKERS[k % 7],
                    color=s["color"],
                    markerfacecolor="white",
                    linestyle="none",
                )
            tau_max = max(tau_max, float(tau[-1]))
        _finish(fig, ax, min(tau_max, 1.3), len(cases))
        ax.set_title("tip fall against free fall (markers: $t_{fall}$)")
    return fig


def plot(cases: Sequence[CaseData], output: str | Path, **options) -> Path:
    """Write :func:`figure` to ``output``."""
    return style.save(figure(cases, **options), output)


def dataset_figure(ds, *, source="dataset", select=None, **_) -> Figure:
    """Fig. 16 from a sweep dataset: one line per case of ``tip_y`` (all swept values)."""
    import matplotlib.pyplot as plt

    ds = io.select(ds, select, source)
    tip = io.require_var(ds, "tip_y", source)
    if "t" not in tip.dims:
        raise InputError(f"{source}: variable 'tip_y' has no 't' dimension")
    L = io.param_float(ds, "length")
    g = io.param_float(ds, "g")
    if L is None or g is None:
        raise InputError(
            f"{source}: dataset has no scalar parameters 'length' and 'g' "
            f"(needed to normalise; sweeps over length or g are not supported here)"
        )
    t_ff = math.sqrt(2 * L / g)
    dims = io.swept_dims(tip)
    stacked = tip.stack(_case=dims) if dims else tip.expand_dims(_case=[0])
    t = np.asarray(ds["t"].values, dtype=float)
    with style.figure_style():
        fig, ax = plt.subplots(figsize=(6.0, 4.2), constrained_layout=True)
        n = stacked.sizes["_case"]
        for k in range(n):
            line = stacked.isel(_case=k)
            label = (
                ", ".join(
                    io.format_value(d, _scalar(line[d].values)) for d in dims if d in line.coords
                )
                or "case"
            )
            s = style.series(k)
            ax.plot(t / t_ff, np.asarray(line.values, dtype=float) / L, label=label, **s)
            if "t_fall" in ds.data_vars and "y_tip_min" in ds.data_vars:
                tf, ym = (
                    float(ds[v].stack(_case=dims).isel(_case=k)) if dims else float(ds[v])
                    for v in ("t_fall", "y_tip_min")
                )
                if math.isfinite(tf):
                    ax.plot(
                        tf / t_ff,
                        ym / L,
                        marker=style.MARKERS[k % 7],
                        color=s["color"],
                        markerfacecolor="white",
                        linestyle="none",
                    )
        _finish(fig, ax, min(float(t[-1]) / t_ff, 1.3), n)
        ax.set_title(
            f"tip fall against free fall, markers: $t_{{fall}}$ ({Path(str(source)).name})"
        )
    return fig


def plot_dataset(ds, output: str | Path, **options) -> Path:
    """Write :func:`dataset_figure` to ``output``."""
    return style.save(dataset_figure(ds, **options), output)


def _scalar(v):
    v = np.asarray(v).item()
    return float(v) if isinstance(v, (int, float, np.floating)) else v
