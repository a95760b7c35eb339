"""GLM solver kernels against independent references: statsmodels OLS and RLM,
explicit lag matrices, scipy's lfilter, the explicit n x n Satterthwaite formula."""

from __future__ import annotations

import numpy as np
import pytest
import statsmodels.api as sm
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy.signal import lfilter

from nirsflow.errors import UserError
from nirsflow.glm import fit_ar, fit_ar_coefficients, fit_ar_irls, fit_ols, satterthwaite_dof
from nirsflow.glm._ar import _lag_gram, whiten_data, whiten_design, whitening_filters
from nirsflow.glm._arirls import mad_sigma, robust_fit, tukey_bisquare
from nirsflow.glm._ols import check_design


def _design(n=400):
    t = np.linspace(-1, 1, n)
    return np.column_stack([np.sin(7 * t) > 0, t, np.ones(n)]).astype(float)


def test_ols_matches_statsmodels():
    rng = np.random.default_rng(1)
    X = _design()
    Y = rng.standard_normal((400, 3)) + X @ np.array([[1.0, -2.0, 0.5]]).T
    res = fit_ols(X, Y)
    for c in range(3):
        ref = sm.OLS(Y[:, c], X).fit()
        assert_allclose(res.beta[c], ref.params, rtol=1e-10)
        assert_allclose(np.sqrt(np.diag(res.cov[c])), ref.bse, rtol=1e-10)
        assert res.dof[c] == ref.df_resid


def test_rank_deficient_design_is_a_user_error():
    X = np.column_stack([np.ones(50), np.arange(50.0), 2 * np.arange(50.0)])
    with pytest.raises(UserError, match="rank deficient"):
        check_design(X, ["a", "b", "c"])


@settings(max_examples=25, deadline=None)
@given(n=st.integers(30, 120), p=st.integers(1, 6), seed=st.integers(0, 2**31))
def test_lag_gram_equals_explicit_forward_backward_lag_matrix(n, p, seed):
    e = np.random.default_rng(seed).standard_normal((2, n))
    g = _lag_gram(e, p)
    for c in range(2):
        def lagmat(y):
            return np.array([np.r_[1.0, y[t - np.arange(1, p + 1)], y[t]] for t in range(p, n)])
        A = np.vstack([lagmat(e[c]), lagmat(e[c][::-1])])
        assert_allclose(g[c], A.T @ A, rtol=1e-9, atol=1e-9)


def test_ar_fit_recovers_coefficients_and_bic_order():
    rng = np.random.default_rng(2)
    y = lfilter([1.0], [1.0, -1.2, 0.5], rng.standard_normal((20000, 3)), axis=0)
    coefs, orders = fit_ar_coefficients(y, pmax=20)
    assert (orders == 2).all()
    assert_allclose(coefs[:, :2], np.tile([1.2, -0.5], (3, 1)), atol=0.02)


def test_fixed_order_ar_equals_least_squares_on_stacked_lags():
    rng = np.random.default_rng(3)
    y = lfilter([1.0], [1.0, -0.7], rng.standard_normal(500)) * 1e-6  # MNE units (mol/L)
    coefs, orders = fit_ar_coefficients(y[:, None], pmax=10, order=3)
    A = np.vstack([
        np.column_stack([np.ones(497), *(y[3 - lag : 500 - lag] for lag in (1, 2, 3))]),
        np.column_stack([np.ones(497), *(y[::-1][3 - lag : 500 - lag] for lag in (1, 2, 3))]),
    ])
    ref = np.linalg.lstsq(A, np.r_[y[3:], y[::-1][3:]], rcond=None)[0]
    assert orders[0] == 3
    assert_allclose(coefs[0], ref[1:], rtol=1e-6)


def test_whitening_equals_lfilter_with_the_toolbox_offset():
    rng = np.random.default_rng(4)
    X, Y = rng.standard_normal((80, 3)), rng.standard_normal((80, 2))
    f = whitening_filters(np.array([[0.5, 0.2], [0.9, 0.0]]))
    Xw, Yw = whiten_design(X, f), whiten_data(Y, f)
    for c in range(2):
        # NIRS toolbox myFilter: subtract the first sample, filter, add sum(f) * first sample
        ref = lfilter(f[c], 1, X - X[0], axis=0) + f[c].sum() * X[0]
        assert_allclose(Xw[c].T, ref, atol=1e-12)  # whiten_design is (m, k, n)
        ref_y = lfilter(f[c], 1, Y[:, c] - Y[0, c]) + f[c].sum() * Y[0, c]
        assert_allclose(Yw[:, c], ref_y, atol=1e-12)


def test_bisquare_and_mad_sigma():
    u = np.array([-1.5, -1.0, -0.5, 0.0, 0.5, 0.99])
    assert_allclose(tukey_bisquare(u), [0, 0, 0.5625, 1, 0.5625, (1 - 0.99**2) ** 2])
    r = np.random.default_rng(5).standard_normal((3, 21))
    for k in (1, 2, 5):
        ref = [np.median(np.sort(np.abs(x))[k - 1 :]) / 0.6745 for x in r]
        assert_allclose(mad_sigma(r, k), ref)


@settings(max_examples=20, deadline=None)
@given(n=st.integers(20, 60), k=st.integers(1, 4), seed=st.integers(0, 2**31))
def test_satterthwaite_dof_equals_the_n_by_n_formula(n, k, seed):
    rng = np.random.default_rng(seed)
    Xw = rng.standard_normal((2, n, k))
    w = rng.uniform(0.0, 1.0, (2, n))
    w[:, : n // 10] = 0.0
    got = satterthwaite_dof(w, Xw.transpose(0, 2, 1))
    for c in range(2):
        A = w[c][:, None] * Xw[c]
        H = np.diag(w[c]) - A @ np.linalg.pinv(A.T @ A) @ A.T  # the toolbox's n x n H
        HtH = H.T @ H
        assert_allclose(got[c], np.trace(HtH) ** 2 / np.sum(HtH**2), rtol=1e-8)


def test_satterthwaite_dof_is_n_minus_k_without_weights():
    Xw = np.random.default_rng(6).standard_normal((1, 100, 4))
    assert_allclose(satterthwaite_dof(np.ones((1, 100)), Xw.transpose(0, 2, 1)), [96.0])


def test_robust_fit_matches_statsmodels_rlm_tukey():
    rng = np.random.default_rng(7)
    n = 600
    X = np.column_stack([np.sin(np.arange(n) / 30.0), np.ones(n)])
    y = X @ [2.0, 1.0] + rng.standard_normal(n)
    y[rng.choice(n, 15, replace=False)] += 25.0  # outliers
    beta, cov, w = robust_fit(X.T[None], y[None], c=4.685)
    dof = satterthwaite_dof(w, X.T[None])
    ref = sm.RLM(y, X, M=sm.robust.norms.TukeyBiweight(c=4.685)).fit(conv="coefs", tol=1e-10)
    # RLM has no leverage adjustment; with leverages ~k/n the fits agree closely
    assert_allclose(beta[0], ref.params, rtol=2e-3)
    # SEs: Huber's H1 (RLM) vs Street et al.'s sigma floored by the OLS blend (robustfit),
    # which the 15 outliers raise by ~5 % here
    assert_allclose(np.sqrt(np.diag(cov[0])), ref.bse, rtol=0.15)
    assert w[0][np.abs(y - X @ beta[0]) > 10].max() == 0.0
    assert 560 < dof[0] < 600


def test_robust_fit_without_outliers_is_close_to_ols():
    rng = np.random.default_rng(8)
    X = np.column_stack([np.sin(np.arange(500) / 20.0), np.ones(500)])
    y = X @ [1.0, 0.0] + rng.standard_normal(500)
    beta, cov, _ = robust_fit(X.T[None], y[None])
    ols = fit_ols(X, y[:, None])
    assert_allclose(beta[0], ols.beta[0], atol=0.3 * np.sqrt(ols.cov[0, 0, 0]))


def test_ar_solver_recovers_beta_and_se_on_white_innovations():
    rng = np.random.default_rng(9)
    n, m = 3000, 40
    X = np.column_stack([np.sin(np.arange(n) / 40.0) > 0, np.ones(n)]).astype(float)
    noise = lfilter([1.0], [1.0, -0.8], rng.standard_normal((n, m)), axis=0)
    Y = X @ np.array([[1.0, 0.0]]).T + noise
    res = fit_ar(X, Y, pmax=20)
    z = (res.beta[:, 0] - 1.0) / np.sqrt(res.cov[:, 0, 0])
    assert abs(z.mean()) < 0.5 and 0.7 < z.std() < 1.3
    assert np.median(res.ar_order) == 1


def test_ar_irls_is_scale_equivariant_and_stops():
    rng = np.random.default_rng(10)
    n = 1500
    X = np.column_stack([np.sin(np.arange(n) / 25.0), np.ones(n)])
    Y = X @ np.array([[1.0, 0.0]]).T + lfilter([1], [1, -0.6], rng.standard_normal((n, 3)), axis=0)
    a = fit_ar_irls(X, Y, pmax=20)
    b = fit_ar_irls(X, Y * 1e-6, pmax=20)
    assert_allclose(b.beta, a.beta * 1e-6, rtol=1e-6)
    assert_allclose(b.dof, a.dof, rtol=1e-6)
    assert (a.n_iter >= 1).all() and (a.n_iter <= 10).all()


def _robustfit_reference(XT, yw, c=4.685, start=None):
    """Tukey-bisquare IRLS in plain NumPy, one channel at a time (MATLAB ``robustfit``:
    leverage-adjusted residuals, MAD scale without the k − 1 smallest, stop when every
    |Δβ| ≤ 1e-4·|β|, 50 passes at most); the compiled kernel must give the same fit."""
    m, k, n = XT.shape
    betas, weights = np.empty((m, k)), np.empty((m, n))
    for ch in range(m):
        X, y = XT[ch].T, yw[ch]
        h = np.minimum(0.9999, np.einsum("nk,kj,nj->n", X, np.linalg.inv(X.T @ X), X))
        beta = np.linalg.solve(X.T @ X, X.T @ y) if start is None else start[ch].copy()
        tiny = 1e-6 * y.std() or 1.0
        for _ in range(50):
            radj = (y - X @ beta) / np.sqrt(1.0 - h)
            s = max(np.median(np.sort(np.abs(radj))[k - 1 :]) / 0.6745, tiny)
            w = tukey_bisquare(radj / (c * s))
            new = np.linalg.solve(X.T @ (w[:, None] * X), X.T @ (w * y))
            done = np.all(np.abs(new - beta) <= 1e-4 * np.maximum(np.abs(new), np.abs(beta)))
            beta = new
            if done:
                break
        betas[ch], weights[ch] = beta, w
    return betas, weights


@pytest.mark.parametrize("warm", [False, True])
def test_compiled_robust_fit_equals_the_numpy_iteration(warm):
    rng = np.random.default_rng(12)
    n, m = 900, 4
    X = np.column_stack([np.sin(np.arange(n) / 30.0), np.cos(np.arange(n) / 70.0), np.ones(n)])
    f = whitening_filters(rng.uniform(-0.5, 0.5, (m, 2)))
    Y = X @ rng.standard_normal((3, m)) + rng.standard_normal((n, m))
    Y[rng.random((n, m)) < 0.02] += 20.0  # outliers
    XT, yw = whiten_design(X, f), whiten_data(Y, f).T
    start = rng.standard_normal((m, 3)) if warm else None
    beta, _, w = robust_fit(XT, yw, start=start)
    ref_beta, ref_w = _robustfit_reference(XT, yw, start=start)
    assert_allclose(beta, ref_beta, rtol=1e-9, atol=1e-12)
    assert_allclose(w, ref_w, atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(5, 400), k=st.integers(1, 5), ties=st.booleans(), seed=st.integers(0, 2**31))
def test_compiled_mad_sigma_equals_numpy(n, k, ties, seed):
    from nirsflow.glm._kernels import mad_sigma as compiled

    rng = np.random.default_rng(seed)
    r = rng.standard_normal(n)
    if ties:
        r = np.round(r, 1) * (rng.random(n) < 0.7)
    adj = 1.0 + rng.random(n)
    assert compiled(r, adj, k, np.empty(n)) == mad_sigma((r * adj)[None], k)[0]


def test_hac_covariance_equals_the_dense_formulas():
    """Pooled correlation with its projection correction, sandwich, σ̂² and Worsley-Friston
    dof from explicit n × n matrices (Toeplitz V, residual-forming R = I − X̃(X̃ᵀX̃)⁻¹X̃ᵀ).

    The FFT form of the correction's lag sums keeps the products that reach past the
    record's ends, an O((L/n)²) difference (1e-4 of the sums at n = 240, L = 12; 1e-6
    at n = 1920): the correction is checked to 5 % of its size, the sandwich given ρ to
    1e-9."""
    from scipy import fft as sfft
    from scipy.linalg import toeplitz

    from nirsflow.glm import _hac

    rng = np.random.default_rng(13)
    n, m, k, L = 240, 3, 6, 12
    XT = rng.standard_normal((m, k, n))
    resid = lfilter([1.0], [1.0, -0.6], rng.standard_normal((m, n)), axis=1)
    w = rng.uniform(0.3, 1.0, (m, n))
    dpsi = _hac.bisquare_dpsi(w)
    cov, dof = _hac.hac_covariance(XT, resid, lags=L, w=w, dpsi=dpsi)

    u = w * resid
    lag = np.arange(L + 1)
    taper = _hac.parzen_window(L)
    acov = np.array([[u[c, : n - d] @ u[c, d:] for d in lag] for c in range(m)])
    gamma = (acov / acov[:, :1]).mean(axis=0) * n / (n - lag)
    V0 = toeplitz(np.r_[gamma * taper, np.zeros(n - L - 1)])
    expected = np.zeros(L + 1)
    for c in range(m):
        Xt = (XT[c] * w[c]).T
        R = np.eye(n) - Xt @ np.linalg.solve(Xt.T @ Xt, Xt.T)
        e = np.array([np.trace(R @ V0 @ R, offset=d) for d in lag])
        e += (n - lag) * (gamma - gamma * taper)  # the first term is untapered
        expected += e / e[0] / m
    rho_dense = 2 * gamma - expected * n / (n - lag)
    rho_dense[0] = 1.0
    rho_dense *= taper
    nfft = _hac._nfft(n, L)
    xts = [XT[c] * w[c] for c in range(m)]
    rho = _hac.pooled_correlation(
        u, [_hac._real_view(sfft.rfft(x, n=nfft)) for x in xts],
        [np.linalg.cholesky(x @ x.T) for x in xts], L)
    correction = np.abs(rho_dense - gamma * taper)[1:].max()
    assert correction > 0.01
    assert np.abs(rho - rho_dense).max() < 0.05 * correction

    V = toeplitz(np.r_[rho, np.zeros(n - L - 1)])
    for c in range(m):
        Xt = xts[c].T
        meat = Xt.T @ V @ Xt
        b_inv = np.linalg.inv((XT[c] * dpsi[c]) @ XT[c].T)
        tr_rv = w[c] @ w[c] - np.trace(np.linalg.solve(Xt.T @ Xt, meat))
        assert_allclose(cov[c], u[c] @ u[c] / tr_rv * b_inv @ meat @ b_inv, rtol=1e-9)
        assert_allclose(dof[c], tr_rv**2 / (w[c] @ w[c] * (rho[0] ** 2 + 2 * np.sum(rho[1:] ** 2))),
                        rtol=1e-9)


def test_ar_irls_in_threads_equals_one_thread(monkeypatch):
    """Chunks solved in two threads give the same bytes as one thread."""
    import nirsflow.glm._arirls as arirls_mod
    import nirsflow.glm._threads as threads_mod

    rng = np.random.default_rng(14)
    n, m = 1200, 12
    X = np.column_stack([np.sin(np.arange(n) / 25.0), np.ones(n)])
    Y = X @ rng.standard_normal((2, m)) + lfilter([1], [1, -0.7], rng.standard_normal((n, m)), axis=0)
    monkeypatch.setattr(arirls_mod, "CHUNK_BYTES", 3 * n * 2 * 8)  # 3 channels per chunk
    monkeypatch.setattr(threads_mod, "blas_threads", lambda: 1)
    one = fit_ar_irls(X, Y, pmax=10, hac_lags=50)
    monkeypatch.setattr(threads_mod, "blas_threads", lambda: 2)
    two = fit_ar_irls(X, Y, pmax=10, hac_lags=50)
    for field in ("beta", "cov", "dof", "ar_order", "n_iter"):
        np.testing.assert_array_equal(getattr(one, field), getattr(two, field))


def test_ar_fit_of_a_channel_does_not_depend_on_its_batch():
    """AR-IRLS fits the AR models on chunks of channels (in threads): a channel's
    coefficients must be the same bytes alone as in any batch, including a batch in
    which another channel's lag Gram needs a larger ridge."""
    from nirsflow.glm._ar import _cholesky
    from nirsflow.glm._arirls import robust_ar_coefficients

    rng = np.random.default_rng(21)
    e = lfilter([1], [1, -1.2, 0.4], rng.standard_normal((3000, 6)), axis=0)
    e[rng.random(e.shape) < 0.01] += 8.0  # spikes, for the robust refit's weights
    for fit in (fit_ar_coefficients, robust_ar_coefficients):
        coefs, orders = fit(e, pmax=12)
        for c in range(e.shape[1]):
            alone, order = fit(e[:, [c]], pmax=12)
            assert order[0] == orders[c]
            np.testing.assert_array_equal(alone[0, : order[0]], coefs[c, : orders[c]])
    good = np.array([[2.0, 0.5], [0.5, 1.0]])
    almost = np.array([[1.0, 1.0], [1.0, 1.0 - 5e-11]])  # not PD with a 1e-12 ridge, PD with 1e-10
    both = _cholesky(np.stack([good, almost]))
    np.testing.assert_array_equal(both[0], _cholesky(good[None])[0])
    assert_allclose(both[1] @ both[1].T, almost, atol=1e-9)
