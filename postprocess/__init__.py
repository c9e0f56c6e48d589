"""Figures from chaints outputs (case files, sweep datasets): the paper's plots.

``chaints plot KIND INPUT... [-o OUT]`` calls :func:`postprocess.dispatch.make`;
one module per figure kind (see :data:`postprocess.dispatch.KINDS`).
"""

from .dispatch import KINDS, make

__all__ = ["KINDS", "make"]
