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
from scipy.linalg import cho_solve, cholesky, solve_triangular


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


def _real_view(F: np.ndarray) -> np.ndarray:
    """(..., nb) complex as (..., 2 nb) real: re, im interleaved (no copy)."""
    return F.view(np.float64)


def _spectral_gram(Fv: np.ndarray, spec2: np.ndarray) -> np.ndarray:
    """Re(F diag(s) Fᴴ) from the real view of F (k, 2 nb), s repeated per re/im pair."""
    return (Fv * spec2) @ Fv.T


def _expected_residual_autocovariance(
    Fv: np.ndarray, chol: np.ndarray, spec: np.ndarray, gamma: np.ndarray, n: int, nfft: int
) -> np.ndarray:
    """E Σ_t r_t r_{t+l} / σ² for r = (I − QQᵀ)e, cov(e) = σ² Toeplitz(γ), l = 0..L.

    tr(S_l R V R) = (n − l) γ(l) − 2 Σ_j (q_j ⋆ V q_j)(l) + Σ_ij (QᵀVQ)_ij (q_j ⋆ q_i)(l),
    S_l the lag-l shift, every cross-correlation done in the frequency domain. Q is
    the orthonormal basis X̃ L⁻ᵀ of the weighted design (X̃ᵀX̃ = LLᵀ), so its
    transform is L⁻¹ F with F the transform of X̃ (linear, k × k per bin).

    Parameters
    ----------
    Fv : ndarray of shape (k, 2 nb)
        Real view (:func:`_real_view`) of rfft(X̃ᵀ, nfft).
    chol : ndarray of shape (k, k)
        Lower Cholesky factor of X̃ᵀX̃.
    """
    lags = gamma.size - 1
    wt = _rfft_weights(nfft) / nfft
    l_inv = solve_triangular(chol, np.eye(chol.shape[0]), lower=True, check_finite=False)
    Qv = l_inv @ Fv  # L⁻¹F: one k × k product instead of a triangular solve per bin
    G = _spectral_gram(Qv, np.repeat(spec * wt, 2))  # QᵀVQ
    qq = np.einsum("ij,ij->j", Qv, Qv)  # Σ_j |q̂_j|², per re/im entry
    qgq = np.einsum("ij,ij->j", Qv, G @ Qv)  # Σ_ij (QᵀVQ)_ij q̂_i q̂_j*
    # both cross-correlation terms in one inverse transform (it is linear)
    tail = sfft.irfft(_pair_sum(qgq) - 2.0 * _pair_sum(qq) * spec, n=nfft)[: lags + 1]
    return (n - np.arange(lags + 1)) * gamma + tail


def _pair_sum(v: np.ndarray) -> np.ndarray:
    """Sum of each re/im pair of a real view: Re(a·conj(b)) summed from products of views."""
    return v.reshape(-1, 2).sum(axis=1)


def pooled_correlation(
    u: np.ndarray, spectra: list[np.ndarray], chols: list[np.ndarray], lags: int
) -> np.ndarray:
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
    spectra : list of m ndarrays of shape (k, 2 nb)
        Real views of the rfft of each channel's weighted design X̃ᵀ.
    chols : list of m ndarrays of shape (k, k)
        Lower Cholesky factors of X̃ᵀX̃.
    lags : int
    """
    m, n = u.shape
    nfft = _nfft(n, lags)
    acov = _autocovariance(u, lags, nfft)
    ok = acov[:, 0] > 0
    if not ok.any():
        return np.eye(1, lags + 1)[0]
    scale = n / (n - np.arange(lags + 1))
    observed = (acov[ok] / acov[ok, :1]).mean(axis=0)
    gamma = observed * scale
    spec = _symmetric_spectrum(gamma * parzen_window(lags), nfft)
    expected = np.zeros(lags + 1)
    done: dict[int, np.ndarray] = {}  # a design shared by channels (OLS) is done once
    for c in np.flatnonzero(ok):
        key = id(spectra[c])
        if key not in done:
            e = _expected_residual_autocovariance(spectra[c], chols[c], spec, gamma, n, nfft)
            done[key] = e / e[0]
        expected += done[key]
    expected /= ok.sum()
    corrected = gamma + (gamma - expected * scale)  # observed − expected, both per (n − l)
    corrected[0] = 1.0
    return corrected * parzen_window(lags)


def _nfft(n: int, lags: int) -> int:
    return sfft.next_fast_len(n + lags + 1, real=True)


def hac_covariance(
    XT: np.ndarray,
    resid: np.ndarray,
    *,
    lags: int,
    w: np.ndarray | None = None,
    dpsi: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Covariance and effective dof per channel under a pooled noise correlation.

    Per channel one batch of k FFTs of the weighted design X̃ᵀ (shared by the
    projection correction of :func:`pooled_correlation` and the meat
    M = X̃ᵀVX̃, a weighted Gram of those transforms), a Cholesky factor of
    X̃ᵀX̃ and the bread; a design shared by all channels (OLS) is done once.
    The transforms are kept until the meat is formed: m × k × (nfft + 2)
    doubles, which is why the solvers pass chunks of channels (~32 MB of design).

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
    shared = w is None and dpsi is None and XT.strides[0] == 0  # one design for all channels
    u = resid if w is None else w * resid
    nfft = _nfft(n, lags)
    spectra, chols, b_invs = [], [], []
    for c in range(1 if shared else m):  # one channel at a time: its (k, nfft) FFT stays in cache
        xt = XT[c] if w is None else XT[c] * w[c]  # X̃ᵀ
        gram = xt @ xt.T
        if dpsi is None and w is None:
            bread = gram
        else:
            bread = (XT[c] * (w[c] if dpsi is None else dpsi[c])) @ XT[c].T
        spectra.append(_real_view(sfft.rfft(xt, n=nfft, axis=-1)))
        chols.append(cholesky(gram, lower=True, check_finite=False))
        b_invs.append(np.linalg.inv(bread))
    if shared:
        spectra, chols, b_invs = (v * m for v in (spectra, chols, b_invs))
    rho = pooled_correlation(u, spectra, chols, lags)
    spec2 = np.repeat(_symmetric_spectrum(rho, nfft) * _rfft_weights(nfft) / nfft, 2)
    sum_rho2 = rho[0] ** 2 + 2.0 * np.sum(rho[1:] ** 2)
    sw2 = np.full(m, float(n)) if w is None else np.einsum("mn,mn->m", w, w)
    uu = np.einsum("mn,mn->m", u, u)
    cov = np.empty((m, k, k))
    dof = np.empty(m)
    meat = None
    for c in range(m):
        if meat is None or not shared:
            meat = _spectral_gram(spectra[c], spec2)  # X̃ᵀ V X̃
            tr_rv = sw2[c] - np.trace(cho_solve((chols[c], True), meat, check_finite=False))
            sandwich = b_invs[c] @ meat @ b_invs[c]
        sigma2 = uu[c] / tr_rv
        cov[c] = sigma2 * sandwich
        dof[c] = tr_rv**2 / (sw2[c] * sum_rho2)
    return cov, dof
