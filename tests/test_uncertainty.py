"""The covariance and whiteness of a fit, on linear regressions with known answers, against
references written here in plain numpy and scipy."""

import numpy as np
import pytest
import scipy.stats

from bgjax._identify._uncertainty import covariance, newey_west_bandwidth, whiteness


def ar1(rng, n, rho, size=()):
    e = rng.normal(size=(n,) + size)
    out = np.empty_like(e)
    out[0] = e[0] / np.sqrt(1 - rho**2)
    for t in range(1, n):
        out[t] = rho * out[t - 1] + e[t]
    return out


def regression(rng, n, rho):
    """`y = X β + e` with smooth regressors and AR(1) errors; β = (2, −1, 0.5)."""
    t = np.linspace(0.0, 1.0, n)
    x = np.stack([np.ones(n), np.sin(7 * t), np.cos(3 * t) + 0.3 * ar1(rng, n, 0.9)], axis=1)
    beta = np.array([2.0, -1.0, 0.5])
    return x, beta, x @ beta + 0.1 * ar1(rng, n, rho)


def test_classical_covariance_is_that_of_linear_least_squares():
    rng = np.random.default_rng(0)
    x, _, y = regression(rng, 400, 0.0)
    beta_hat, res, *_ = np.linalg.lstsq(x, y, rcond=None)
    r = x @ beta_hat - y
    s2 = res[0] / (400 - 3)
    want = s2 * np.linalg.inv(x.T @ x)
    got = covariance(
        x, r, beta_hat, [(400, 1, False)], method="classical", n_nuisance=0, threshold=1e-9
    )
    np.testing.assert_allclose(got.matrix, want, rtol=1e-10)
    np.testing.assert_allclose(got.std, np.sqrt(np.diag(want)), rtol=1e-10)
    # Nuisance parameters eliminated before (e.g. initial states) cost degrees of freedom.
    fewer = covariance(
        x, r, beta_hat, [(400, 1, False)], method="classical", n_nuisance=7, threshold=1e-9
    )
    np.testing.assert_allclose(fewer.matrix, want * 397 / 390, rtol=1e-10)


def test_hac_covariance_against_a_direct_newey_west_sum():
    """The sandwich with Bartlett weights, written out lag by lag, two channels per sample
    (their scores add within a sample), two runs (their long-run covariances add)."""
    rng = np.random.default_rng(1)
    n, p = 300, 3
    blocks, jac, res = [], [], []
    for _ in range(2):
        j = rng.normal(size=(n, 2, p)) + np.linspace(0, 3, n)[:, None, None]
        r = ar1(rng, n, 0.7, (2,))
        jac.append(j.reshape(-1, p))
        res.append(r.reshape(-1))
        blocks.append((2 * n, 2, False))
    jac, res = np.concatenate(jac), np.concatenate(res)
    estimate = np.array([1.0, -2.0, 0.5])
    got = covariance(jac, res, estimate, blocks, method="hac", n_nuisance=0, threshold=1e-9)

    scale = np.abs(estimate)
    js = jac * scale
    meat = np.zeros((p, p))
    for k, bandwidth in enumerate(got.bandwidths):
        rows = slice(k * 2 * n, (k + 1) * 2 * n)
        g = (js[rows] * res[rows, None]).reshape(n, 2, p).sum(axis=1)
        assert bandwidth == pytest.approx(newey_west_bandwidth(g))
        s = g.T @ g
        for lag in range(1, int(np.ceil(bandwidth))):
            w = 1 - lag / bandwidth
            gamma = g[lag:].T @ g[:-lag]
            s += w * (gamma + gamma.T)
        meat += s
    bread = np.linalg.inv(js.T @ js)
    want = bread @ meat @ bread * (res.size / (res.size - p)) * np.outer(scale, scale)
    np.testing.assert_allclose(got.matrix, want, rtol=1e-9)


def test_andrews_bandwidth_of_an_ar1_score():
    """One AR(1) component: α(1) = 4ρ² / ((1 − ρ)²(1 + ρ)²), bandwidth 1.1447 (α n)^{1/3}."""
    rng = np.random.default_rng(2)
    g = ar1(rng, 20000, 0.6)[:, None]
    rho = 0.6
    alpha = 4 * rho**2 / ((1 - rho) ** 2 * (1 + rho) ** 2)
    assert newey_west_bandwidth(g) == pytest.approx(1.1447 * (alpha * 20000) ** (1 / 3), rel=0.05)


def test_hac_intervals_cover_under_autocorrelated_errors_where_classical_ones_do_not():
    """Monte Carlo: 300 regressions with AR(1) errors (ρ = 0.8). The classical 95 % intervals
    of the smooth regressors' coefficients are far too narrow; the HAC ones cover."""
    rng = np.random.default_rng(3)
    hits_hac, hits_classical = [], []
    for _ in range(300):
        x, beta, y = regression(rng, 800, 0.8)
        beta_hat = np.linalg.lstsq(x, y, rcond=None)[0]
        r = x @ beta_hat - y
        hac = covariance(
            x, r, beta_hat, [(800, 1, False)], method="hac", n_nuisance=0, threshold=1e-9
        )
        hits_hac.append(np.abs(beta_hat - beta) <= 1.96 * hac.std)
        hits_classical.append(np.abs(beta_hat - beta) <= 1.96 * hac.classical_std)
    cover_hac = np.mean(hits_hac, axis=0)
    cover_classical = np.mean(hits_classical, axis=0)
    assert np.all(cover_hac >= 0.87), cover_hac
    assert np.all(cover_classical[:2] < 0.75), cover_classical


def test_frequency_domain_blocks_use_one_score_per_bin():
    """A band-limited fit's rows are real parts of all bins, then imaginary parts: the score
    of a bin sums its real and imaginary rows over the channels, lag 0 only."""
    rng = np.random.default_rng(4)
    n_bins, n_ch, p = 50, 2, 2
    jac = rng.normal(size=(2 * n_bins * n_ch, p))
    res = rng.normal(size=2 * n_bins * n_ch)
    est = np.ones(p)
    got = covariance(
        jac, res, est, [(2 * n_bins * n_ch, n_ch, True)], method="hac", n_nuisance=0, threshold=1e-9
    )
    g = (jac * res[:, None]).reshape(2, n_bins, n_ch, p).sum(axis=(0, 2))
    bread = np.linalg.inv(jac.T @ jac)
    want = bread @ (g.T @ g) @ bread * (res.size / (res.size - p))
    np.testing.assert_allclose(got.matrix, want, rtol=1e-10)
    assert got.bandwidths == [1.0]


def test_a_direction_the_data_cannot_see_has_infinite_errors():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(100, 2))
    jac = np.stack([x[:, 0], x[:, 1], x[:, 1] * 2.0], axis=1)  # third column = 2 × second
    got = covariance(
        jac,
        rng.normal(size=100),
        np.ones(3),
        [(100, 1, False)],
        method="hac",
        n_nuisance=0,
        threshold=1e-6,
    )
    assert got.weak.sum() == 1
    assert np.isfinite(got.std[0]) and np.all(np.isinf(got.std[1:]))
    with pytest.raises(ValueError, match="'hac' or 'classical'"):
        covariance(
            jac,
            np.zeros(100),
            np.ones(3),
            [(100, 1, False)],
            method="white",
            n_nuisance=0,
            threshold=1e-6,
        )


def test_whiteness_against_a_direct_ljung_box():
    rng = np.random.default_rng(6)
    x = ar1(rng, 1000, 0.3)
    got = whiteness(x)
    xc = x - x.mean()
    rho = [np.sum(xc[k:] * xc[:-k]) / np.sum(xc**2) for k in range(1, 21)]
    q = 1000 * 1002 * sum(r**2 / (1000 - k) for k, r in enumerate(rho, start=1))
    assert got["ljung_box_lags"] == 20
    assert got["lag1_autocorrelation"] == pytest.approx(rho[0], rel=1e-12)
    assert got["ljung_box_q"] == pytest.approx(q, rel=1e-12)
    assert got["ljung_box_p"] == pytest.approx(scipy.stats.chi2.sf(q, 20), rel=1e-6, abs=1e-300)
    assert got["ljung_box_p"] < 1e-6
    # White noise: the p-values of many series are uniform, so rejections at 1 % are rare.
    p_values = [whiteness(rng.normal(size=500))["ljung_box_p"] for _ in range(200)]
    assert 0.0 <= np.mean(np.array(p_values) < 0.01) <= 0.04
    assert 0.4 < np.mean(p_values) < 0.6
