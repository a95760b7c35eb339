"""AR(p) noise models: fitting with BIC order selection, causal whitening, and
the AR(p) pre-whitened least-squares solver.

AR fit (as the NIRS toolbox's ``nirs.math.ar_fit``, Barker et al. 2013):
e(t) = a₀ + Σ_{l=1..p} a_l e(t − l) + u(t), fitted by least squares on the
forward and the time-reversed series stacked (rows t = P..n−1 of both, so
every order is fitted on the same 2(n − P) rows), order p = 0..P chosen by the
global BIC minimum, BIC(p) = N log(RSS_p / N) + (p + 1) log N, N = 2(n − P).

All orders come from one Cholesky factor per channel: with A = [1, e(t−1) ..
e(t−P), e(t)] and AᵀA = LLᵀ, RSS_p = Σ_{i ≥ p+1} L[P+1, i]². The Gram AᵀA
itself is built from windowed sums of the lag products e(s)·e(s+d) (a full
dot product minus at most P head and P tail terms), in O(n·P) per channel,
never forming the 2(n − P) × (P + 2) lag matrix.

Whitening: f = [1, −a₁ … −a_p] applied causally to y and to every column of
X, with the samples before the first taken equal to the first (the toolbox's
``myFilter``, which avoids a start-up transient).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_triangular

from ._hac import hac_covariance
from ._ols import SolverResult, fit_ols

_BLOCK = 2048  # time samples per block when whitening a shared design
CHUNK_BYTES = 32e6  # channels are whitened and solved in chunks of about this size


def _lag_gram(e: np.ndarray, pmax: int) -> np.ndarray:
    """AᵀA of the stacked forward/backward lag matrix, shape (m, P+2, P+2).

    Column order: constant, lags 1..P, lag 0 (the target).
    """
    m, n = e.shape
    P = pmax
    rows = n - P
    glag = np.empty((m, P + 1, P + 1))  # lag i x lag j sums, forward + backward
    for d in range(P + 1):
        # window sums of prod_d[s] = e[s]·e[s+d], s = 0..L-1: the total minus a head
        # and a tail of at most P terms each (no length-n cumulative sum per lag)
        L = n - d
        total = np.einsum("mn,mn->m", e[:, :L], e[:, d:])
        head = np.zeros((m, P + 1))  # head[:, q] = sum_{s<q}
        np.cumsum(e[:, :P] * e[:, d : d + P], axis=1, out=head[:, 1:])
        tail = np.zeros((m, P + 1))  # tail[:, q] = sum of the last q terms
        np.cumsum((e[:, L - P : L] * e[:, n - P :])[:, ::-1], axis=1, out=tail[:, 1:])
        i = np.arange(P + 1 - d)
        j = i + d
        fwd = total[:, None] - head[:, P - j] - tail[:, i]  # rows t = P..n-1: s = t - j
        bwd = total[:, None] - head[:, i] - tail[:, P - j]  # rows u = 0..n-1-P: s = u + i
        glag[:, i, j] = fwd + bwd
        glag[:, j, i] = fwd + bwd
    c1 = np.zeros((m, n + 1))
    np.cumsum(e, axis=1, out=c1[:, 1:])
    lags = np.arange(P + 1)
    lin = (c1[:, n - lags] - c1[:, P - lags]) + (c1[:, rows + lags] - c1[:, lags])  # (m, P+1)
    order = np.r_[np.arange(1, P + 1), 0]  # augmented column -> lag
    g = np.empty((m, P + 2, P + 2))
    g[:, 0, 0] = 2.0 * rows
    g[:, 0, 1:] = lin[:, order]
    g[:, 1:, 0] = lin[:, order]
    g[:, 1:, 1:] = glag[:, order][:, :, order]
    return g


_RIDGES = (1e-12, 1e-10, 1e-8, 1e-6)


def _cholesky(g: np.ndarray) -> np.ndarray:
    """Batched Cholesky with a ridge relative to each diagonal entry, grown until it succeeds.

    All channels at once with the smallest ridge; if one fails, each channel grows its
    own ridge, so that a channel's factor never depends on the other channels of the
    batch (the AR step may run on chunks of channels, :func:`._arirls.fit_ar_irls`).
    """
    eye = np.eye(g.shape[-1])
    diag = np.einsum("mii->mi", g)
    try:
        return np.linalg.cholesky(g + _RIDGES[0] * diag[:, :, None] * eye)
    except np.linalg.LinAlgError:
        pass
    out = np.empty_like(g)
    for c in range(g.shape[0]):
        for ridge in _RIDGES:
            try:
                out[c] = np.linalg.cholesky(g[c] + ridge * diag[c][:, None] * eye)
                break
            except np.linalg.LinAlgError:
                continue
        else:
            raise np.linalg.LinAlgError("AR fit: lag Gram matrix is not positive definite")
    return out


def fit_ar_coefficients(
    resid: np.ndarray, *, pmax: int, order: int | None = None, loading: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """AR coefficients of each channel's residual, order by BIC (or fixed).

    Parameters
    ----------
    resid : ndarray of shape (n_times, m)
        Residuals, one column per channel.
    pmax : int
        Largest order considered (P).
    order : int, optional
        Fixed order instead of the BIC choice (then P = order).
    loading : float, default=0
        White-noise loading δ: the AR model is fitted to the residual (scaled to
        unit variance) plus white noise of variance δ, by adding δ·N to the
        diagonal of the lag Gram matrix (deterministic). For a band-passed
        residual it keeps the whitening filter from inverting the stop bands.

    Returns
    -------
    coefs : ndarray of shape (m, p_used)
        a₁ … a_p per channel, zero-padded to the largest chosen order.
    orders : ndarray of int, shape (m,)
        Chosen order p per channel.
    """
    e = np.ascontiguousarray(resid.T, dtype=float)
    sd = e.std(axis=1, keepdims=True)
    e = e / np.where(sd > 0, sd, 1.0)  # AR coefficients are scale-free; the Gram is not
    m, n = e.shape
    P = int(order) if order is not None else int(pmax)
    P = max(1, min(P, n // 4))
    gram = _lag_gram(e, P)
    if loading > 0:
        gram[:, 1:, 1:] += loading * 2.0 * (n - P) * np.eye(P + 1)
    L = _cholesky(gram)
    last = L[:, -1, :]  # (m, P+2)
    tail = np.cumsum((last**2)[:, ::-1], axis=1)[:, ::-1]  # tail[:, q] = sum_{i>=q}
    N = 2.0 * (n - P)
    if order is not None:
        orders = np.full(m, P, int)
    else:
        p = np.arange(P + 1)
        rss = np.maximum(tail[:, 1 : P + 2], np.finfo(float).tiny)  # RSS_p uses q = p + 1 columns
        bic = N * np.log(rss / N) + (p + 1) * np.log(N)
        orders = np.argmin(bic, axis=1)
    width = int(orders.max()) if m else 0
    coefs = np.zeros((m, width))
    for c in range(m):
        q = orders[c] + 1
        if q > 1:
            b = solve_triangular(L[c, :q, :q], last[c, :q], trans="T", lower=True)
            coefs[c, : q - 1] = b[1:]
    return coefs, orders


def whitening_filters(coefs: np.ndarray) -> np.ndarray:
    """f = [1, −a₁ … −a_p] per channel, shape (m, p + 1)."""
    return np.hstack([np.ones((coefs.shape[0], 1)), -coefs])


def whiten_data(Y: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Filter column c of Y (n_times, m) with f[c]; samples before 0 equal sample 0."""
    n = Y.shape[0]
    p = f.shape[1] - 1
    ypad = np.vstack([np.repeat(Y[:1], p, axis=0), Y])
    out = np.zeros_like(Y, dtype=float)
    for lag in range(p + 1):
        out += f[:, lag] * ypad[p - lag : p - lag + n]
    return out


def whiten_design(X: np.ndarray, f: np.ndarray) -> np.ndarray:
    """The shared design X (n_times, k) filtered with each channel's f.

    Returns
    -------
    ndarray of shape (m, k, n_times)
        Channel-major and time-last, so that each channel's regressors are
        contiguous rows (the weighted Gram products below run on them).
    """
    n, k = X.shape
    m, p1 = f.shape
    p = p1 - 1
    xpad = np.hstack([np.repeat(X.T[:, :1], p, axis=1), X.T])  # (k, n + p)
    out = np.empty((m, k, n))
    for t0 in range(0, n, _BLOCK):
        t1 = min(n, t0 + _BLOCK)
        lagged = np.stack([xpad[:, p - lag + t0 : p - lag + t1] for lag in range(p1)])
        out[:, :, t0:t1] = (f @ lagged.reshape(p1, -1)).reshape(m, k, t1 - t0)
    return out


def weighted_gram(XT: np.ndarray, w: np.ndarray | None, work: np.ndarray) -> np.ndarray:
    """XᵀWX per channel: XT (m, k, n), w (m, n) or None, ``work`` a scratch of XT's shape.

    The weighted rows go to ``work`` (left there for the caller's XᵀWy);
    one channel at a time keeps each product in cache.
    """
    m, k, _ = XT.shape
    gram = np.empty((m, k, k))
    for c in range(m):
        if w is None:
            work[c] = XT[c]
        else:
            np.multiply(XT[c], w[c], out=work[c])
        np.matmul(work[c], XT[c].T, out=gram[c])
    return gram


def batched_wls(
    XT: np.ndarray, yw: np.ndarray, w: np.ndarray | None = None, work: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Solve (XᵀWX) β = XᵀWy per channel. XT (m, k, n), yw (m, n), w (m, n) or None.

    Returns β (m, k) and (XᵀWX)⁻¹ (m, k, k).
    """
    work = np.empty_like(XT) if work is None else work
    gram_inv = np.linalg.inv(weighted_gram(XT, w, work))
    beta = (gram_inv @ (work @ yw[..., None]))[..., 0]
    return beta, gram_inv


def predict(XT: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """Xβ per channel: XT (m, k, n), beta (m, k) → (m, n)."""
    return (beta[:, None, :] @ XT)[:, 0, :]


def fit_ar(
    X: np.ndarray,
    Y: np.ndarray,
    *,
    pmax: int,
    order: int | None = None,
    ar_loading: float = 0.0,
    hac_lags: int | None = None,
) -> SolverResult:
    """AR(p) pre-whitened least squares (one pass, as nilearn / MNE-NIRS).

    OLS → AR model of each channel's residual (order fixed or by BIC up to
    ``pmax``) → whitening of y and X → OLS on the whitened data;
    σ̂² = ‖y_w − X_wβ̂‖² / (n − k), cov = σ̂² (X_wᵀX_w)⁻¹, dof = n − k.

    Parameters
    ----------
    X : ndarray of shape (n_times, k)
    Y : ndarray of shape (n_times, m)
    pmax : int
        Largest AR order for the BIC choice.
    order : int, optional
        Fixed AR order.
    ar_loading : float, default=0
        White-noise loading of the AR fit (:func:`fit_ar_coefficients`).
    hac_lags : int, optional
        Pooled-correlation sandwich covariance and effective dof instead
        (:func:`._hac.hac_covariance`; largest lag, samples).
    """
    n, k = X.shape
    m = Y.shape[1]
    ols = fit_ols(X, Y)
    coefs, orders = fit_ar_coefficients(
        Y - X @ ols.beta.T, pmax=pmax, order=order, loading=ar_loading
    )
    f = whitening_filters(coefs)
    beta = np.empty((m, k))
    cov = np.empty((m, k, k))
    dof = np.full(m, float(n - k))
    chunk = max(1, int(CHUNK_BYTES // (n * k * 8)))
    by_order = np.argsort(orders, kind="stable")  # chunks of similar AR order
    for start in range(0, m, chunk):
        sel = by_order[start : start + chunk]
        fc = f[sel, : orders[sel].max() + 1]
        XT, yw = whiten_design(X, fc), whiten_data(Y[:, sel], fc).T
        beta[sel], gram_inv = batched_wls(XT, yw)
        r = yw - predict(XT, beta[sel])
        if hac_lags is None:
            sigma2 = np.einsum("mn,mn->m", r, r) / (n - k)
            cov[sel] = sigma2[:, None, None] * gram_inv
        else:
            cov[sel], dof[sel] = hac_covariance(XT, r, lags=hac_lags)
    return SolverResult(
        beta=beta,
        cov=cov,
        dof=dof,
        ar_order=orders,
        n_iter=np.ones(m, int),
    )
