"""Autocorrelation-robust covariance of GLM estimates with a pooled noise
correlation, for recordings whose per-channel noise model cannot be trusted
(band-passed data; ordinary least squares).

Why. After a band-pass (paper IV-C: 0.04-0.15 Hz) the noise spectrum has deep
stop bands that no finite AR model whitens: the whitened residual stays
coloured and the model-based SE (s² (XᵀWX)⁻¹ with dof ≈ n) are far too small
(null false-positive share ≈ 0.7 at p < 0.05, docs/glm.md).

What. The estimator is kept (β̂ = (XᵀWX)⁻¹XᵀWy on the whitened data and
design, W the robust weights or I). Its covariance is the sandwich of an
M-estimate under serially correlated errors (Huber 1981, 7.6) with the error
correlation V estimated as SPM does for filtered fMRI data — one correlation
shape pooled over the channels of a fit, a variance per channel (Friston et
al. 2002, "Classical and Bayesian inference in neuroimaging: applications") —
and the effective degrees of freedom of Worsley & Friston (1995):

- u_t = w_t r_t, the ψ-residuals of each channel; ρ̄(l) the mean over channels of
  their autocorrelations, l = 0..L, corrected to first order for the fit's
  projection (:func:`pooled_correlation`), times Parzen's lag window (so that V
  is positive semi-definite; Priestley 1981, 6.2.3);
- B = Σ_t ψ'(u_t) x_t x_tᵀ (XᵀX for least squares), X̃ = diag(w) X,
  M = X̃ᵀ V X̃ (a sum over lags, done with FFTs of length ≥ n + L);
- σ̂² = uᵀu / tr(RV) with tr(RV) = Σ w² − tr((X̃ᵀX̃)⁻¹ M) (unbiased under V);
- cov(β̂) = σ̂² B⁻¹ M B⁻¹;
- ν = tr(RV)² / tr(RVRV) ≈ tr(RV)² / (Σ_t w_t² · Σ_{|l| ≤ L} ρ̄(l)²), the
  Satterthwaite dof of σ̂² (Worsley & Friston 1995, eq. 7, leaving out the
  O(k/n) projection terms).
"""

from __future__ import annotations

import numpy as np
from scipy import fft as sfft


def bisquare_dpsi(w: np.ndarray) -> np.ndarray:
    """ψ'(u) of Tukey's bisquare from its IRLS weight w = (1 − u²)²: √w (5√w − 4).

    ψ(u) = u (1 − u²)², ψ'(u) = (1 − u²)(1 − 5u²), and 1 − u² = √w inside |u| < 1.
    The sandwich of an M-estimate needs ψ' in its bread (Huber 1981, 7.6);
    the IRLS Gram XᵀWX in its place understates the variance, since ψ' ≤ w.
    """
    root = np.sqrt(w)
    return root * (5.0 * root - 4.0)


def parzen_window(lags: int) -> np.ndarray:
    """Parzen's lag window κ(l/L), l = 0..L (its transform is ≥ 0)."""
    x = np.arange(lags + 1) / (lags + 1.0)
    return np.where(x <= 0.5, 1.0 - 6.0 * x**2 + 6.0 * x**3, 2.0 * (1.0 - x) ** 3)


def _symmetric_spectrum(rho: np.ndarray, nfft: int) -> np.ndarray:
    """rfft of the symmetric sequence ρ(|l|), l = −L..L, laid out circularly."""
    full = np.zeros(nfft)
    full[: rho.size] = rho
    full[nfft - rho.size + 1 :] = rho[1:][::-1]
    return np.maximum(sfft.rfft(full).real, 0.0)


def _rfft_weights(nfft: int) -> np.ndarray:
    """Weights that turn a sum over rfft bins into a sum over all nfft bins."""
    wt = np.full(nfft // 2 + 1, 2.0)
    wt[0] = 1.0
    if nfft % 2 == 0:
        wt[-1] = 1.0
    return wt


def _autocovariance(u: np.ndarray, lags: int, nfft: int) -> np.ndarray:
    """Σ_t u_t u_{t+l} of each row of u (m, n), l = 0..L."""
    U = sfft.rfft(u, n=nfft, axis=1)
    return sfft.irfft(np.abs(U) ** 2, n=nfft, axis=1)[:, : lags + 1]


def _expected_residual_autocovariance(
    Qf: np.ndarray, spec: np.ndarray, gamma: np.ndarray, n: int, nfft: int
) -> np.ndarray:
    """E Σ_t r_t r_{t+l} / σ² for r = (I − QQᵀ)e, cov(e) = σ² Toeplitz(γ), l = 0..L.

    tr(S_l R V R) = (n − l) γ(l) − 2 Σ_j (q_j ⋆ V q_j)(l) + Σ_ij (QᵀVQ)_ij (q_j ⋆ q_i)(l),
    S_l the lag-l shift, every cross-correlation done in the frequency domain.
    """
    lags = gamma.size - 1
    wt = _rfft_weights(nfft) / nfft
    G = ((Qf * (spec * wt)) @ Qf.conj().T).real  # QᵀVQ
    t1 = sfft.irfft((np.abs(Qf) ** 2 * spec).sum(axis=0), n=nfft)[: lags + 1]
    t2 = sfft.irfft((Qf * (G @ Qf.conj())).sum(axis=0).real, n=nfft)[: lags + 1]
    return (n - np.arange(lags + 1)) * gamma - 2.0 * t1 + t2


def pooled_correlation(u: np.ndarray, xt: np.ndarray, lags: int) -> np.ndarray:
    """Noise correlation γ(l), l = 0..L, pooled over channels, corrected for the fit.

    The mean over channels of their ψ-residuals' autocorrelations, each lag's
    sum divided by n − l; then one step of a correction for the projection
    of the fit, which takes the design's frequencies out of the residual (a
    first-order version of what ReML does in SPM): the expected residual
    autocorrelation under the first estimate is computed per channel
    (:func:`_expected_residual_autocovariance`) and the observed-minus-expected
    difference added back. Parzen-tapered.

    Parameters
    ----------
    u : ndarray of shape (m, n)
        ψ-residuals.
    xt : ndarray of shape (m, k, n)
        Weighted design of each channel, time last.
    lags : int
    """
    m, n = u.shape
    nfft = sfft.next_fast_len(n + lags + 1, real=True)
    acov = _autocovariance(u, lags, nfft)
    ok = acov[:, 0] > 0
    if not ok.any():
        return np.eye(1, lags + 1)[0]
    scale = n / (n - np.arange(lags + 1))
    observed = (acov[ok] / acov[ok, :1]).mean(axis=0)
    gamma = observed * scale
    spec = _symmetric_spectrum(gamma * parzen_window(lags), nfft)
    expected = np.zeros(lags + 1)
    for c in np.flatnonzero(ok):
        q, _ = np.linalg.qr(xt[c].T)
        e = _expected_residual_autocovariance(sfft.rfft(q.T, n=nfft, axis=1), spec, gamma, n, nfft)
        expected += e / e[0]
    expected /= ok.sum()
    corrected = gamma + (gamma - expected * scale)  # observed − expected, both per (n − l)
    corrected[0] = 1.0
    return corrected * parzen_window(lags)


def hac_covariance(
    XT: np.ndarray,
    resid: np.ndarray,
    *,
    lags: int,
    w: np.ndarray | None = None,
    dpsi: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Covariance and effective dof per channel under a pooled noise correlation.

    Parameters
    ----------
    XT : ndarray of shape (m, k, n)
        Design of each channel as fitted (whitened), time last.
    resid : ndarray of shape (m, n)
        Residuals of the fit (whitened data minus fit).
    lags : int
        Largest lag L of the correlation, in samples (the Parzen window's width).
    w : ndarray of shape (m, n), optional
        Robust weights w = ψ(u)/u of an M-estimate (default 1).
    dpsi : ndarray of shape (m, n), optional
        ψ'(u_t), the bread's weights (default: w; for Tukey's bisquare use
        :func:`bisquare_dpsi`).

    Returns
    -------
    cov : ndarray of shape (m, k, k)
    dof : ndarray of shape (m,)
    """
    m, k, n = XT.shape
    lags = int(min(max(lags, 1), n // 2))
    w = np.ones((m, n)) if w is None else w
    dpsi = w if dpsi is None else dpsi
    u = w * resid
    rho = pooled_correlation(u, XT * w[:, None, :], lags)
    nfft = sfft.next_fast_len(n + lags + 1, real=True)
    spec = _symmetric_spectrum(rho, nfft) * _rfft_weights(nfft) / nfft
    sum_rho2 = rho[0] ** 2 + 2.0 * np.sum(rho[1:] ** 2)
    cov = np.empty((m, k, k))
    dof = np.empty(m)
    for c in range(m):  # one channel at a time: its (k, nfft) FFT stays in cache
        xt = XT[c] * w[c]  # X̃ᵀ
        b_inv = np.linalg.inv((XT[c] * dpsi[c]) @ XT[c].T)
        G = sfft.rfft(xt, n=nfft, axis=-1)
        M = ((G * spec) @ G.conj().T).real  # X̃ᵀ V X̃
        sw2 = float(w[c] @ w[c])
        tr_rv = sw2 - np.trace(np.linalg.solve(xt @ xt.T, M))
        sigma2 = float(u[c] @ u[c]) / tr_rv
        cov[c] = sigma2 * (b_inv @ M @ b_inv)
        dof[c] = tr_rv**2 / (sw2 * sum_rho2)
    return cov, dof
