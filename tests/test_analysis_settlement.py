"""Settlement laws and the settlement-speed transition (analysis.settlement)."""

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
    fit_step,
    fit_transition,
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


# --- transition ---------------------------------------------------------------------------


def hinge_data(seed, n_runs=40, c=1.4, noise=0.02):
    rng = np.random.default_rng(seed)
    acc = rng.uniform(0.5, 2.5, n_runs)
    B = 0.1 + np.where(acc < c, 0.05, 0.5) * (acc - c) + rng.normal(0.0, noise, n_runs)
    return acc, B


def test_transition_recovers_breakpoint_within_its_uncertainty():
    acc, B = hinge_data(seed=21)
    fit = fit_transition(acc, B)
    lo, hi = fit.breakpoint_interval
    assert lo < 1.4 < hi
    assert abs(fit.breakpoint - 1.4) < 3 * fit.breakpoint_se
    assert 0.005 < fit.breakpoint_se < 0.2
    assert not fit.interval_at_bound
    assert abs(fit.slope_below - 0.05) < 4 * fit.se_slope_below
    assert abs(fit.slope_above - 0.5) < 4 * fit.se_slope_above
    assert abs(fit.value - 0.1) < 0.03
    np.testing.assert_allclose(fit.predict(acc), fit.fitted, atol=1e-14)
    assert fit.profile_lr.min() == 0.0


def test_transition_interval_coverage():
    reps = 120
    intervals = [fit_transition(*hinge_data(seed=500 + k)).breakpoint_interval for k in range(reps)]
    covered = sum(lo < 1.4 < hi for lo, hi in intervals)
    # Nominal 95 %; the profile interval of a breakpoint is approximate in small samples.
    assert 0.85 * reps < covered < reps


def test_transition_weights():
    rng = np.random.default_rng(3)
    acc = np.linspace(0.5, 2.5, 30)
    se = np.where(acc > 1.8, 0.08, 0.01)
    B = 0.1 + np.where(acc < 1.4, 0.05, 0.5) * (acc - 1.4) + rng.normal(0.0, se)
    by_se = fit_transition(acc, B, se_B=se)
    by_w = fit_transition(acc, B, weights=1.0 / se**2)
    scaled = fit_transition(acc, B, weights=7.0 / se**2)  # weights are relative
    assert by_se.breakpoint == pytest.approx(by_w.breakpoint, abs=1e-9)
    assert scaled.breakpoint == pytest.approx(by_w.breakpoint, abs=1e-9)
    assert scaled.breakpoint_se == pytest.approx(by_w.breakpoint_se, rel=1e-6)
    assert abs(by_se.breakpoint - 1.4) < 3 * by_se.breakpoint_se
    # The weighted optimum minimises the weighted RSS over the profile.
    assert by_se.wrss <= np.sum((B - fit_transition(acc, B).fitted) ** 2 / se**2) + 1e-12


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(acc=[1.0, 2.0, 3.0], B=[1.0, 2.0, 3.0]), "at least 4"),
        (dict(acc=[1.0, 1.0, 2.0, 2.0, 3.0], B=[1.0, 2.0, 3.0, 4.0, 5.0]), "4 distinct"),
        (dict(acc=[1.0, 2.0, 3.0, 4.0], B=[1.0, 2.0, 3.0, 4.0, 5.0]), "mismatched lengths"),
        (dict(acc=[1.0, 2.0, 3.0, 4.0], B=[1.0, 2.0, 3.0, 4.0], weights=[1, 1, 0, 1]), "> 0"),
        (
            dict(acc=[1.0, 2.0, 3.0, 4.0], B=[1.0, 2.0, 3.0, 4.0], weights=[1] * 4, se_B=[1] * 4),
            "at most one",
        ),
        (dict(acc=[1.0, 2.0, 3.0, 4.0], B=[1.0, 2.0, 3.0, 4.0], level=1.0), "level must lie"),
    ],
)
def test_transition_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        fit_transition(**kwargs)


# ---- the step between two levels -------------------------------------------------------


def step_data(seed, n_runs=40, c=2.4, low=0.2, high=4.0, noise=0.5):
    rng = np.random.default_rng(seed)
    acc = rng.uniform(0.5, 5.0, n_runs)
    return acc, np.where(acc < c, low, high) + rng.normal(0.0, noise, n_runs)


def brute_force_split(acc, B, w, min_side=2):
    """Weighted RSS of every threshold between distinct accelerations (no cumulative sums)."""
    best = (np.inf, None)
    a = np.unique(acc)
    for lo, hi in zip(a[:-1], a[1:]):
        below = acc <= lo
        if below.sum() < min_side or (~below).sum() < min_side:
            continue
        rss = 0.0
        for side in (below, ~below):
            m = np.sum(w[side] * B[side]) / np.sum(w[side])
            rss += np.sum(w[side] * (B[side] - m) ** 2)
        best = min(best, (rss, (lo, hi)))
    return best


def test_step_recovers_threshold_and_levels():
    acc, B = step_data(seed=4)
    fit = fit_step(acc, B)
    assert fit.gap[0] < 2.4 <= fit.gap[1] + 0.15  # the split sits at the true step
    assert fit.gap[0] <= fit.threshold <= fit.gap[1]
    lo, hi = fit.threshold_interval
    assert lo <= 2.4 <= hi and hi - lo < 1.0
    assert abs(fit.level_below - 0.2) < 4 * fit.se_below
    assert abs(fit.level_above - 4.0) < 4 * fit.se_above
    assert fit.n_below + fit.n_above == 40 and fit.n_below == np.sum(acc < fit.threshold)
    assert fit.r2 > 0.9 and fit.n_boot == 2000
    np.testing.assert_allclose(fit.predict(acc), fit.fitted)
    np.testing.assert_allclose(fit.residuals, B - fit.fitted)


def test_step_interval_coverage():
    reps = 120
    intervals = [fit_step(*step_data(seed=500 + k)).threshold_interval for k in range(reps)]
    covered = sum(lo <= 2.4 <= hi for lo, hi in intervals)
    # Nominal 95 %; a change point's percentile bootstrap runs a little narrow (87 % here).
    assert 0.80 * reps < covered < 0.99 * reps


def test_step_bootstrap_is_its_resamples_fitted_one_by_one():
    """The resamples are split all at once; each gives the threshold that a fit of that
    resample alone gives, so the interval is their quantiles, to the bit."""
    acc, B = step_data(seed=3)
    acc = np.round(acc, 1)  # ties: some resamples have few distinct accelerations
    w = np.random.default_rng(4).uniform(0.5, 2.0, acc.size)
    fit = fit_step(acc, B, weights=w, n_boot=400, seed=5, min_side=3)
    rng = np.random.default_rng(5)
    thresholds = []
    for _ in range(400):
        idx = rng.integers(0, acc.size, acc.size)
        try:
            thresholds.append(fit_step(acc[idx], B[idx], weights=w[idx], n_boot=0,
                                       min_side=3).threshold)
        except ValueError:  # no split of this resample
            pass
    assert fit.n_boot == len(thresholds)
    assert fit.threshold_interval == tuple(np.quantile(thresholds, [0.025, 0.975]))


def test_step_bootstrap_blocks_change_nothing(monkeypatch):
    """The resamples are drawn and split in blocks of rows (memory bounded for many
    runs); blocks of one, three and 499 of the 500 rows give the same interval to the bit."""
    import analysis.settlement as settlement
    acc, B = step_data(seed=6)
    whole = fit_step(acc, B, n_boot=500, seed=2)
    for rows in (1, 3, 499):
        monkeypatch.setattr(settlement, "_BOOT_BLOCK", rows * acc.size)
        fit = fit_step(acc, B, n_boot=500, seed=2)
        assert (fit.threshold_interval, fit.n_boot) == (whole.threshold_interval, whole.n_boot)


def test_step_is_the_least_squares_split():
    rng = np.random.default_rng(8)
    for _ in range(20):
        acc = np.round(rng.uniform(0.0, 4.0, 25), 1)  # ties: splits only between values
        B = rng.normal(0.0, 1.0, 25) + (acc > rng.uniform(1, 3))
        w = rng.uniform(0.5, 2.0, 25)
        fit = fit_step(acc, B, weights=w, n_boot=0)
        rss, gap = brute_force_split(acc, B, w)
        assert fit.wrss == pytest.approx(rss, rel=1e-9, abs=1e-12)
        assert fit.gap == gap
        assert np.isnan(fit.threshold_interval[0]) and fit.n_boot == 0


def test_step_exact_data_and_weights():
    acc = np.array([0.5, 1.0, 1.5, 2.0, 3.0, 3.5, 4.0])
    B = np.where(acc < 2.5, 1.0, 5.0)
    fit = fit_step(acc, B, n_boot=200)
    assert fit.gap == (2.0, 3.0) and fit.threshold == 2.5
    assert fit.level_below == 1.0 and fit.level_above == 5.0
    assert fit.wrss == 0.0 and fit.r2 == 1.0
    # a resample's step lies between its highest run below and lowest above, (0.5 + 3) / 2
    # to (2 + 4) / 2, but for the few resamples of one level only (any split fits them:
    # the first is taken), within the lows (from 0.75) or the highs (up to 3.75)
    lo, hi = fit.threshold_interval
    assert 0.75 <= lo <= 2.5 <= hi <= 3.75
    # integer weights act as repeated runs; se_B is the shorthand for 1 / se^2
    noisy = B + np.array([0.1, -0.2, 0.05, 0.3, -0.1, 0.2, -0.3])
    k = np.array([1, 2, 1, 3, 1, 2, 1])
    by_w = fit_step(acc, noisy, weights=k, n_boot=0)
    by_rep = fit_step(np.repeat(acc, k), np.repeat(noisy, k), n_boot=0)
    assert by_w.threshold == by_rep.threshold
    assert by_w.level_below == pytest.approx(by_rep.level_below)
    assert by_w.level_above == pytest.approx(by_rep.level_above)
    by_se = fit_step(acc, noisy, se_B=1.0 / np.sqrt(k), n_boot=0)
    assert by_se.level_below == pytest.approx(by_w.level_below)
    # reproducible bootstrap
    a, b = step_data(seed=2)
    assert fit_step(a, b, seed=3).threshold_interval == fit_step(a, b, seed=3).threshold_interval


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(acc=[1.0, 2.0, 3.0], B=[1.0, 2.0, 3.0]), "no split"),
        (dict(acc=[1.0, 1.0, 1.0, 2.0], B=[1.0, 2.0, 3.0, 4.0]), "no split"),
        (dict(acc=[1.0, 2.0, 3.0, 4.0], B=[1.0, 2.0, 3.0]), "mismatched lengths"),
        (dict(acc=[1.0, 2.0, np.nan, 4.0], B=[1.0, 2.0, 3.0, 4.0]), "finite"),
        (dict(acc=[1.0, 2.0, 3.0, 4.0], B=[1.0, 2.0, 3.0, 4.0], n_boot=-1), "n_boot"),
        (dict(acc=[1.0, 2.0, 3.0, 4.0], B=[1.0, 2.0, 3.0, 4.0], min_side=0), "min_side"),
        (dict(acc=[1.0, 2.0, 3.0, 4.0], B=[1.0, 2.0, 3.0, 4.0], weights=[1, 1, -1, 1]), "> 0"),
    ],
)
def test_step_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        fit_step(**kwargs)
