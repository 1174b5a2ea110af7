"""Settlement laws of one run (analysis.settlement); the transition of B across runs is
tests/test_analysis_transition.py."""

import numpy as np
import pytest
import statsmodels.api as sm
from scipy.signal import lfilter
from statsmodels.stats.sandwich_covariance import cov_hac

from analysis.settlement import (
    compare_laws,
    default_hac_lags,
    fit_log_law,
    fit_power_law,
    fit_shenton,
)

A_TRUE, B_TRUE, SIGMA = 1.0e-3, 2.0e-4, 1.0e-5  # m, m per e-fold, m


def log_series(n_cycles=1000, seed=0, sigma=SIGMA):
    rng = np.random.default_rng(seed)
    n = np.arange(1, n_cycles + 1, dtype=float)
    return n, A_TRUE + B_TRUE * np.log(n) + rng.normal(0.0, sigma, n.size)


def test_log_law_recovers_parameters_within_a_few_se():
    n, h = log_series(seed=11)
    fit = fit_log_law(n, h)
    assert fit.law == "log" and fit.n_used == 1000
    assert abs(fit.A - A_TRUE) < 4 * fit.se_A
    assert abs(fit.B - B_TRUE) < 4 * fit.se_B
    # se_B for white noise: sigma / sqrt(sum (ln n - mean)^2) ~ 3.2e-7 here.
    assert 2.5e-7 < fit.se_B < 4.0e-7
    assert fit.r2 > 0.99
    np.testing.assert_allclose(fit.residuals, h - fit.predict(n), atol=1e-18)


def test_log_law_matches_statsmodels_ols_and_hac():
    n, h = log_series(n_cycles=300, seed=5)
    fit = fit_log_law(n, h, hac_lags=4)
    ref = sm.OLS(h, sm.add_constant(np.log(n))).fit()
    np.testing.assert_allclose([fit.A, fit.B], ref.params, rtol=1e-10)
    np.testing.assert_allclose([fit.se_A, fit.se_B], ref.bse, rtol=1e-8)
    hac = np.sqrt(np.diag(cov_hac(ref, nlags=4, use_correction=True)))
    np.testing.assert_allclose([fit.se_A_hac, fit.se_B_hac], hac, rtol=1e-8)
    # Gaussian AIC (statsmodels counts p coefficients, not the variance: +2).
    assert fit.aic == pytest.approx(ref.aic + 2.0, rel=1e-10)


def test_default_hac_lags_rule():
    assert default_hac_lags(1000) == 6  # floor(4 * 10^(2/9)) = floor(6.67)
    assert default_hac_lags(100) == 4
    assert default_hac_lags(50) == 3
    n, h = log_series()
    assert fit_log_law(n, h).hac_lags == 6
    assert fit_log_law(n, h, n_max=100).hac_lags == 4


def test_early_transient_is_excluded_by_n_min():
    n, h = log_series(seed=2)
    h = h + 3e-4 * np.exp(-n / 8.0)  # compaction transient in the first tens of cycles
    biased = fit_log_law(n, h)
    assert abs(biased.B - B_TRUE) > 5 * biased.se_B
    clean = fit_log_law(n, h, n_min=100)
    assert clean.n_used == 901
    assert abs(clean.B - B_TRUE) < 4 * clean.se_B
    assert abs(clean.A - A_TRUE) < 4 * clean.se_A


def test_window_n_max():
    n, h = log_series()
    fit = fit_log_law(n, h, n_min=10, n_max=200)
    assert fit.n_used == 191
    assert fit.n[0] == 10 and fit.n[-1] == 200


def test_hac_se_larger_than_classical_and_covers_under_ar1_noise():
    n = np.arange(1, 401, dtype=float)
    covered_classical = covered_hac = 0
    ratio = []
    reps = 400
    for seed in range(reps):
        rng = np.random.default_rng(1000 + seed)
        noise = lfilter([1.0], [1.0, -0.5], rng.normal(0.0, SIGMA, n.size))
        fit = fit_log_law(n, A_TRUE + B_TRUE * np.log(n) + noise)
        covered_classical += abs(fit.B - B_TRUE) < 1.96 * fit.se_B
        covered_hac += abs(fit.B - B_TRUE) < 1.96 * fit.se_B_hac
        ratio.append(fit.se_B_hac / fit.se_B)
    # AR(1) with phi = 0.5: long-run variance 9x the marginal one; classical se too small.
    assert np.mean(ratio) > 1.25
    assert covered_classical / reps < 0.82
    assert 0.82 < covered_hac / reps < 0.98
    assert covered_hac - covered_classical > 0.08 * reps


def test_power_law_recovers_its_parameters_and_wins_aic():
    rng = np.random.default_rng(4)
    n = np.arange(1, 801, dtype=float)
    h = 3e-4 * n**0.3 + rng.normal(0.0, SIGMA, n.size)
    fit = fit_power_law(n, h)
    assert fit.law == "power"
    assert abs(fit.a - 3e-4) < 4 * fit.se_a
    assert abs(fit.b - 0.3) < 4 * fit.se_b
    ranked = compare_laws(n, h)
    assert [f.law for f in ranked][0] == "power"
    assert ranked[1].aic - ranked[0].aic > 10


def test_power_law_with_offset_recovers_its_parameters():
    rng = np.random.default_rng(8)
    n = np.arange(1, 1001, dtype=float)
    h = 5e-4 + 2e-4 * n**0.25 + rng.normal(0.0, SIGMA / 2, n.size)
    fit = fit_power_law(n, h, offset=True)
    assert fit.law == "power_offset" and fit.names == ("a", "b", "c")
    for name, true in (("a", 5e-4), ("b", 2e-4), ("c", 0.25)):
        assert abs(getattr(fit, name) - true) < 4 * getattr(fit, "se_" + name)


def test_shenton_recovers_its_parameters_and_wins_aic():
    rng = np.random.default_rng(6)
    n = np.arange(1, 1001, dtype=float)
    h = 4e-4 * n**0.2 + 1e-6 * n + rng.normal(0.0, SIGMA, n.size)
    fit = fit_shenton(n, h)
    assert abs(fit.K1 - 4e-4) < 4 * fit.se_K1
    assert abs(fit.K2 - 1e-6) < 4 * fit.se_K2
    ranked = compare_laws(n, h)
    assert ranked[0].law == "shenton"
    assert ranked[1].aic - ranked[0].aic > 10


def test_aic_picks_the_log_law_on_log_data():
    n, h = log_series(seed=9)
    ranked = compare_laws(n, h, laws=("shenton", "power", "log"))
    assert [f.law for f in ranked][0] == "log"
    assert all(ranked[k].aic <= ranked[k + 1].aic for k in range(2))


def test_unknown_attribute_still_raises():
    n, h = log_series()
    with pytest.raises(AttributeError):
        _ = fit_log_law(n, h).K1


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n=np.arange(0, 10.0), h=np.ones(10), n_min=0), "must be > 0"),
        (dict(n=np.arange(1, 11.0), h=np.ones(9)), "mismatched lengths"),
        (dict(n=np.arange(1, 11.0), h=np.r_[np.ones(9), np.nan]), "non-finite"),
        (dict(n=np.arange(1, 11.0), h=np.ones(10), n_min=9), "need at least 3 points"),
        (dict(n=np.arange(1, 11.0), h=np.ones(10), n_min=5, n_max=2), "n_max must be"),
        (dict(n=np.arange(1, 11.0), h=np.ones(10), hac_lags=-1), "hac_lags must be"),
        (dict(n=np.arange(1, 11.0), h=np.ones(10), hac_lags=10), "hac_lags must be <"),
    ],
)
def test_log_law_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        fit_log_law(**kwargs)


def test_compare_laws_unknown_law():
    n, h = log_series()
    with pytest.raises(ValueError, match="unknown law 'cubic'"):
        compare_laws(n, h, laws=("log", "cubic"))
