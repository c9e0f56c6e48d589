"""Print-readable figure style shared by every plot kind.

Sizes are chosen for a figure printed at its natural size (about 17 cm wide
for a full-width figure): 10 pt text, 1.5 pt lines. Every series differs by
line style (and marker) as well as by colour, so figures survive greyscale
printing; colours come from a colour-blind-safe palette whose lightness also
differs. Heat maps use ``cividis``, which is monotonic in lightness.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")  # non-interactive: figures go to files only

import matplotlib.pyplot as plt  # noqa: E402
from cycler import cycler  # noqa: E402

if TYPE_CHECKING:
    from matplotlib.typing import RcKeyType

#: colour, line style and marker for the k-th overlaid series (greyscale-safe)
COLORS = ["#000000", "#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9"]
LINESTYLES = ["-", "--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)), (0, (8, 2)), (0, (1, 1))]
MARKERS = ["o", "s", "^", "D", "v", "P", "X"]

#: phase shading (paper section 4): grey levels distinct in greyscale, labelled in text
PHASE_SHADES = {"unfolding": "#FFFFFF", "whipping": "#BBBBBB", "rebounding": "#E6E6E6"}

CMAP = "cividis"
DPI = 150

RC: dict[RcKeyType, Any] = {
    "font.size": 10,
    "axes.titlesize": 10,
    "axes.labelsize": 10,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "legend.fontsize": 8.5,
    "legend.framealpha": 0.9,
    "figure.titlesize": 11,
    "lines.linewidth": 1.5,
    "lines.markersize": 4,
    "axes.linewidth": 0.8,
    "axes.grid": True,
    "grid.color": "#CCCCCC",
    "grid.linewidth": 0.5,
    "grid.linestyle": "-",
    "axes.prop_cycle": cycler(color=COLORS) + cycler(linestyle=LINESTYLES),
    "savefig.dpi": DPI,
    "savefig.bbox": "tight",
    "savefig.pad_inches": 0.05,
    "figure.dpi": 100,
    "mathtext.default": "regular",
}


def series(k: int) -> dict:
    """Keyword arguments for ``plot`` giving the k-th overlaid series its own look."""
    return {"color": COLORS[k % len(COLORS)], "linestyle": LINESTYLES[k % len(LINESTYLES)]}


@contextmanager
def figure_style() -> Iterator[None]:
    """Apply :data:`RC` for the figures made inside the block."""
    with plt.rc_context(RC):
        yield


def save(fig, output: str | Path) -> Path:
    """Write ``fig`` (PNG unless the suffix says otherwise), close it and return the path.

    Saved in :func:`figure_style`: the ``savefig.*`` settings and the ticks made when
    drawing take it from there.
    """
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    with figure_style():
        fig.savefig(output)
    plt.close(fig)
    return output
