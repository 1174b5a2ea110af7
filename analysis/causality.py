"""Granger causality of permanent-contact loss on settlement (paper, section 3).

Series: the per-cycle settlement ``h(i)`` and permanent-contact count ``z(i)``, cycles
``i = 1 .. N``. The unrestricted model (``autoreg_1``) and the restricted model
(``autoreg_2``) with ``l`` lags are

    autoreg_1:  h(i) = 1, ln i, i  + sum_k a_k h(i-k) + sum_k b_k z(i-k) + eps_h(i)
                z(i) = 1, ln i, i  + sum_k c_k h(i-k) + sum_k d_k z(i-k) + eps_z(i)
    autoreg_2:  h(i) = 1, ln i [, i]   + sum_k a_k h(i-k)                + e_h(i)
                z(i) = 1, [ln i,] i    + sum_k d_k z(i-k)                + e_z(i)

("1, ln i, i" stands for a linear combination of those trend columns; the bracketed column
is there only with ``restricted_trends="both"``, see below). The causality
measure (``autoreg_3``) is ``F = (N - 2l - 2) ln(Sigma_e / Sigma_eps)``, compared with a
chi-square quantile at risk ``alpha``.

Readings (``reading=``):

* ``"joint"``: the paper's measure over both equations. ``Sigma`` is the determinant of the
  2x2 residual covariance of (h, z); the models differ by the ``b`` and ``c`` coefficients,
  so ``df = 2l`` (the paper's ``chi^2(2l)``). It rejects when either series helps predict the
  other: it is a test of "no feedback either way", not of ``z -> h`` alone.
* ``"directional"``: ``z -> h`` alone, the paper's stated ``H0: b_1 = .. = b_l = 0``.
  ``Sigma`` is the residual variance of the ``h`` equation only, ``df = l``.

Choices (see ``docs/analysis.md``):

* The paper's regressor vector for ``autoreg_1``, ``x = [1, ln i, h lags, 1, i, z lags]``,
  holds the constant twice (perfectly collinear). Each unrestricted equation here carries
  one constant and both trends, ``[1, ln i, i, h lags, z lags]``.
* By default (``restricted_trends="own"``) the restricted equations are the paper's
  literal ``autoreg_2`` (``h`` with ``1, ln i`` only, ``z`` with ``1, i`` only), so ``F``
  is the paper's measure. Against the unrestricted model that also restricts the other
  series' trend coefficient in each equation, one restriction per equation more than
  ``df`` counts, and the test over-rejects under ``H0`` (1.1-3.5 % at ``alpha = 1 %`` in
  ``docs/analysis.md``'s Monte Carlo, the joint reading worst). ``"both"`` keeps the
  trend columns ``1, ln i, i`` in the restricted equations too, so the two models differ
  by exactly the lag coefficients that ``df`` counts and the statistic has its stated
  chi-square null distribution: use it for inference beyond reproducing the paper.
* Cycles are counted from 1, so ``ln i`` is never ``ln 0``.
* Residuals are compared on the rows both models share: ``i = l+1 .. N`` (the first ``l``
  rows have no lags), minus the first ``burn_in`` of those.
* Variances are mean squares of the residuals (divided by ``nobs``, no degrees-of-freedom
  correction), as in the Gaussian likelihood-ratio statistic.

:func:`model_estimates` gives both models' one-step estimates of ``h`` and ``z`` (those of
a :class:`GrangerResult`, or a least-squares fit), what the paper's figure ``causality``
shows.
"""

from __future__ import annotations

from dataclasses import dataclass
from numbers import Real

import numpy as np
from scipy import stats

from . import _validate as v
from .rls import rls

__all__ = ["GrangerResult", "granger", "min_length", "design_matrices", "model_estimates"]

READINGS = ("joint", "directional")
METHODS = ("ols", "rls")
ERRORS = ("a_priori", "a_posteriori")
RESTRICTED_TRENDS = ("own", "both")


@dataclass(frozen=True, eq=False)  # holds arrays: compare fields explicitly
class GrangerResult:
    """Outcome of :func:`granger` (paper, ``autoreg_3``).

    Attributes
    ----------
    F : float
        ``factor * ln(sigma_restricted / sigma_unrestricted)``.
    df : int
        Degrees of freedom of the reference chi-square: ``2 l`` (joint) or ``l``
        (directional).
    critical : float
        ``chi2.ppf(1 - alpha, df)``.
    p_value : float
        ``chi2.sf(F, df)``.
    reject : bool
        ``F > critical``: non-causality rejected at risk ``alpha``.
    sigma_restricted, sigma_unrestricted : float
        Directional: mean squares of ``e_h`` and ``eps_h``. Joint: determinants of the 2x2
        mean-square matrices of ``(e_h, e_z)`` and ``(eps_h, eps_z)``.
    nobs : int
        Residual rows compared, ``N - l - burn_in``.
    factor : float
        Multiplier of the log ratio (paper: ``N - 2l - 2``).
    reading : str
        ``"joint"`` or ``"directional"``.
    hypothesis : str
        The null hypothesis tested, in words.
    method, errors : str
        Estimation (``"ols"`` or ``"rls"``) and, for RLS, the error sequence used (``None``
        for OLS).
    lags, burn_in, n_series : int
        ``l``, the dropped start-up rows, and the series length ``N``.
    alpha : float
        Risk level.
    trends : bool
        Whether the trend columns ``ln i`` and ``i`` were included.
    restricted_trends : str
        ``"own"`` or ``"both"`` (see the module docstring).
    cycles : ndarray of int, shape (nobs,)
        Cycle numbers ``i`` of the compared rows (``first_cycle + l + burn_in`` onwards).
    residuals_restricted, residuals_unrestricted : ndarray, shape (nobs, 2)
        Columns ``(h, z)`` of ``e`` and ``eps`` (for the directional reading the ``z`` column
        is still reported but not used).
    """

    F: float
    df: int
    critical: float
    p_value: float
    reject: bool
    sigma_restricted: float
    sigma_unrestricted: float
    nobs: int
    factor: float
    reading: str
    hypothesis: str
    method: str
    errors: str | None
    lags: int
    burn_in: int
    n_series: int
    alpha: float
    trends: bool
    restricted_trends: str
    cycles: np.ndarray
    residuals_restricted: np.ndarray
    residuals_unrestricted: np.ndarray

    def summary(self) -> str:
        """One line stating the reading, the statistic and the decision."""
        verdict = "reject" if self.reject else "do not reject"
        return (
            f"Granger {self.reading} ({self.hypothesis}): F = {self.F:.4g}, "
            f"chi2_{self.df}({1 - self.alpha:g}) = {self.critical:.4g}, p = {self.p_value:.3g}, "
            f"{verdict} at alpha = {self.alpha:g} [{self.method}, l = {self.lags}, "
            f"nobs = {self.nobs}, factor = {self.factor:g}]"
        )


def _n_trend_columns(trends: bool) -> int:
    return 3 if trends else 1


def min_length(lags: int, burn_in: int = 0, trends: bool = True, reading: str = "joint") -> int:
    """Shortest series :func:`granger` accepts for ``reading``.

    The unrestricted model has ``p = 2 l + 3`` coefficients (``2 l + 1`` without trends) and
    is fitted on ``nobs = N - l - burn_in`` rows, so its residuals lie in a space of
    ``nobs - p`` dimensions. The directional reading needs one residual variance, hence one
    residual degree of freedom: ``nobs >= p + 1``. The joint reading needs the 2x2
    covariance of the two equations' residuals to be non-singular, hence two independent
    residual vectors: ``nobs >= p + 2`` (with ``nobs = p + 1`` both residual columns lie on
    the same line and the determinant is zero exactly, whatever rounding prints).

    So ``N >= 3 l + burn_in + 5`` (joint) and ``3 l + burn_in + 4`` (directional) with
    trends, two fewer without: for ``l = 1``, 8 and 7 cycles; for ``l = 10``, 35 and 34.
    """
    reading = v.choice("reading", reading, READINGS)
    residual_dims = 2 if reading == "joint" else 1
    n_unrestricted = _n_trend_columns(trends) + 2 * lags
    return lags + burn_in + n_unrestricted + residual_dims


def _full_rank(res: np.ndarray, y: np.ndarray) -> bool:
    """Whether the residual columns ``res`` (nobs, m) are linearly independent and not zero.

    Each column is measured against the size of the series it belongs to (``y``'s column of
    the same index), so that a residual of rounding size (an exactly predictable series) or
    two collinear residual columns count as rank deficient whatever the units of ``h`` and
    ``z``. A singular value under ``max(shape) * eps`` of the scaled columns is rounding.
    """
    scale = np.sqrt(np.sum(y**2, axis=0))
    scale[scale == 0] = 1.0
    s = np.linalg.svd(res / scale, compute_uv=False)
    tol = max(res.shape) * np.finfo(np.float64).eps
    return bool(s.size == res.shape[1] and s.min() > tol)


def _lagged(x: np.ndarray, lags: int) -> np.ndarray:
    """Columns ``x(i-1) .. x(i-l)`` for rows ``i = l+1 .. N`` (1-based)."""
    n = x.size
    return np.column_stack([x[lags - k : n - k] for k in range(1, lags + 1)])


def design_matrices(
    h: np.ndarray,
    z: np.ndarray,
    lags: int,
    trends: bool = True,
    restricted_trends: str = "own",
    first_cycle: int = 1,
) -> dict[str, np.ndarray]:
    """Regressor matrices of the two models on the shared rows ``i = l+1 .. N``.

    ``h[0]``, ``z[0]`` belong to cycle ``first_cycle`` (default 1); the trend columns use
    the true cycle numbers ``i = first_cycle - 1 + (l+1 .. N)``.

    Returns a dict with ``"unrestricted"`` (both equations), ``"restricted_h"``,
    ``"restricted_z"`` (each of shape (N - l, p)) and ``"cycles"`` (the row numbers ``i``).
    Columns: ``[1, ln i, i, h(i-1..i-l), z(i-1..i-l)]`` for the unrestricted model;
    ``[1, ln i, (i), h lags]`` and ``[1, (ln i), i, z lags]`` for the restricted ones (the
    bracketed column only with ``restricted_trends="both"``, the default); without trends
    only the constant remains of the trend columns.
    """
    n = h.size
    cycles = np.arange(lags + 1, n + 1) + (first_cycle - 1)
    i = cycles.astype(np.float64)
    one, log_i = np.ones_like(i), np.log(i)
    h_lags, z_lags = _lagged(h, lags), _lagged(z, lags)
    if trends:
        all_trends = [one, log_i, i]
        h_trends = all_trends if restricted_trends == "both" else [one, log_i]
        z_trends = all_trends if restricted_trends == "both" else [one, i]
    else:
        all_trends = h_trends = z_trends = [one]
    return {
        "unrestricted": np.column_stack(all_trends + [h_lags, z_lags]),
        "restricted_h": np.column_stack(h_trends + [h_lags]),
        "restricted_z": np.column_stack(z_trends + [z_lags]),
        "cycles": cycles,
    }


def _residuals(X: np.ndarray, y: np.ndarray, method: str, lam, delta, errors, burn_in):
    """Residuals on rows ``burn_in ..`` of the regression of ``y`` (N, m) on ``X``."""
    if method == "ols":
        Xs, ys = X[burn_in:], y[burn_in:]
        # Equilibrate the columns (trend i ~ N, lags of h ~ 1e-3 m) before the SVD solve.
        scale = np.sqrt(np.sum(Xs**2, axis=0))
        scale[scale == 0] = 1.0
        coef, *_ = np.linalg.lstsq(Xs / scale, ys, rcond=None)
        return ys - (Xs / scale) @ coef
    fit = rls(X, y, lam=lam, delta=delta)
    err = fit.err_prior if errors == "a_priori" else fit.err_post
    return err[burn_in:]


def _factor(factor, n: int, lags: int, nobs: int) -> float:
    if isinstance(factor, str):
        v.choice("factor", factor, ("paper", "nobs"))
        return float(n - 2 * lags - 2) if factor == "paper" else float(nobs)
    if isinstance(factor, bool) or not isinstance(factor, Real):
        raise ValueError(f"factor must be 'paper', 'nobs' or a positive number, got {factor!r}")
    return v.positive_number("factor", factor)


def granger(
    h,
    z,
    lags: int,
    reading: str = "joint",
    method: str = "ols",
    lam: float = 1.0,
    delta=None,
    errors: str = "a_priori",
    burn_in: int = 0,
    trends: bool = True,
    alpha: float = 0.01,
    factor="paper",
    restricted_trends: str = "own",
    first_cycle: int = 1,
) -> GrangerResult:
    """Granger causality measure of the paper (``autoreg_1`` .. ``autoreg_3``).

    Parameters
    ----------
    h : array_like, shape (N,)
        Per-cycle settlement ``h(i)``, cycles ``i = 1 .. N`` (any unit).
    z : array_like, shape (N,)
        Per-cycle permanent-contact count ``z(i)``.
    lags : int
        Autoregression order ``l`` >= 1 (the paper uses ``l = N / 100``).
    reading : {"joint", "directional"}, default "joint"
        ``"joint"``: both equations, ``F = factor ln(det Sigma_e / det Sigma_eps)``, ``df =
        2l``. ``"directional"``: ``z -> h`` only, ``F = factor ln(var e_h / var eps_h)``,
        ``df = l``.
    method : {"ols", "rls"}, default "ols"
        Batch least squares on the compared rows, or the recursive least squares of
        :func:`analysis.rls.rls` run over all shared rows.
    lam : float, default 1.0
        RLS forgetting factor (``method="rls"`` only).
    delta : None, float or array_like, default None
        RLS initial matrix (see :func:`analysis.rls.rls`; ``None`` scales it to the data).
    errors : {"a_priori", "a_posteriori"}, default "a_priori"
        RLS error sequence whose mean square is used (``method="rls"`` only). A-priori
        errors start huge (``A_0 = 0``): use ``burn_in``. Neither sequence gives the OLS
        residual variance: while the coefficients are being learnt, the model with more
        coefficients has smaller a-posteriori and larger a-priori errors, so ``F`` is
        biased up (a-posteriori) or down (a-priori) by roughly ``factor * df * H / nobs``
        with ``H = sum 1/n`` over the compared RLS steps ``n`` (counted from 1). OLS is the
        reference for the chi-square test.
    burn_in : int, default 0
        Shared rows dropped from the start before computing the variances (with OLS the
        fit also leaves them out; with RLS the recursion still runs over them).
    trends : bool, default True
        Include the trend columns ``ln i`` (and ``i``); ``False`` keeps only the constant.
    alpha : float, default 0.01
        Risk level in (0, 1).
    factor : "paper", "nobs" or float, default "paper"
        Multiplier of the log ratio: the paper's ``N - 2l - 2`` (``N`` = series length),
        the number of compared rows ``N - l - burn_in``, or a given positive number.
    restricted_trends : {"own", "both"}, default "own"
        Trend columns of the restricted equations: all of ``1, ln i, i`` (only the lag
        coefficients counted by ``df`` differ between the models), or each series' own
        trend as printed in the paper's ``autoreg_2`` (``1, ln i`` for ``h``, ``1, i`` for
        ``z``).
    first_cycle : int, default 1
        Cycle number of ``h[0]`` and ``z[0]`` (>= 1), for series that do not start at cycle
        1; the trends use the true cycle numbers, so ``ln i`` stays defined.

    Returns
    -------
    GrangerResult

    Raises
    ------
    ValueError
        Series of different lengths, non-finite values, series shorter than
        :func:`min_length` for the reading, ``lags < 1``, ``alpha`` outside (0, 1), an unknown
        ``reading``, ``method``, ``errors`` or ``restricted_trends``, or a model whose
        residuals vanish.
    """
    reading = v.choice("reading", reading, READINGS)
    method = v.choice("method", method, METHODS)
    errors = v.choice("errors", errors, ERRORS)
    restricted_trends = v.choice("restricted_trends", restricted_trends, RESTRICTED_TRENDS)
    lags = v.positive_int("lags", lags)
    burn_in = v.nonnegative_int("burn_in", burn_in)
    first_cycle = v.positive_int("first_cycle", first_cycle)
    alpha = v.probability("alpha", alpha)
    if not isinstance(trends, (bool, np.bool_)):
        raise ValueError(f"trends must be True or False, got {trends!r}")
    trends = bool(trends)
    h = v.finite_vector("h", h)
    z = v.finite_vector("z", z)
    n = v.same_length(h=h, z=z)
    need = min_length(lags, burn_in, trends, reading)
    if n < need:
        raise ValueError(
            f"series too short for the {reading} reading with lags={lags}, burn_in={burn_in}"
            f"{'' if trends else ', no trends'}: need at least {need} cycles "
            f"(N >= 3*lags + burn_in + {need - 3 * lags - burn_in}), got N={n}"
        )
    nobs = n - lags - burn_in
    fac = _factor(factor, n, lags, nobs)

    X = design_matrices(h, z, lags, trends, restricted_trends, first_cycle)
    y = np.column_stack((h[lags:], z[lags:]))

    def fit(Xm: np.ndarray, ym: np.ndarray) -> np.ndarray:
        return _residuals(Xm, ym, method, lam, delta, errors, burn_in)

    res_u = fit(X["unrestricted"], y)
    res_r = np.column_stack(
        (fit(X["restricted_h"], y[:, :1])[:, 0], fit(X["restricted_z"], y[:, 1:])[:, 0])
    )

    used = slice(None) if reading == "joint" else slice(0, 1)
    y_used = y[burn_in:, used]
    if not (_full_rank(res_u[:, used], y_used) and _full_rank(res_r[:, used], y_used)):
        raise ValueError(
            "a residual (co)variance is zero or singular: the series are constant or exactly "
            "predictable from their lags and trends; the measure is undefined"
        )
    if reading == "joint":
        sigma_r = float(np.linalg.det(res_r.T @ res_r / nobs))
        sigma_u = float(np.linalg.det(res_u.T @ res_u / nobs))
        df = 2 * lags
        hypothesis = "H0: b = 0 and c = 0 (no causality either way)"
    else:
        sigma_r = float(np.mean(res_r[:, 0] ** 2))
        sigma_u = float(np.mean(res_u[:, 0] ** 2))
        df = lags
        hypothesis = "H0: b = 0 (z does not cause h)"
    F = fac * float(np.log(sigma_r / sigma_u))
    critical = float(stats.chi2.ppf(1.0 - alpha, df))
    return GrangerResult(
        F=F,
        df=df,
        critical=critical,
        p_value=float(stats.chi2.sf(F, df)),
        reject=bool(F > critical),
        sigma_restricted=sigma_r,
        sigma_unrestricted=sigma_u,
        nobs=nobs,
        factor=fac,
        reading=reading,
        hypothesis=hypothesis,
        method=method,
        errors=errors if method == "rls" else None,
        lags=lags,
        burn_in=burn_in,
        n_series=n,
        alpha=alpha,
        trends=trends,
        restricted_trends=restricted_trends,
        cycles=X["cycles"][burn_in:],
        residuals_restricted=res_r,
        residuals_unrestricted=res_u,
    )


# ---------------------------------------------------------------------------------------
# The models' fitted estimates (figure ``causality``)
# ---------------------------------------------------------------------------------------


def _lstsq_fitted(X: np.ndarray, y: np.ndarray) -> np.ndarray:
    scale = np.sqrt(np.sum(X**2, axis=0))
    scale[scale == 0] = 1.0
    coef, *_ = np.linalg.lstsq(X / scale, y, rcond=None)
    return (X / scale) @ coef


def model_estimates(h, z, lags: int, result: GrangerResult | None = None,
                    first_cycle: int = 1) -> dict[str, np.ndarray]:
    """One-step estimates of ``h`` and ``z`` by the unrestricted and restricted models.

    With a :class:`GrangerResult` (of these ``h``, ``z``), the estimates are its own: data
    minus the residuals it compared (so OLS fits, or RLS a-priori / a-posteriori estimates,
    whatever the test used). Without one, both models are fitted by least squares on
    :func:`design_matrices` (trends ``1, ln i, i`` in every equation).
    The figure ``causality`` (:func:`analysis.figures.plot_model_estimates`) draws them.

    Returns a dict of arrays over the compared cycles: ``cycles``; ``h_in``, ``z_in`` (the
    data); ``h_1``, ``z_1`` (unrestricted model, ``autoreg_1``); ``h_2``, ``z_2``
    (restricted model, ``autoreg_2``).
    """
    h = np.asarray(h, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    if result is not None:
        cycles = np.asarray(result.cycles)
        # The compared rows start at index lags + burn_in of the series.
        rows = cycles - cycles[0] + result.lags + result.burn_in
        y = np.column_stack((h[rows], z[rows]))
        fitted_u = getattr(result, "fitted_unrestricted", None)
        fitted_r = getattr(result, "fitted_restricted", None)
        if fitted_u is None:
            fitted_u = y - result.residuals_unrestricted
        if fitted_r is None:
            fitted_r = y - result.residuals_restricted
    else:
        X = design_matrices(h, z, lags, first_cycle=first_cycle)
        cycles = X["cycles"]
        y = np.column_stack((h[lags:], z[lags:]))
        fitted_u = _lstsq_fitted(X["unrestricted"], y)
        fitted_r = np.column_stack((_lstsq_fitted(X["restricted_h"], y[:, 0]),
                                    _lstsq_fitted(X["restricted_z"], y[:, 1])))
    return {
        "cycles": np.asarray(cycles),
        "h_in": y[:, 0], "z_in": y[:, 1],
        "h_1": np.asarray(fitted_u)[:, 0], "z_1": np.asarray(fitted_u)[:, 1],
        "h_2": np.asarray(fitted_r)[:, 0], "z_2": np.asarray(fitted_r)[:, 1],
    }
