"""Parameter uncertainty of a least-squares fit from the Jacobian of its residuals.

For residuals r(p) with Jacobian J at the optimum, the linearised covariance
is s^2 (J^T J)^-1. With residuals already divided by the known position
noise (``absolute``), s^2 = 1; otherwise the noise is estimated from the fit
itself, ``s^2 = |r|^2 / (m - k)`` for m residuals and k parameters (as
``scipy.optimize.curve_fit`` does with ``absolute_sigma=False``).
"""

from __future__ import annotations

import numpy as np


def covariance(jacobian: np.ndarray, residual: np.ndarray, absolute: bool) -> np.ndarray:
    """The parameters' covariance, shape (k, k); inf on a direction the data does not fix."""
    m, k = jacobian.shape
    s2 = 1.0 if absolute else float(residual @ residual) / max(m - k, 1)
    # pinv, not inv: a parameter the residuals do not depend on gives a zero singular
    # value; its variance is infinite, and the others stay finite
    _, sv, vt = np.linalg.svd(jacobian, full_matrices=False)
    tiny = sv <= sv.max(initial=0.0) * max(m, k) * np.finfo(float).eps
    inv = np.where(tiny, 0.0, 1.0 / np.where(tiny, 1.0, sv) ** 2)
    cov = (vt.T * inv) @ vt * s2
    free = np.abs(vt[tiny]).max(axis=0) > 1e-8 if tiny.any() else np.zeros(k, dtype=bool)
    cov[free, :] = np.inf
    cov[:, free] = np.inf
    return cov


def correlation(cov: np.ndarray) -> np.ndarray:
    """The correlation matrix of ``cov`` (NaN for parameters of infinite variance)."""
    sd = np.sqrt(np.diag(cov))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    corr[~np.isfinite(corr)] = np.nan
    np.fill_diagonal(corr, np.where(np.isfinite(sd), 1.0, np.nan))
    return corr


def reduced_chi2(residual: np.ndarray, k: int) -> float:
    """``|r|^2 / (m - k)``: about 1 when the residuals are in units of the true noise."""
    return float(residual @ residual) / max(len(residual) - k, 1)
