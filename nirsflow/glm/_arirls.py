"""AR-IRLS: autoregressive pre-whitening with robust (Tukey bisquare) IRLS.

Barker, J. W., Aarabi, A. & Huppert, T. J. (2013). Autoregressive model based
algorithm for correcting motion and serially correlated errors in fNIRS.
Biomed. Opt. Express 4(8), 1366-1379. doi:10.1364/BOE.4.001366
(and the NIRS toolbox's ``+nirs/+math/ar_irls.m``, which we follow).

Per channel, vectorised across the channels of one design:

1. OLS start β⁰.
2. Outer loop, while ‖β − β₀‖ / ‖β₀‖ > ``tol`` (1 %) and fewer than ``max_iter``
   (10) passes:
   a. residual e = y − Xβ; AR model of e, order by BIC up to Pmax
      (:func:`._ar.fit_ar_coefficients`); with ``robust_ar=True`` (default)
      the AR model is refitted on w·e, w the bisquare weights of the first
      fit's innovations (:func:`robust_ar_coefficients`, the toolbox's
      own ``robust_ar_fit.m``): additive motion spikes
      otherwise bias the AR coefficients towards white noise, the whitened
      residual stays coloured and the robust scale, blind to the spikes,
      underestimates the SE (null false-positive rate ≈ 20 % in our tests);
   b. causal whitening f = [1, −a₁ … −a_p] of y and X;
   c. robust regression of y_f on X_f by IRLS with Tukey's bisquare,
      w(u) = (1 − u²)² for |u| < 1, else 0, u = r_adj / (c·s), c = 4.685
      (95 % efficiency at the normal); r_adj = r / √(1 − h) with h the
      leverages of X_f (DuMouchel & O'Brien), s = MAD/0.6745 of r_adj
      (the median of |r_adj| leaving out the k − 1 smallest, as MATLAB's
      ``robustfit``); inner loop until every |Δβ| ≤ 10⁻⁴·|β| or 50 passes,
      starting from OLS in the first outer pass and from the previous β after
      (the same fixed point, reached in fewer passes).
3. Scale: Street, Carroll & Ruppert's (1988) robust σ (MATLAB's
   ``statrobustsigma``), floored as ``robustfit`` does by the OLS/robust blend;
   cov(β) = s² (X_fᵀ W X_f)⁻¹.
4. Degrees of freedom by Satterthwaite's approximation, as the toolbox:
   H = diag(w) − A(AᵀA)⁻¹Aᵀ with A = diag(w) X_f, dof = tr(HᵀH)² / tr((HᵀH)²).
   The toolbox forms H (n × n); :func:`satterthwaite_dof` gets both traces from
   k × k matrices in O(n k²) (derivation in its docstring).

Steps 3-4 are the toolbox's model-based inference (``hac_lags=None``); it is
anticonservative on realistic fNIRS noise (docs/glm.md). With ``hac_lags``,
cov and dof come instead from the sandwich of :mod:`._hac` (bread with the
bisquare's ψ', pooled noise correlation, Worsley-Friston dof), which is what
:func:`nirsflow.glm.fit_glm` uses by default (``GLMConfig.inference``).
"""

from __future__ import annotations

import numpy as np

from ._ar import (
    CHUNK_BYTES,
    fit_ar_coefficients,
    predict,
    weighted_gram,
    whiten_data,
    whiten_design,
    whitening_filters,
)
from ._hac import bisquare_dpsi, hac_covariance
from ._ols import SolverResult, fit_ols
from ._threads import threads

_INNER_TOL = 1e-4
_INNER_MAX = 50
_LEVERAGE_MAX = 0.9999
_MAD_NORMAL = 0.6745


def tukey_bisquare(u: np.ndarray) -> np.ndarray:
    """Tukey's bisquare weight w(u) = (1 − u²)² for |u| < 1, else 0."""
    u2 = np.square(u)
    w = np.square(1.0 - u2)
    w[u2 >= 1.0] = 0.0
    return w


def mad_sigma(r: np.ndarray, k: int) -> np.ndarray:
    """Robust scale per row of r (m, n): median of |r| without its k − 1 smallest, / 0.6745."""
    a = np.abs(r)
    n = a.shape[1]
    length = n - (k - 1)
    hi = (k - 1) + length // 2
    lo = hi if length % 2 else hi - 1
    part = np.partition(a, sorted({lo, hi}), axis=1)
    return 0.5 * (part[:, lo] + part[:, hi]) / _MAD_NORMAL


def robust_ar_coefficients(
    resid: np.ndarray, *, pmax: int, c: float = 4.685, loading: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """AR fit that ignores additive outliers (toolbox ``robust_ar_fit.m``).

    Fit, whiten the residual with the fit, give each sample the bisquare
    weight of its innovation (scale: median absolute deviation / 0.6745),
    refit on the weighted residual w·e (order again by BIC).

    Parameters
    ----------
    resid : ndarray of shape (n_times, m)
    pmax : int
    c : float
    loading : float
        White-noise loading of both AR fits (:func:`._ar.fit_ar_coefficients`).

    Returns
    -------
    coefs, orders : as :func:`nirsflow.glm._ar.fit_ar_coefficients`
    """
    coefs, _ = fit_ar_coefficients(resid, pmax=pmax, loading=loading)
    innov = np.ascontiguousarray(whiten_data(resid, whitening_filters(coefs)).T)  # (m, n)
    # medians along contiguous rows (a median down the columns of (n, m) is 10x slower)
    mad = np.median(np.abs(innov - np.median(innov, axis=1)[:, None]), axis=1) / _MAD_NORMAL
    mad = np.where(mad > 0, mad, 1.0)
    w = tukey_bisquare(innov / (c * mad[:, None]))
    return fit_ar_coefficients(w.T * resid, pmax=pmax, loading=loading)


def _robust_sigma(radj: np.ndarray, s: np.ndarray, h: np.ndarray, c: float, k: int) -> np.ndarray:
    """Street, Carroll & Ruppert (1988) σ with O'Brien's leverage term (``statrobustsigma``)."""
    n = radj.shape[1]
    st = (s * c)[:, None]
    u = radj / st
    u2 = np.square(u)
    outside = u2 >= 1.0
    phi = u * np.square(1.0 - u2)
    dphi = (1.0 - u2) * (1.0 - 5.0 * u2)
    phi[outside] = 0.0
    dphi[outside] = 0.0
    m1 = dphi.mean(axis=1)
    m2 = np.sum((1.0 - h) * phi**2, axis=1) / (n - k)
    ok = m1 > 0  # m1 <= 0 only when most residuals sit in the bisquare's tail
    m1 = np.where(ok, m1, 1.0)
    kk = 1.0 + (k / n) * (1.0 - m1) / m1
    return np.where(ok, kk * np.sqrt(m2) * st[:, 0] / m1, s)


def robust_fit(
    XT: np.ndarray,
    yw: np.ndarray,
    *,
    c: float = 4.685,
    start: np.ndarray | None = None,
    model_cov: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tukey-bisquare IRLS per channel (MATLAB ``robustfit`` semantics).

    Each channel is one call of the compiled :func:`._kernels.irls_channel`
    (OLS of the whitened data, leverages, inner loop to the channel's own
    convergence: every |Δβ| ≤ 10⁻⁴·|β|, at most 50 passes).

    Parameters
    ----------
    XT : ndarray of shape (m, k, n)
        Whitened design of each channel, time last (:func:`._ar.whiten_design`).
    yw : ndarray of shape (m, n)
        Whitened data.
    c : float
        Tuning constant.
    start : ndarray of shape (m, k), optional
        Where the iterations start (default: the OLS fit of the whitened data,
        as ``robustfit``); AR-IRLS passes the previous outer iterate.
    model_cov : bool, default=True
        Compute the model-based covariance s² (XᵀWX)⁻¹ (skipped, NaN, when the
        caller replaces it by the sandwich of :mod:`._hac`).

    Returns
    -------
    beta : ndarray of shape (m, k)
    cov : ndarray of shape (m, k, k)
        s² (XᵀWX)⁻¹.
    w : ndarray of shape (m, n)
        Final robust weights.
    """
    from ._kernels import irls_channel

    m, k, n = XT.shape
    XT = np.ascontiguousarray(XT, dtype=float)
    yw = np.ascontiguousarray(yw, dtype=float)
    tiny_s = 1e-6 * yw.std(axis=1)
    tiny_s = np.where(tiny_s > 0, tiny_s, 1.0)
    beta = np.empty((m, k))
    gram_inv = np.empty((m, k, k))
    w = np.empty((m, n))
    r = np.empty((m, n))
    h = np.empty((m, n))
    ols_s = np.empty(m)
    first = np.zeros(k)
    for ch in range(m):
        ols_s[ch] = irls_channel(
            XT[ch], yw[ch], first if start is None else np.ascontiguousarray(start[ch], dtype=float),
            start is not None, float(c), float(tiny_s[ch]), _INNER_TOL, _INNER_MAX, _LEVERAGE_MAX,
            beta[ch], w[ch], r[ch], h[ch], gram_inv[ch],
        )
    if not model_cov:
        return beta, np.full((m, k, k), np.nan), w
    radj = r * (1.0 / np.sqrt(1.0 - h))
    s_mad = np.maximum(mad_sigma(radj, k), tiny_s)
    robust_s = _robust_sigma(radj, s_mad, h, c, k)
    s = np.maximum(robust_s, np.sqrt((ols_s**2 * k**2 + robust_s**2 * n) / (k**2 + n)))
    return beta, (s**2)[:, None, None] * gram_inv, w


def satterthwaite_dof(
    w: np.ndarray, XT: np.ndarray, *, work: np.ndarray | None = None
) -> np.ndarray:
    """Satterthwaite dof tr(H²)² / tr(H⁴), H = D − A(AᵀA)⁻¹Aᵀ, D = diag(w), A = D X_f.

    With Q an orthonormal basis of A (n × k), ρᵢ = ‖qᵢ‖² (leverages of A),
    M = QᵀDQ, H symmetric:

    - tr(H²) = Σ w² − 2 Σ w ρ + k
    - tr(H⁴) = Σ w⁴ + k + 2 tr(M²) + 4 Σ w² ρ − 4 Σ w³ ρ − 4 Σ w ρ

    and tr(M²) = tr((G⁻¹C)²) with G = AᵀA, C = AᵀDA, so nothing n × n is formed.

    Parameters
    ----------
    w : ndarray of shape (m, n)
        Robust weights.
    XT : ndarray of shape (m, k, n)
        Whitened design, time last.
    work : ndarray of shape (m, k, n), optional
        Scratch buffer (overwritten).

    Returns
    -------
    ndarray of shape (m,)
    """
    m, k, n = XT.shape
    work = np.empty_like(XT) if work is None else work
    w2 = w**2
    g_inv = np.linalg.pinv(weighted_gram(XT, w2, work), hermitian=True)  # (AᵀA)⁻¹
    C = weighted_gram(XT, w2 * w, work)  # AᵀDA
    rho = np.empty((m, n))
    rows = np.empty((k, n))
    for i in range(m):  # leverages of A: ρ = w² · xᵀ(AᵀA)⁻¹x
        np.matmul(g_inv[i], XT[i], out=rows)
        rho[i] = np.einsum("kn,kn->n", rows, XT[i]) * w2[i]
    gc = g_inv @ C
    tr_m2 = np.einsum("mij,mji->m", gc, gc)
    tr_h2 = w2.sum(1) - 2 * (w * rho).sum(1) + k
    tr_h4 = (w2**2).sum(1) + k + 2 * tr_m2 + 4 * (w2 * rho).sum(1) - 4 * (w2 * w * rho).sum(1) - 4 * (w * rho).sum(1)
    return tr_h2**2 / tr_h4


def fit_ar_irls(
    X: np.ndarray,
    Y: np.ndarray,
    *,
    pmax: int,
    c: float = 4.685,
    tol: float = 0.01,
    max_iter: int = 10,
    robust_ar: bool = True,
    ar_loading: float = 0.0,
    hac_lags: int | None = None,
) -> SolverResult:
    """AR-IRLS of every channel on the shared design X (Barker et al. 2013).

    Parameters
    ----------
    X : ndarray of shape (n_times, k)
        Design (full column rank).
    Y : ndarray of shape (n_times, m)
        Data, one column per channel.
    pmax : int
        Largest AR order (the toolbox's default is 4·fs).
    c : float, default=4.685
        Tukey bisquare tuning constant.
    tol : float, default=0.01
        Outer-loop relative change of β.
    max_iter : int, default=10
        Outer iterations at most.
    robust_ar : bool, default=True
        Fit the AR model robustly (:func:`robust_ar_coefficients`).
    ar_loading : float, default=0
        White-noise loading of the AR fits (:func:`._ar.fit_ar_coefficients`).
    hac_lags : int, optional
        If given, cov and dof are the pooled-correlation sandwich of
        :func:`._hac.hac_covariance` with this largest lag (samples),
        computed on the last pass's whitened design, residual and weights;
        the correlation is pooled over the channels of a chunk that reach
        their last pass together (pooling over all channels of the call
        instead changed nothing measurable on the null recordings, docs/glm.md).

    Returns
    -------
    SolverResult
        dof is the Satterthwaite estimate; ``n_iter`` the outer passes.
    """
    n, k = X.shape
    m = Y.shape[1]
    beta = fit_ols(X, Y).beta
    cov = np.empty((m, k, k))
    dof = np.empty(m)
    orders = np.zeros(m, int)
    n_iter = np.zeros(m, int)
    active = np.ones(m, bool)
    chunk = max(1, int(CHUNK_BYTES // (n * k * 8)))

    def run_chunk(sel: np.ndarray, coefs: np.ndarray) -> None:
        """One outer pass of the channels ``sel`` (disjoint across chunks: thread-safe)."""
        f = whitening_filters(coefs[:, : orders[sel].max()])
        XT, yw = whiten_design(X, f), whiten_data(Y[:, sel], f).T
        warm = beta[sel] if n_iter[sel].min() > 0 else None
        new, cov[sel], w = robust_fit(XT, yw, c=c, start=warm, model_cov=hac_lags is None)
        change = np.linalg.norm(new - beta[sel], axis=1) / np.linalg.norm(beta[sel], axis=1)
        beta[sel] = new
        n_iter[sel] += 1
        active[sel] = (change > tol) & (n_iter[sel] < max_iter)
        final = ~active[sel]  # the dof is only needed from a channel's last pass
        if final.any():
            pick = slice(None) if final.all() else final
            if hac_lags is None:
                dof[sel[final]] = satterthwaite_dof(w[pick], XT[pick])
            else:
                r = yw[pick] - predict(XT[pick], new[pick])
                cov[sel[final]], dof[sel[final]] = hac_covariance(
                    XT[pick], r, w=w[pick], dpsi=bisquare_dpsi(w[pick]), lags=hac_lags
                )

    coefs = np.zeros((m, max(1, min(pmax, n // 4))))  # AR coefficients, zero-padded

    def ar_piece(sel: np.ndarray) -> None:
        """AR models of the residuals of channels ``sel`` (per channel, so pieces are independent)."""
        resid = Y[:, sel] - X @ beta[sel].T
        if robust_ar:
            a, orders[sel] = robust_ar_coefficients(resid, pmax=pmax, c=c, loading=ar_loading)
        else:
            a, orders[sel] = fit_ar_coefficients(resid, pmax=pmax, loading=ar_loading)
        coefs[sel] = 0.0
        coefs[sel, : a.shape[1]] = a

    with threads(-(-m // chunk)) as pool:
        for _ in range(max_iter):
            idx = np.flatnonzero(active)
            if idx.size == 0:
                break
            pool.run(ar_piece, [(idx[i : i + chunk],) for i in range(0, idx.size, chunk)])
            by_order = np.argsort(orders[idx], kind="stable")  # chunks of similar AR order
            locs = [by_order[i : i + chunk] for i in range(0, idx.size, chunk)]
            pool.run(run_chunk, [(idx[loc], coefs[idx[loc]]) for loc in locs])
    return SolverResult(beta=beta, cov=cov, dof=dof, ar_order=orders, n_iter=n_iter)
