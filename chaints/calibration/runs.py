"""What a fit computed, as data: each model run, and the solution with its uncertainty.

:class:`Evaluation` is one model run (:func:`chaints.calibration.fit.evaluate`),
:class:`Solution` the fit's end: the run at TAO's solution, the residuals' Jacobian
there and the covariance from it (:mod:`chaints.calibration.uncertainty`). The fit
(:mod:`chaints.calibration.fit`, PETSc TAO) makes them; the report
(:mod:`chaints.calibration.report`) and the figures read them without PETSc.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Evaluation:
    """One model run of the fit: where (``u``: unit coordinates), its residuals and cost.

    Attributes
    ----------
    index
        The run's place among all the fit's runs.
    stage
        What asked for it: ``design``, ``tao``, ``derivative`` or ``jacobian``.
    u
        The point in TAO's unit coordinates (the bounds mapped onto [0, 1]).
    values
        Each fitted name -> its value at ``u``.
    status, reason
        ``ok``, or ``failed`` and why.
    cost
        1/2 ``|r|^2``, the residuals ``r`` in units of the position noise.
    residual
        (model - film) / sigma at every frame of the window (y, then x).
    wall
        Seconds the run took.
    """

    index: int
    stage: str
    u: np.ndarray
    values: dict[str, float]
    status: str
    reason: str
    cost: float
    residual: np.ndarray
    wall: float


@dataclass
class Solution:
    """Where a fit ended: the best run, the Jacobian there, the parameters' uncertainty.

    Attributes
    ----------
    best
        The run at TAO's solution.
    jacobian
        d residual / d parameter at the solution, (residuals, parameters).
    covariance, correlation
        Of the fitted parameters, linearised from the Jacobian, (parameters, parameters).
    status
        TAO's converged reason by name (``CONVERGED_*`` or ``DIVERGED_*``).
    converged
        TAO converged and the run at the solution is ok.
    tao_type
        The TAO type that ran.
    iterations
        TAO's iterations.
    wall
        Seconds the fit took on rank 0.
    notes
        What to know before trusting the numbers (a bound reached, a poor fit...).
    """

    best: Evaluation
    jacobian: np.ndarray
    covariance: np.ndarray
    correlation: np.ndarray
    status: str
    converged: bool
    tao_type: str
    iterations: int
    wall: float
    notes: list[str] = field(default_factory=list)

    @property
    def sigma(self) -> np.ndarray:
        """The parameters' 1-sigma uncertainties, the covariance's diagonal's roots."""
        return np.sqrt(np.diag(self.covariance))
