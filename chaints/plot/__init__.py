"""Figures from chaints outputs (case files, sweep datasets): the paper's plots.

``chaints plot KIND INPUT... [-o OUT]`` calls :func:`chaints.plot.dispatch.make`;
one module per figure kind (see :data:`chaints.plot.dispatch.KINDS`). In each, a
function builds the :class:`matplotlib.figure.Figure` (``figure``; for datasets
``dataset_figure``, ``map_figure``, ``convergence_figure``) and ``plot`` saves it.
"""

from .dispatch import KINDS, make

__all__ = ["KINDS", "make"]
