"""Granger causality measure (analysis.causality, paper autoreg_1 .. autoreg_3)."""

import numpy as np
import pytest
import statsmodels.api as sm
from scipy import stats
from statsmodels.tsa.stattools import grangercausalitytests

from analysis.causality import granger, min_length

COUPLING = -2.0e-6  # m of settlement per permanent contact (fewer contacts, more settlement)


def simulate_var(n_cycles, b=0.0, seed=0, c=0.0):
    """Trended VAR(1): ``h`` with an ``alpha + beta ln i`` trend, ``z`` with ``chi + gamma i``.

    ``z(i) = 50 - 0.02 i + 0.9 z(i-1) + c h(i-1) + e_z`` (contacts, ~500 falling to ~300);
    ``h(i) = 1e-4 + 2e-5 ln i + 0.5 h(i-1) + b z(i-1) + e_h`` (m). ``b != 0``: z causes h.
    """
    rng = np.random.default_rng(seed)
    e_h = rng.normal(0.0, 1e-5, n_cycles)
    e_z = rng.normal(0.0, 2.0, n_cycles)
    h = np.empty(n_cycles)
    z = np.empty(n_cycles)
    h_prev, z_prev = 0.0, 500.0
    for k in range(n_cycles):
        i = k + 1
        z[k] = 50.0 - 0.02 * i + 0.9 * z_prev + c * h_prev + e_z[k]
        h[k] = 1e-4 + 2e-5 * np.log(i) + 0.5 * h_prev + b * z_prev + e_h[k]
        h_prev, z_prev = h[k], z[k]
    return h, z


def lag_columns(x, lags):
    n = x.size
    return np.column_stack([x[lags - k : n - k] for k in range(1, lags + 1)])


def statsmodels_residuals(h, z, lags, restricted_trends="both", first_cycle=1):
    """Independent OLS fits (statsmodels) of the h and z equations on rows i = l+1 .. N."""
    i = np.arange(lags + 1, h.size + 1, dtype=float) + first_cycle - 1
    hl, zl = lag_columns(h, lags), lag_columns(z, lags)
    y_h, y_z = h[lags:], z[lags:]
    trend = np.column_stack((np.log(i), i))
    unres = sm.add_constant(np.column_stack((trend, hl, zl)))
    h_trend = trend if restricted_trends == "both" else trend[:, :1]
    z_trend = trend if restricted_trends == "both" else trend[:, 1:]
    res_h = sm.OLS(y_h, sm.add_constant(np.column_stack((h_trend, hl)))).fit().resid
    res_z = sm.OLS(y_z, sm.add_constant(np.column_stack((z_trend, zl)))).fit().resid
    eps_h = sm.OLS(y_h, unres).fit().resid
    eps_z = sm.OLS(y_z, unres).fit().resid
    return np.column_stack((res_h, res_z)), np.column_stack((eps_h, eps_z))


@pytest.fixture(scope="module")
def coupled():
    return simulate_var(1000, b=COUPLING, seed=1)


@pytest.mark.parametrize("reading, df", [("joint", 20), ("directional", 10)])
def test_strong_causality_is_found(coupled, reading, df):
    h, z = coupled
    res = granger(h, z, lags=10, reading=reading)
    assert res.reading == reading and res.df == df
    assert res.reject
    assert res.F > 8 * res.critical
    assert res.p_value < 1e-30
    assert res.nobs == 990 and res.factor == 1000 - 2 * 10 - 2
    assert reading in res.summary() and "reject" in res.summary()


def test_paper_critical_value():
    # chi2_0.99(2l) with l = N/100 = 10: 37.57 (the paper quotes 37.52).
    h, z = simulate_var(1000, seed=2)
    res = granger(h, z, lags=10)
    assert res.critical == pytest.approx(37.566, abs=1e-3)
    assert granger(h, z, lags=10, reading="directional").critical == pytest.approx(23.209, abs=1e-3)


@pytest.mark.parametrize("restricted_trends", ["both", "own"])
def test_directional_matches_statsmodels_ols(restricted_trends):
    h, z = simulate_var(400, b=COUPLING / 4, seed=3)
    lags = 4
    res = granger(h, z, lags, reading="directional", restricted_trends=restricted_trends)
    e, eps = statsmodels_residuals(h, z, lags, restricted_trends)
    var_e, var_eps = np.mean(e[:, 0] ** 2), np.mean(eps[:, 0] ** 2)
    assert res.sigma_restricted == pytest.approx(var_e, rel=1e-10)
    assert res.sigma_unrestricted == pytest.approx(var_eps, rel=1e-10)
    np.testing.assert_allclose(res.residuals_unrestricted[:, 0], eps[:, 0], atol=1e-10 * h.std())
    expected_F = (400 - 2 * lags - 2) * np.log(var_e / var_eps)
    assert res.F == pytest.approx(expected_F, rel=1e-8)
    assert res.p_value == pytest.approx(stats.chi2.sf(expected_F, lags), rel=1e-6)


@pytest.mark.parametrize("restricted_trends", ["both", "own"])
def test_joint_matches_statsmodels_ols(restricted_trends):
    h, z = simulate_var(400, b=COUPLING / 4, seed=4)
    lags = 4
    res = granger(h, z, lags, reading="joint", restricted_trends=restricted_trends)
    e, eps = statsmodels_residuals(h, z, lags, restricted_trends)
    det_e = np.linalg.det(e.T @ e / e.shape[0])
    det_eps = np.linalg.det(eps.T @ eps / eps.shape[0])
    assert res.sigma_restricted == pytest.approx(det_e, rel=1e-9)
    assert res.sigma_unrestricted == pytest.approx(det_eps, rel=1e-9)
    assert res.F == pytest.approx((400 - 2 * lags - 2) * np.log(det_e / det_eps), rel=1e-8)


def test_first_cycle_shifts_the_trends():
    h, z = simulate_var(400, b=COUPLING / 4, seed=7)
    lags = 4
    res = granger(h[50:], z[50:], lags, reading="directional", first_cycle=51,
                  restricted_trends="both")
    e, eps = statsmodels_residuals(h[50:], z[50:], lags, first_cycle=51)
    assert res.cycles[0] == 51 + lags
    assert res.sigma_restricted == pytest.approx(np.mean(e[:, 0] ** 2), rel=1e-10)
    assert res.sigma_unrestricted == pytest.approx(np.mean(eps[:, 0] ** 2), rel=1e-10)
    assert res.F != pytest.approx(granger(h[50:], z[50:], lags, reading="directional",
                                          restricted_trends="both").F, rel=1e-6)


def test_without_trends_equals_statsmodels_granger_lr_test():
    h, z = simulate_var(300, b=COUPLING / 4, seed=5)
    lags = 3
    res = granger(h, z, lags, reading="directional", trends=False, factor="nobs")
    lr_stat, lr_p, lr_df = grangercausalitytests(np.column_stack((h, z)), [lags])[lags][0]["lrtest"]
    assert res.F == pytest.approx(lr_stat, rel=1e-8)
    assert res.df == lr_df
    assert res.p_value == pytest.approx(lr_p, rel=1e-6)


def test_factor_options_and_shared_rows():
    h, z = simulate_var(500, b=COUPLING, seed=6)
    paper = granger(h, z, 5, burn_in=3)
    assert paper.factor == 500 - 2 * 5 - 2 and paper.nobs == 500 - 5 - 3
    assert paper.cycles[0] == 5 + 1 + 3 and paper.cycles[-1] == 500
    assert paper.residuals_restricted.shape == paper.residuals_unrestricted.shape == (492, 2)
    by_nobs = granger(h, z, 5, burn_in=3, factor="nobs")
    assert by_nobs.factor == 492
    assert by_nobs.F == pytest.approx(paper.F * 492 / 488, rel=1e-12)
    given = granger(h, z, 5, burn_in=3, factor=100.0)
    assert given.F == pytest.approx(paper.F / 488 * 100.0, rel=1e-12)


def test_rls_posterior_errors_close_to_ols_under_strong_causality(coupled):
    h, z = coupled
    # A variance (directional) or a product of two (joint): a-posteriori errors run ~8 %
    # below the OLS residuals per equation here, while the coefficients are learnt.
    for reading, tol in (("joint", 0.2), ("directional", 0.1)):
        ols = granger(h, z, 10, reading=reading, burn_in=30)
        rec = granger(h, z, 10, reading=reading, method="rls", errors="a_posteriori", burn_in=30)
        assert rec.reject and rec.errors == "a_posteriori" and ols.errors is None
        assert abs(rec.F - ols.F) < 0.2 * ols.F
        assert rec.sigma_unrestricted == pytest.approx(ols.sigma_unrestricted, rel=tol)
        assert rec.sigma_restricted == pytest.approx(ols.sigma_restricted, rel=tol)


def test_rls_error_sequences_bias_the_measure_as_predicted():
    # Null case: the bigger model's a-posteriori errors are smaller while it learns, by
    # ~ factor * df * H / nobs in F with H = sum 1/n over the compared steps.
    lags, burn_in, n_cycles = 10, 30, 1000
    bias_post, bias_prior = [], []
    for seed in range(6):
        h, z = simulate_var(n_cycles, seed=40 + seed)
        ols = granger(h, z, lags, burn_in=burn_in)
        post = granger(h, z, lags, method="rls", errors="a_posteriori", burn_in=burn_in)
        prior = granger(h, z, lags, method="rls", errors="a_priori", burn_in=burn_in)
        bias_post.append(post.F - ols.F)
        bias_prior.append(prior.F - ols.F)
    steps = np.arange(burn_in + 1, n_cycles - lags + 1)
    predicted = ols.factor * ols.df * np.sum(1.0 / steps) / ols.nobs
    assert np.mean(bias_post) == pytest.approx(predicted, rel=0.3)
    assert np.mean(bias_prior) < -0.5 * predicted


def test_paper_identity_initial_matrix_fakes_causality():
    # Q0 = I with h in metres is a strong ridge on the h-lag coefficients: the restricted
    # model, which leans on them, is crippled, and F "finds" causality that is not there.
    h, z = simulate_var(1000, seed=1)
    kw = dict(reading="directional", restricted_trends="both")
    ols = granger(h, z, 10, **kw)
    scaled = granger(h, z, 10, method="rls", errors="a_posteriori", burn_in=30, **kw)
    paper = granger(h, z, 10, method="rls", errors="a_posteriori", burn_in=30, delta=1.0, **kw)
    assert not ols.reject
    assert paper.reject and paper.F > 5 * scaled.F and paper.F > 10 * ols.F


def test_burn_in_removes_the_a_priori_start_up_transient(coupled):
    h, z = coupled
    ols = granger(h, z, 10, reading="directional")
    raw = granger(h, z, 10, reading="directional", method="rls", burn_in=0)
    burnt = granger(h, z, 10, reading="directional", method="rls", burn_in=100)
    assert abs(burnt.F - ols.F) < 0.5 * abs(raw.F - ols.F)


def test_rls_forgetting_factor_is_used(coupled):
    h, z = coupled
    one = granger(h, z, 5, method="rls", burn_in=50)
    forget = granger(h, z, 5, method="rls", burn_in=50, lam=0.98)
    assert forget.F != pytest.approx(one.F, rel=1e-3)


def null_rejection_rates(reps, n_cycles, lags, alpha, seed0, restricted_trends="both"):
    hits = {"joint": 0, "directional": 0}
    for k in range(reps):
        h, z = simulate_var(n_cycles, seed=seed0 + k)
        for reading in hits:
            res = granger(
                h, z, lags, reading=reading, alpha=alpha, restricted_trends=restricted_trends
            )
            hits[reading] += res.reject
    return {key: value / reps for key, value in hits.items()}


def test_null_rejection_rate_fast():
    rates = null_rejection_rates(reps=300, n_cycles=300, lags=3, alpha=0.05, seed0=10_000)
    for rate in rates.values():
        assert 0.02 < rate < 0.10


def test_own_trend_restricted_model_over_rejects():
    # The paper's literal autoreg_2 also restricts the other series' trend, one restriction
    # per equation more than df counts.
    own = null_rejection_rates(reps=300, n_cycles=300, lags=3, alpha=0.05, seed0=20_000,
                               restricted_trends="own")
    both = null_rejection_rates(reps=300, n_cycles=300, lags=3, alpha=0.05, seed0=20_000)
    assert own["joint"] > both["joint"] + 0.03


@pytest.mark.slow
def test_null_rejection_rate_at_one_percent_monte_carlo():
    rates = null_rejection_rates(reps=2000, n_cycles=1000, lags=10, alpha=0.01, seed0=50_000)
    # Binomial sd at 1 % over 2000 replicates: 0.22 %.
    for rate in rates.values():
        assert 0.004 < rate < 0.02


@pytest.mark.parametrize(
    "args, kwargs, match",
    [
        ((np.ones(20), np.ones(20), 10), {},
         "series too short for the joint reading with lags=10.*need at least 35"),
        ((np.ones(34), np.ones(34), 10), {}, "need at least 35"),
        ((np.ones(33), np.ones(33), 10), {"reading": "directional"}, "need at least 34"),
        ((np.ones(50), np.ones(49), 2), {}, "mismatched lengths"),
        ((np.r_[np.ones(49), np.nan], np.ones(50), 2), {}, "h holds 1 non-finite"),
        ((np.ones(50), np.r_[np.inf, np.ones(49)], 2), {}, "z holds 1 non-finite"),
        ((np.ones(50), np.ones(50), 0), {}, "lags must be an integer >= 1"),
        ((np.ones(50), np.ones(50), 2.5), {}, "lags must be an integer >= 1"),
        ((np.ones(50), np.ones(50), 2), {"alpha": 0.0}, "alpha must lie strictly inside"),
        ((np.ones(50), np.ones(50), 2), {"alpha": 1.5}, "alpha must lie strictly inside"),
        ((np.ones(50), np.ones(50), 2), {"reading": "forward"}, "unknown reading 'forward'"),
        ((np.ones(50), np.ones(50), 2), {"method": "ml"}, "unknown method 'ml'"),
        ((np.ones(50), np.ones(50), 2), {"errors": "post"}, "unknown errors 'post'"),
        ((np.ones(50), np.ones(50), 2), {"factor": "n"}, "unknown factor 'n'"),
        ((np.ones(50), np.ones(50), 2), {"factor": -3.0}, "factor must be a positive"),
        ((np.ones(50), np.ones(50), 2), {"burn_in": -1}, "burn_in must be an integer >= 0"),
        ((np.ones(50), np.ones(50), 2), {"restricted_trends": "x"}, "unknown restricted_trends"),
        ((np.ones(50), np.ones(50), 2), {"first_cycle": 0}, "first_cycle must be an integer >= 1"),
        ((np.ones(50), np.ones(50), 2), {"trends": "yes"}, "trends must be True or False"),
    ],
)
def test_bad_input_raises(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        granger(*args, **kwargs)


def test_min_length_counts_burn_in_trends_and_reading():
    # Joint: nobs >= (2l + 3) + 2; directional: nobs >= (2l + 3) + 1 (docs/analysis.md).
    assert min_length(10) == min_length(10, reading="joint") == 35
    assert min_length(10, reading="directional") == 34
    assert min_length(1) == 8 and min_length(1, reading="directional") == 7
    assert min_length(10, burn_in=5) == 40
    assert min_length(10, trends=False) == 33
    assert min_length(10, trends=False, reading="directional") == 32
    h, z = simulate_var(35, seed=0)
    assert granger(h, z, 10).nobs == 25
    with pytest.raises(ValueError, match="unknown reading"):
        min_length(2, reading="both")


@pytest.mark.parametrize("trends", [True, False])
@pytest.mark.parametrize("reading", ["joint", "directional"])
@pytest.mark.parametrize("lags", range(1, 13))
def test_granger_runs_at_min_length_and_refuses_one_fewer(lags, reading, trends):
    """At the bound the measure is defined on random series (for both estimators); one
    cycle fewer is refused with a message naming the minimum."""
    need = min_length(lags, trends=trends, reading=reading)
    rng = np.random.default_rng(1000 * lags + 10 * trends + (reading == "joint"))
    for _ in range(3):
        h, z = rng.normal(size=(2, need))
        for method in ("ols", "rls"):
            res = granger(h, z, lags, reading=reading, trends=trends, method=method)
            assert np.isfinite(res.F) and res.sigma_unrestricted > 0 and res.sigma_restricted > 0
    with pytest.raises(ValueError, match=rf"need at least {need} cycles .*got N={need - 1}"):
        granger(h[:-1], z[:-1], lags, reading=reading, trends=trends)


def test_collinear_residuals_are_refused_by_rank():
    """Two series whose residuals are collinear (z a multiple of h plus its own trend) give
    a joint covariance of rank 1: refused, whatever the determinant's rounding prints."""
    h, _ = simulate_var(60, seed=3)
    i = np.arange(1, 61, dtype=float)
    z = 1e5 * h + 3.0 * i + 7.0
    with pytest.raises(ValueError, match="zero or singular"):
        granger(h, z, 2, reading="joint", restricted_trends="both")
    assert np.isfinite(granger(h, z, 2, reading="directional").F)


def test_constant_series_is_rejected_clearly():
    with pytest.raises(ValueError, match="residual .*variance is zero"):
        granger(np.ones(50), np.ones(50), 2)
