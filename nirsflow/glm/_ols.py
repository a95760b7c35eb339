"""Ordinary least squares over many channels that share one design.

β̂ = argmin ‖y − Xβ‖² for every column y of Y at once, through one thin QR
of X (X = QR, β̂ = R⁻¹QᵀY; ~20x faster than ``lstsq``'s SVD for many
channels, as stable for a full-rank design), σ̂² = ‖y − Xβ̂‖² / (n − k),
cov(β̂) = σ̂² (XᵀX)⁻¹ = σ̂² R⁻¹R⁻ᵀ, dof = n − k.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_triangular

from ..errors import UserError


@dataclass(frozen=True)
class SolverResult:
    """What every solver returns for m channels and k regressors.

    Attributes
    ----------
    beta : ndarray of shape (m, k)
        Estimates, in the data's unit per unit regressor.
    cov : ndarray of shape (m, k, k)
        Covariance of the estimates.
    dof : ndarray of shape (m,)
        Degrees of freedom of the t statistics.
    ar_order : ndarray of int, shape (m,)
        Order of the AR noise model (0 for OLS).
    n_iter : ndarray of int, shape (m,)
        Outer iterations (1 for OLS and AR).
    """

    beta: np.ndarray
    cov: np.ndarray
    dof: np.ndarray
    ar_order: np.ndarray
    n_iter: np.ndarray


def check_design(X: np.ndarray, names: list[str] | None = None) -> None:
    """Raise :class:`UserError` unless X has full column rank."""
    n, k = X.shape
    if n <= k:
        raise UserError(f"design has {k} regressors for {n} samples")
    s = np.linalg.svd(X, compute_uv=False)
    tol = s[0] * max(n, k) * np.finfo(float).eps
    if np.sum(s > tol) < k:
        which = f" ({', '.join(names)})" if names else ""
        raise UserError(
            f"design matrix is rank deficient{which}",
            hint="remove collinear regressors (e.g. a condition that never occurs, or fewer drift terms)",
        )


def fit_ols(
    X: np.ndarray,
    Y: np.ndarray,
    *,
    hac_lags: int | None = None,
) -> SolverResult:
    """OLS of every channel on the shared design X.

    Parameters
    ----------
    X : ndarray of shape (n_times, k)
        Design (full column rank).
    Y : ndarray of shape (n_times, m)
        Data, one column per channel.
    hac_lags : int, optional
        Pooled-correlation sandwich covariance and effective dof instead of
        σ̂²(XᵀX)⁻¹ and n − k (:func:`._hac.hac_covariance`; largest lag, samples).

    Returns
    -------
    SolverResult
    """
    n, k = X.shape
    q, r = np.linalg.qr(X)
    beta = solve_triangular(r, q.T @ Y)  # (k, m)
    resid = Y - X @ beta
    sigma2 = np.einsum("nm,nm->m", resid, resid) / (n - k)
    r_inv = solve_triangular(r, np.eye(k))
    xtx_inv = r_inv @ r_inv.T
    m = Y.shape[1]
    cov = sigma2[:, None, None] * xtx_inv[None]
    dof = np.full(m, float(n - k))
    if hac_lags is not None:
        from ._hac import hac_covariance

        XT = np.broadcast_to(X.T, (m, k, n))
        cov, dof = hac_covariance(XT, resid.T, lags=hac_lags)
    return SolverResult(
        beta=beta.T,
        cov=cov,
        dof=dof,
        ar_order=np.zeros(m, int),
        n_iter=np.ones(m, int),
    )
