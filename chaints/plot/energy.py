"""Energy ledger of one case over time, stacked, with the dissipated work.

Upper panel: where the released gravitational energy went. Stacked (from
the bottom): kinetic energy E_k, elastic energy stored since release
Delta(U_axial + U_bending) (negative when the chain's initial elastic energy
is given back), and the work dissipated by the dashpots (and air drag) W_d.
The black line is the gravitational energy released, -(U_g(t) - U_g(0));
without integration error the stack meets it exactly:
E_k + Delta U_el + W_d = -Delta U_g.
Lower panel: the closure error E(t) + W_d(t) - E(0), E = E_k + U_g + U_a + U_b,
in mJ (the ``energy_error`` metric is its maximum over the released energy).
Phases shaded as in :mod:`chaints.plot.kinematics`.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import style
from .io import CaseData
from .phases import shade_phases

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def figure(case: CaseData, **_) -> Figure:
    """The two panels of the module docstring, as a :class:`matplotlib.figure.Figure`."""
    import matplotlib.pyplot as plt

    t = case.time * 1e3
    ek = case["energy/kinetic"]
    ug = case["energy/gravity"]
    ua = case["energy/axial"]
    ub = case["energy/bending"]
    wd = case["energy/dissipated"]
    released = -(ug - ug[0])
    elastic = (ua - ua[0]) + (ub - ub[0])
    closure = (ek + ug + ua + ub + wd) - (ek[0] + ug[0] + ua[0] + ub[0])
    mJ = 1e3
    with style.figure_style():
        fig, (ax, ar) = plt.subplots(
            2,
            1,
            figsize=(6.5, 5.2),
            sharex=True,
            constrained_layout=True,
            gridspec_kw={"height_ratios": [3, 1]},
        )
        layers = [
            ("kinetic $E_k$", ek, "#FFFFFF", "////"),
            ("elastic stored $\\Delta(U_a+U_b)$", elastic, "#888888", None),
            ("dissipated work $W_d$", wd, "#CCCCCC", "..."),
        ]
        base = np.zeros_like(t)
        for name, e, color, hatch in layers:
            top = base + e * mJ
            ax.fill_between(
                t,
                base,
                top,
                facecolor=color,
                edgecolor="#333333",
                hatch=hatch,
                linewidth=0.4,
                label=name,
            )
            base = top
        ax.plot(
            t,
            released * mJ,
            color="black",
            linewidth=1.6,
            label="gravitational energy released $-\\Delta U_g$",
        )
        shade_phases(ax, case, scale=1e3)
        ax.set(ylabel="energy [mJ]", title=f"{case.label}: energy ledger")
        ax.legend(loc="upper left", bbox_to_anchor=(0.0, 0.9))
        ax.set_ylim(bottom=min(0.0, float(np.min(elastic)) * mJ * 1.2))
        ar.plot(t, closure * mJ, color="black", linewidth=1.2)
        ar.axhline(0.0, color="#777777", linewidth=0.6)
        ar.set(xlabel="time $t$ [ms]", ylabel="closure [mJ]", xlim=(t[0], t[-1]))
        ar.set_title("$E(t) + W_d(t) - E(0)$  (energy closure, integration error)", fontsize=9)
        shade_phases(ar, case, scale=1e3, names=())
    return fig


def plot(case: CaseData, output: str | Path, **options) -> Path:
    """Write :func:`figure` to ``output``."""
    return style.save(figure(case, **options), output)
