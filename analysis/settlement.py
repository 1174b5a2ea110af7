"""Settlement laws ``h(n)`` and the settlement-speed transition (paper, section 2.3).

The paper describes the per-cycle settlement under the sleeper with the logarithmic law

    h(N) = A + B ln N                                   (paper, section 2.3)

where ``B`` (the settlement speed, m per e-fold of cycles) is then plotted against the peak
sleeper acceleration, with a sharp rise near 1.4 g for partially confined beds. This module
fits that law with classical and autocorrelation-robust (Newey-West) standard errors, two
competing laws for comparison by AIC, and two shapes of the transition of ``B`` against
acceleration: a continuous two-segment line (hinge, :func:`fit_transition`) and a step
between two levels (:func:`fit_step`).

Laws (``LawFit.law``):

* ``"log"``: ``h = A + B ln n`` (linear least squares).
* ``"power"``: ``h = a n^b`` (nonlinear least squares on ``h`` itself, not on ``ln h``, so
  that its AIC is comparable with the other laws).
* ``"power_offset"``: ``h = a + b n^c`` (nonlinear least squares; ``fit_power_law(...,
  offset=True)``).
* ``"shenton"``: ``h = K1 n^0.2 + K2 n`` (Shenton's law; linear least squares, no constant).

All laws are fitted to the points with ``n_min <= n <= n_max`` and all use Gaussian
least-squares AIC, ``AIC = N ln(2 pi RSS / N) + N + 2 (p + 1)`` (``p`` coefficients plus the
noise variance), so a smaller AIC is better and differences are meaningful across laws.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import optimize, stats

from . import _validate as v

__all__ = [
    "SHENTON_EXPONENT",
    "LawFit",
    "TransitionFit",
    "default_hac_lags",
    "newey_west_cov",
    "fit_log_law",
    "fit_power_law",
    "fit_shenton",
    "compare_laws",
    "fit_transition",
    "StepFit",
    "fit_step",
]

#: Exponent of the first term of Shenton's law ``h = K1 n^0.2 + K2 n``.
SHENTON_EXPONENT = 0.2


# ---------------------------------------------------------------------------------------
# Standard errors
# ---------------------------------------------------------------------------------------


def default_hac_lags(n_obs: int) -> int:
    """Newey-West truncation lag ``floor(4 (N/100)^(2/9))`` for ``N`` observations."""
    return int(np.floor(4.0 * (n_obs / 100.0) ** (2.0 / 9.0)))


def newey_west_cov(jac: np.ndarray, resid: np.ndarray, lags: int) -> np.ndarray:
    """Newey-West (Bartlett kernel) covariance of least-squares coefficients.

    Parameters
    ----------
    jac : ndarray, shape (N, p)
        Design matrix (linear model) or Jacobian of the model at the optimum (nonlinear).
    resid : ndarray, shape (N,)
        Residuals, in time order.
    lags : int
        Truncation lag ``L`` >= 0; autocovariances at lag ``l`` get weight ``1 - l/(L+1)``.

    Returns
    -------
    ndarray, shape (p, p)
        ``(J'J)^-1 S (J'J)^-1 * N/(N-p)`` with
        ``S = sum_l w_l sum_t u_t u_{t-l} (j_t j_{t-l}' + j_{t-l} j_t')`` (the ``l = 0`` term
        counted once). The ``N/(N-p)`` small-sample factor is the one statsmodels applies
        with ``use_correction=True``; with ``lags=0`` this is White's HC1.
    """
    n_obs, p = jac.shape
    score = jac * resid[:, None]
    meat = score.T @ score
    for lag in range(1, lags + 1):
        weight = 1.0 - lag / (lags + 1.0)
        gamma = score[lag:].T @ score[:-lag]
        meat += weight * (gamma + gamma.T)
    bread = np.linalg.pinv(jac.T @ jac)
    return bread @ meat @ bread * (n_obs / (n_obs - p))


# ---------------------------------------------------------------------------------------
# Laws
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Law:
    """A settlement law: its coefficient names and model ``h(n; params)`` with Jacobian."""

    formula: str
    names: tuple[str, ...]
    model: Callable[[np.ndarray, np.ndarray], np.ndarray]
    jacobian: Callable[[np.ndarray, np.ndarray], np.ndarray]
    linear: bool


def _log_jac(_p, n):
    return np.column_stack((np.ones_like(n), np.log(n)))


def _shenton_jac(_p, n):
    return np.column_stack((n**SHENTON_EXPONENT, n))


def _power_jac(p, n):
    nb = n ** p[1]
    return np.column_stack((nb, p[0] * nb * np.log(n)))


def _power_offset_jac(p, n):
    nc = n ** p[2]
    return np.column_stack((np.ones_like(n), nc, p[1] * nc * np.log(n)))


_LAWS: dict[str, _Law] = {
    "log": _Law("h = A + B ln n", ("A", "B"), lambda p, n: _log_jac(p, n) @ p, _log_jac, True),
    "shenton": _Law(
        "h = K1 n^0.2 + K2 n", ("K1", "K2"), lambda p, n: _shenton_jac(p, n) @ p,
        _shenton_jac, True,
    ),
    "power": _Law("h = a n^b", ("a", "b"), lambda p, n: p[0] * n ** p[1], _power_jac, False),
    "power_offset": _Law(
        "h = a + b n^c", ("a", "b", "c"), lambda p, n: p[0] + p[1] * n ** p[2],
        _power_offset_jac, False,
    ),
}


@dataclass(frozen=True, eq=False)  # holds arrays: compare fields explicitly
class LawFit:
    """Least-squares fit of one settlement law.

    Coefficients are also reachable by name: for the log law ``fit.A``, ``fit.B``,
    ``fit.se_A``, ``fit.se_B`` (classical), ``fit.se_A_hac``, ``fit.se_B_hac``
    (Newey-West); likewise ``a``, ``b``, ``c`` for the power laws and ``K1``, ``K2`` for
    Shenton's.

    Attributes
    ----------
    law : str
        ``"log"``, ``"power"``, ``"power_offset"`` or ``"shenton"``.
    formula : str
        The law in words, e.g. ``"h = A + B ln n"``.
    names : tuple of str
        Coefficient names, in the order of ``params``.
    params, se, se_hac : ndarray, shape (p,)
        Coefficients (units of ``h`` times the unit of the multiplied term), their classical
        standard errors ``sqrt(diag(s^2 (J'J)^-1))`` with ``s^2 = RSS/(N-p)``, and their
        Newey-West standard errors (see :func:`newey_west_cov`).
    hac_lags : int
        Newey-West truncation lag used.
    n : ndarray, shape (N,)
        Cycle numbers used (``n_min <= n <= n_max``).
    residuals : ndarray, shape (N,)
        ``h - predict(n)`` on the points used, in the order given.
    n_used : int
        Number of points used, ``N``.
    rss : float
        Residual sum of squares.
    r2 : float
        ``1 - RSS/TSS`` with ``TSS`` about the mean of ``h`` (also for Shenton's law, which
        has no constant).
    aic : float
        ``N ln(2 pi RSS/N) + N + 2 (p + 1)``.
    """

    law: str
    formula: str
    names: tuple[str, ...]
    params: np.ndarray
    se: np.ndarray
    se_hac: np.ndarray
    hac_lags: int
    n: np.ndarray
    residuals: np.ndarray
    n_used: int
    rss: float
    r2: float
    aic: float

    def predict(self, n) -> np.ndarray:
        """Law evaluated at cycle numbers ``n`` (> 0); same unit as ``h``."""
        n = np.asarray(n, dtype=np.float64)
        return _LAWS[self.law].model(self.params, n)

    def __getattr__(self, name: str):
        # Only called when normal lookup fails: resolve coefficient names.
        names = self.__dict__.get("names", ())
        if name.startswith("se_") and name.endswith("_hac") and name[3:-4] in names:
            return float(self.__dict__["se_hac"][names.index(name[3:-4])])
        if name.startswith("se_") and name[3:] in names:
            return float(self.__dict__["se"][names.index(name[3:])])
        if name in names:
            return float(self.__dict__["params"][names.index(name)])
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")


def _window(n, h, n_min, n_max, n_params: int) -> tuple[np.ndarray, np.ndarray]:
    n = v.finite_vector("n", n)
    h = v.finite_vector("h", h)
    v.same_length(n=n, h=h)
    if isinstance(n_min, bool) or not np.isscalar(n_min) or not np.isfinite(n_min):
        raise ValueError(f"n_min must be a finite number, got {n_min!r}")
    if n_max is not None and (
        isinstance(n_max, bool) or not np.isscalar(n_max) or not n_max >= n_min
    ):
        raise ValueError(f"n_max must be None or a number >= n_min={n_min!r}, got {n_max!r}")
    keep = n >= n_min
    if n_max is not None:
        keep &= n <= n_max
    n, h = n[keep], h[keep]
    if np.any(n <= 0):
        raise ValueError(
            f"cycle numbers must be > 0 for these laws (ln n, n^b); got n={n[n <= 0][0]!r} "
            "in the window; raise n_min"
        )
    if n.size < n_params + 1:
        raise ValueError(
            f"need at least {n_params + 1} points with n_min <= n <= n_max, got {n.size}"
        )
    return n, h


def _hac_lags(hac_lags, n_obs: int) -> int:
    if hac_lags is None:
        return default_hac_lags(n_obs)
    lags = v.nonnegative_int("hac_lags", hac_lags)
    if lags >= n_obs:
        raise ValueError(f"hac_lags must be < the number of points ({n_obs}), got {lags}")
    return lags


def _summarise(law: str, params: np.ndarray, n, h, hac_lags) -> LawFit:
    spec = _LAWS[law]
    n_obs, p = n.size, params.size
    resid = h - spec.model(params, n)
    jac = spec.jacobian(params, n)
    rss = float(resid @ resid)
    s2 = rss / (n_obs - p)
    cov = s2 * np.linalg.pinv(jac.T @ jac)
    lags = _hac_lags(hac_lags, n_obs)
    cov_hac = newey_west_cov(jac, resid, lags)
    tss = float(np.sum((h - h.mean()) ** 2))
    r2 = 1.0 - rss / tss if tss > 0 else float("nan")
    # Guard ln 0 for an exact fit; the AIC is then -inf (a perfect law).
    aic = n_obs * np.log(2.0 * np.pi * rss / n_obs) + n_obs + 2.0 * (p + 1) if rss > 0 else -np.inf
    return LawFit(
        law=law,
        formula=spec.formula,
        names=spec.names,
        params=params,
        se=np.sqrt(np.clip(np.diag(cov), 0.0, None)),
        se_hac=np.sqrt(np.clip(np.diag(cov_hac), 0.0, None)),
        hac_lags=lags,
        n=n,
        residuals=resid,
        n_used=n_obs,
        rss=rss,
        r2=float(r2),
        aic=float(aic),
    )


def _fit_linear(law: str, n, h, n_min, n_max, hac_lags) -> LawFit:
    spec = _LAWS[law]
    n, h = _window(n, h, n_min, n_max, len(spec.names))
    params = np.linalg.lstsq(spec.jacobian(None, n), h, rcond=None)[0]
    return _summarise(law, params, n, h, hac_lags)


def fit_log_law(n, h, n_min: float = 1, n_max: float | None = None, hac_lags: int | None = None):
    """Fit ``h = A + B ln n`` by ordinary least squares (paper, section 2.3).

    Parameters
    ----------
    n : array_like, shape (M,)
        Cycle numbers (counted from 1; must be > 0 in the window).
    h : array_like, shape (M,)
        Settlement per cycle (e.g. m); ``A`` has that unit and ``B`` that unit per e-fold
        of cycles.
    n_min, n_max : float, default 1 and None (no upper bound)
        Fit window ``n_min <= n <= n_max``; raise ``n_min`` to leave out an early transient.
    hac_lags : int or None, default None
        Newey-West truncation lag; ``None`` uses ``floor(4 (N/100)^(2/9))`` with ``N`` the
        number of points in the window.

    Returns
    -------
    LawFit
        With ``A``, ``B``, ``se_A``, ``se_B`` (classical OLS), ``se_A_hac``, ``se_B_hac``
        (Newey-West, Bartlett kernel), ``r2``, ``residuals``, ``n_used``, ``aic``, ``law``
        (``"log"``) and ``predict(n)``.
    """
    return _fit_linear("log", n, h, n_min, n_max, hac_lags)


def fit_shenton(n, h, n_min: float = 1, n_max: float | None = None, hac_lags: int | None = None):
    """Fit Shenton's law ``h = K1 n^0.2 + K2 n`` by linear least squares (no constant).

    Parameters and the returned :class:`LawFit` are as in :func:`fit_log_law`; the
    coefficients are ``K1``, ``K2`` (``law="shenton"``).
    """
    return _fit_linear("shenton", n, h, n_min, n_max, hac_lags)


def _profile_start(n, h, exponents, offset: bool) -> np.ndarray:
    """Best starting point on an exponent grid, solving the linear part exactly."""
    best, best_rss = None, np.inf
    for e in exponents:
        ne = n**e
        cols = np.column_stack((np.ones_like(n), ne)) if offset else ne[:, None]
        coef, *_ = np.linalg.lstsq(cols, h, rcond=None)
        rss = float(np.sum((h - cols @ coef) ** 2))
        if rss < best_rss:
            best, best_rss = np.append(coef, e), rss
    return best


def fit_power_law(
    n,
    h,
    n_min: float = 1,
    n_max: float | None = None,
    offset: bool = False,
    hac_lags: int | None = None,
):
    """Fit a power law of the cycle number by nonlinear least squares on ``h``.

    Parameters
    ----------
    n, h, n_min, n_max, hac_lags :
        As in :func:`fit_log_law`.
    offset : bool, default False
        ``False``: ``h = a n^b`` (``law="power"``, coefficients ``a``, ``b``).
        ``True``: ``h = a + b n^c`` (``law="power_offset"``, coefficients ``a``, ``b``,
        ``c``).

    Returns
    -------
    LawFit
        Standard errors come from the Jacobian at the optimum (classical and Newey-West).

    Notes
    -----
    The start is the best point of an exponent grid on [-2, 2] with the linear coefficients
    solved exactly, then Levenberg-Marquardt refines all coefficients.
    """
    law = "power_offset" if offset else "power"
    spec = _LAWS[law]
    n, h = _window(n, h, n_min, n_max, len(spec.names))
    start = _profile_start(n, h, np.linspace(-2.0, 2.0, 81), offset)
    sol = optimize.least_squares(
        lambda p: spec.model(p, n) - h,
        start,
        jac=lambda p: spec.jacobian(p, n),
        method="lm",
        xtol=1e-14,
        ftol=1e-14,
        gtol=1e-14,
        max_nfev=10_000,
    )
    return _summarise(law, sol.x, n, h, hac_lags)


def compare_laws(
    n,
    h,
    n_min: float = 1,
    n_max: float | None = None,
    laws: Sequence[str] = ("log", "power", "shenton"),
    hac_lags: int | None = None,
) -> tuple[LawFit, ...]:
    """Fit several settlement laws on the same window and rank them by AIC.

    Parameters
    ----------
    n, h, n_min, n_max, hac_lags :
        As in :func:`fit_log_law`.
    laws : sequence of str, default ("log", "power", "shenton")
        Any of ``"log"``, ``"power"``, ``"power_offset"``, ``"shenton"``.

    Returns
    -------
    tuple of LawFit
        Sorted by increasing AIC (best first). ``fits[k].aic - fits[0].aic`` is the AIC
        difference to the best law.
    """
    if isinstance(laws, str) or len(laws) == 0:
        raise ValueError(f"laws must be a non-empty sequence of law names, got {laws!r}")
    fitters = {
        "log": lambda: fit_log_law(n, h, n_min, n_max, hac_lags),
        "shenton": lambda: fit_shenton(n, h, n_min, n_max, hac_lags),
        "power": lambda: fit_power_law(n, h, n_min, n_max, False, hac_lags),
        "power_offset": lambda: fit_power_law(n, h, n_min, n_max, True, hac_lags),
    }
    fits = [fitters[v.choice("law", law, fitters)]() for law in laws]
    return tuple(sorted(fits, key=lambda f: f.aic))


# ---------------------------------------------------------------------------------------
# Transition of the settlement speed with acceleration
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)  # holds arrays: compare fields explicitly
class TransitionFit:
    """Continuous two-segment (hinge) fit ``B(a)`` of settlement speed against acceleration.

    ``B = value + slope_below (a - breakpoint)`` for ``a < breakpoint`` and
    ``B = value + slope_above (a - breakpoint)`` for ``a >= breakpoint``.

    Attributes
    ----------
    breakpoint : float
        Acceleration of the hinge (unit of ``acc``, g), the weighted least-squares optimum.
    breakpoint_se : float
        Half the width of the 68.27 % profile-likelihood interval (a 1-sigma equivalent).
    breakpoint_interval : tuple of float
        Profile-likelihood interval at ``level``: breakpoints ``c`` with
        ``N ln(WRSS(c)/WRSS_min) <= chi2_1(level)``, the connected set around the optimum.
    level : float
        Confidence level of ``breakpoint_interval``.
    interval_at_bound : bool
        True if an interval reaches the edge of the search range (then it is only a bound).
    value : float
        Fitted ``B`` at the breakpoint.
    slope_below, slope_above : float
        Slopes ``dB/da`` of the two segments (unit of ``B`` per g).
    se_slope_below, se_slope_above : float
        Their standard errors at the fitted breakpoint (conditional on it), from the
        weighted least-squares covariance with the scale estimated from the residuals.
    acc, B, weights : ndarray, shape (N,)
        The data used and the weights (ones when none were given).
    fitted, residuals : ndarray, shape (N,)
        Fitted values and ``B - fitted``.
    wrss : float
        Weighted residual sum of squares at the optimum.
    profile_breakpoints, profile_lr : ndarray, shape (K,)
        The profile: candidate breakpoints and ``N ln(WRSS(c)/WRSS_min)``.
    """

    breakpoint: float
    breakpoint_se: float
    breakpoint_interval: tuple[float, float]
    level: float
    interval_at_bound: bool
    value: float
    slope_below: float
    slope_above: float
    se_slope_below: float
    se_slope_above: float
    acc: np.ndarray
    B: np.ndarray
    weights: np.ndarray
    fitted: np.ndarray
    residuals: np.ndarray
    wrss: float
    profile_breakpoints: np.ndarray
    profile_lr: np.ndarray

    def predict(self, acc) -> np.ndarray:
        """Fitted hinge evaluated at accelerations ``acc`` (g)."""
        d = np.asarray(acc, dtype=np.float64) - self.breakpoint
        return self.value + np.where(d < 0, self.slope_below, self.slope_above) * d


def _run_weights(acc: np.ndarray, weights, se_B) -> np.ndarray:
    """The runs' relative weights from ``weights`` or ``se_B`` (at most one; default ones)."""
    if weights is not None and se_B is not None:
        raise ValueError("give at most one of weights and se_B")
    if se_B is not None:
        se_B = v.finite_vector("se_B", se_B)
        v.same_length(acc=acc, se_B=se_B)
        if np.any(se_B <= 0):
            raise ValueError("se_B must be > 0 everywhere")
        return 1.0 / se_B**2
    if weights is None:
        return np.ones_like(acc)
    weights = v.finite_vector("weights", weights)
    v.same_length(acc=acc, weights=weights)
    if np.any(weights <= 0):
        raise ValueError("weights must be > 0 everywhere")
    return weights


def _hinge_design(acc: np.ndarray, c: float) -> np.ndarray:
    # Columns [1, a - c, max(a - c, 0)]: value at c, slope below, slope change.
    d = acc - c
    return np.column_stack((np.ones_like(acc), d, np.maximum(d, 0.0)))


def _hinge_wrss(acc, B, sw, cs) -> np.ndarray:
    """Weighted RSS of the hinge fit for each candidate breakpoint in ``cs``."""
    out = np.empty(len(cs))
    for k, c in enumerate(cs):
        X = _hinge_design(acc, c) * sw[:, None]
        coef, *_ = np.linalg.lstsq(X, B * sw, rcond=None)
        r = B * sw - X @ coef
        out[k] = r @ r
    return out


def _interval(cs, lr, k_best, threshold) -> tuple[float, float, bool]:
    """Connected interval around ``k_best`` where ``lr <= threshold`` (linear crossings)."""
    lo = k_best
    while lo > 0 and lr[lo - 1] <= threshold:
        lo -= 1
    hi = k_best
    while hi < len(cs) - 1 and lr[hi + 1] <= threshold:
        hi += 1
    at_bound = lo == 0 or hi == len(cs) - 1

    def cross(i_in, i_out):
        f = (threshold - lr[i_in]) / (lr[i_out] - lr[i_in])
        return cs[i_in] + f * (cs[i_out] - cs[i_in])

    left = cs[0] if lo == 0 else cross(lo, lo - 1)
    right = cs[-1] if hi == len(cs) - 1 else cross(hi, hi + 1)
    return float(left), float(right), at_bound


def fit_transition(
    acc,
    B,
    weights=None,
    se_B=None,
    level: float = 0.95,
    bounds: tuple[float, float] | None = None,
    n_grid: int = 400,
) -> TransitionFit:
    """Fit a continuous two-segment line of settlement speed against acceleration.

    The model is ``B = beta0 + beta1 (a - c) + beta2 max(a - c, 0)`` (slopes ``beta1`` below
    and ``beta1 + beta2`` above the breakpoint ``c``). For fixed ``c`` it is linear, so ``c``
    is found by profiling the weighted residual sum of squares over a grid and refining the
    best grid cell with a bounded scalar search.

    Parameters
    ----------
    acc : array_like, shape (N,)
        Peak sleeper accelerations in g, one per run (N >= 4).
    B : array_like, shape (N,)
        Settlement speeds ``B`` of the log law, one per run.
    weights : array_like, shape (N,), optional
        Relative weights (> 0), typically ``1 / se_B^2``; default: all ones.
    se_B : array_like, shape (N,), optional
        Standard errors of ``B`` (> 0); shorthand for ``weights = 1 / se_B^2``. Give at most
        one of ``weights`` and ``se_B``.
    level : float, default 0.95
        Confidence level of the reported profile-likelihood interval.
    bounds : (float, float), optional
        Search range for the breakpoint; default from the second smallest to the second
        largest acceleration, so each segment holds at least two runs.
    n_grid : int, default 400
        Grid points of the profile (the data's own accelerations are added).

    Returns
    -------
    TransitionFit

    Notes
    -----
    Uncertainty of the breakpoint: the profile likelihood with the noise scale estimated
    from the residuals (so weights only need to be relative),
    ``LR(c) = N ln(WRSS(c)/WRSS_min)``, compared with ``chi2_1``. ``breakpoint_interval`` is
    at ``level``; ``breakpoint_se`` is half the 68.27 % interval. Deterministic (no
    resampling).
    """
    acc = v.finite_vector("acc", acc, min_length=4)
    B = v.finite_vector("B", B, min_length=4)
    v.same_length(acc=acc, B=B)
    level = v.probability("level", level)
    n_grid = v.positive_int("n_grid", n_grid)
    weights = _run_weights(acc, weights, se_B)
    sorted_acc = np.unique(acc)
    if sorted_acc.size < 4:
        raise ValueError(f"need at least 4 distinct accelerations, got {sorted_acc.size}")
    if bounds is None:
        lo, hi = float(sorted_acc[1]), float(sorted_acc[-2])
    else:
        lo, hi = (float(b) for b in bounds)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ValueError(f"bounds must be two finite numbers lo < hi, got {bounds!r}")

    sw = np.sqrt(weights)
    grid = np.linspace(lo, hi, n_grid)
    grid = np.unique(np.concatenate((grid, sorted_acc[(sorted_acc >= lo) & (sorted_acc <= hi)])))
    wrss = _hinge_wrss(acc, B, sw, grid)
    k = int(np.argmin(wrss))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    c_best, w_best = float(grid[k]), float(wrss[k])
    if b > a:
        res = optimize.minimize_scalar(
            lambda c: _hinge_wrss(acc, B, sw, [c])[0], bounds=(a, b), method="bounded",
            options={"xatol": 1e-10 * max(1.0, abs(hi - lo))},
        )
        if res.fun < w_best:
            c_best, w_best = float(res.x), float(res.fun)
    # Insert the refined optimum into the profile.
    pos = int(np.searchsorted(grid, c_best))
    if not (pos < grid.size and grid[pos] == c_best):
        grid = np.insert(grid, pos, c_best)
        wrss = np.insert(wrss, pos, w_best)
    n_obs = acc.size
    lr = n_obs * np.log(np.maximum(wrss, np.finfo(float).tiny) / max(w_best, np.finfo(float).tiny))
    lr[pos] = 0.0
    interval = _interval(grid, lr, pos, stats.chi2.ppf(level, 1))
    one_sigma = _interval(grid, lr, pos, 1.0)  # chi2_1 quantile at 68.27 % is 1

    X = _hinge_design(acc, c_best)
    Xw = X * sw[:, None]
    coef, *_ = np.linalg.lstsq(Xw, B * sw, rcond=None)
    fitted = X @ coef
    resid = B - fitted
    # Scale: the profile estimates the breakpoint too, so 4 parameters are used.
    s2 = float(np.sum(weights * resid**2)) / max(n_obs - 4, 1)
    cov = s2 * np.linalg.pinv(Xw.T @ Xw)
    se_below = float(np.sqrt(cov[1, 1]))
    se_above = float(np.sqrt(cov[1, 1] + cov[2, 2] + 2.0 * cov[1, 2]))
    return TransitionFit(
        breakpoint=c_best,
        breakpoint_se=0.5 * (one_sigma[1] - one_sigma[0]),
        breakpoint_interval=(interval[0], interval[1]),
        level=level,
        interval_at_bound=bool(interval[2] or one_sigma[2]),
        value=float(coef[0]),
        slope_below=float(coef[1]),
        slope_above=float(coef[1] + coef[2]),
        se_slope_below=se_below,
        se_slope_above=se_above,
        acc=acc,
        B=B,
        weights=weights,
        fitted=fitted,
        residuals=resid,
        wrss=float(np.sum(weights * resid**2)),
        profile_breakpoints=grid,
        profile_lr=lr,
    )


# ---------------------------------------------------------------------------------------
# A step between two levels
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StepFit:
    """Step fit ``B(a)`` of settlement speed against acceleration: ``B = level_below`` for
    ``a < threshold``, ``B = level_above`` for ``a >= threshold``.

    Least squares cannot place a step between two neighbouring accelerations: any threshold
    in the gap between the split's last run below and first run above fits equally well.
    ``gap`` is that range, ``threshold`` its middle.

    Attributes
    ----------
    threshold : float
        Middle of ``gap`` (unit of ``acc``, g).
    gap : tuple of float
        ``(largest acceleration below, smallest at or above)`` of the optimal split.
    threshold_interval : tuple of float
        Percentile interval at ``level`` of the threshold over a case bootstrap (runs drawn
        with replacement, the step refitted), or ``(nan, nan)`` with ``n_boot = 0``.
    level : float
        Confidence level of ``threshold_interval``.
    level_below, level_above : float
        The two levels of ``B`` (weighted means of the runs on each side).
    se_below, se_above : float
        Their standard errors, with the noise scale estimated from the residuals
        (``WRSS / (N - 3)``: two levels and the threshold).
    n_below, n_above : int
        Runs on each side.
    r2 : float
        ``1 - WRSS / WRSS_0``, ``WRSS_0`` that of one level for all runs.
    wrss : float
        Weighted residual sum of squares (comparable with :attr:`TransitionFit.wrss` for the
        same runs and weights; the hinge has one parameter more).
    n_boot : int
        Bootstrap resamples that could be refitted (both sides populated).
    acc, B, weights, fitted, residuals : ndarray, shape (N,)
        The data, the weights (ones when none were given), fitted values and ``B - fitted``.
    """

    threshold: float
    gap: tuple[float, float]
    threshold_interval: tuple[float, float]
    level: float
    level_below: float
    level_above: float
    se_below: float
    se_above: float
    n_below: int
    n_above: int
    r2: float
    wrss: float
    n_boot: int
    acc: np.ndarray
    B: np.ndarray
    weights: np.ndarray
    fitted: np.ndarray
    residuals: np.ndarray

    def predict(self, acc) -> np.ndarray:
        """Fitted step evaluated at accelerations ``acc`` (g)."""
        a = np.asarray(acc, dtype=np.float64)
        return np.where(a < self.threshold, self.level_below, self.level_above)


def _best_split(acc: np.ndarray, B: np.ndarray, w: np.ndarray, min_side: int):
    """The least-squares split of runs sorted by ``acc``: ``(k, wrss, sorted acc)`` with
    the first ``k`` sorted runs below, or None when no split between distinct accelerations leaves
    ``min_side`` runs on each side."""
    k, wrss, a = _best_splits(acc[None], B[None], w[None], min_side)
    if k[0] < 0:
        return None
    return int(k[0]), float(max(wrss[0], 0.0)), a[0]


_BOOT_BLOCK = 1 << 20  # elements of a block of bootstrap resamples (fit_step)


def _best_splits(acc: np.ndarray, B: np.ndarray, w: np.ndarray, min_side: int):
    """:func:`_best_split` of each row of ``acc``, ``B``, ``w`` (shape (R, N)) at once:
    ``(k, wrss, sorted acc)``, with ``k = -1`` for a row that has no split. The sums run
    along each row in the same order as for one row alone: the same numbers."""
    order = np.argsort(acc, axis=1, kind="stable")
    a, y, ww = (np.take_along_axis(x, order, axis=1) for x in (acc, B, w))
    cw, cy, cyy = (np.cumsum(x, axis=1) for x in (ww, ww * y, ww * y * y))
    n = a.shape[1]
    k = np.arange(1, n)  # candidate sizes of the lower side
    ok = (a[:, k] > a[:, k - 1]) & (k >= min_side) & (n - k >= min_side)
    w_lo, y_lo, yy_lo = cw[:, k - 1], cy[:, k - 1], cyy[:, k - 1]
    w_hi, y_hi, yy_hi = cw[:, -1:] - w_lo, cy[:, -1:] - y_lo, cyy[:, -1:] - yy_lo
    with np.errstate(divide="ignore", invalid="ignore"):
        wrss = np.where(ok, (yy_lo - y_lo**2 / w_lo) + (yy_hi - y_hi**2 / w_hi), np.inf)
    best = np.argmin(wrss, axis=1)
    rows = np.arange(a.shape[0])
    found = ok[rows, best]
    return np.where(found, k[best], -1), wrss[rows, best], a


def fit_step(
    acc,
    B,
    weights=None,
    se_B=None,
    level: float = 0.95,
    n_boot: int = 2000,
    min_side: int = 2,
    seed: int = 0,
) -> StepFit:
    """Fit a step of settlement speed between two levels at a threshold acceleration.

    The model is ``B = b_below`` for ``a < c`` and ``B = b_above`` for ``a >= c``: the shape
    of a transition where the bed either stays put or gives way, which a continuous hinge
    (:func:`fit_transition`) smears over the gap. The split is the weighted least-squares
    optimum over every split between distinct accelerations with at least ``min_side``
    runs a side (exhaustive: the residual sum is piecewise constant in ``c``).

    Parameters
    ----------
    acc : array_like, shape (N,)
        Peak sleeper accelerations in g, one per run (N >= 2 min_side).
    B : array_like, shape (N,)
        Settlement speeds ``B`` of the log law, one per run.
    weights : array_like, shape (N,), optional
        Relative weights (> 0), typically ``1 / se_B^2``; default: all ones.
    se_B : array_like, shape (N,), optional
        Standard errors of ``B`` (> 0); shorthand for ``weights = 1 / se_B^2``.
    level : float, default 0.95
        Confidence level of the bootstrap interval of the threshold.
    n_boot : int, default 2000
        Bootstrap resamples (0: no interval).
    min_side : int, default 2
        Fewest runs on either side of the step.
    seed : int, default 0
        Seed of the bootstrap's generator (the fit is reproducible).

    Returns
    -------
    StepFit
    """
    acc = v.finite_vector("acc", acc, min_length=2)
    B = v.finite_vector("B", B, min_length=2)
    v.same_length(acc=acc, B=B)
    level = v.probability("level", level)
    n_boot = v.nonnegative_int("n_boot", n_boot)
    min_side = v.positive_int("min_side", min_side)
    weights = _run_weights(acc, weights, se_B)
    split = _best_split(acc, B, weights, min_side)
    if split is None:
        raise ValueError(f"no split of the {acc.size} runs leaves {min_side} run(s) on each "
                         f"side between distinct accelerations")
    k, _, a_sorted = split  # (the split's sum of cumulative sums only chooses the split)
    gap = (float(a_sorted[k - 1]), float(a_sorted[k]))
    c = 0.5 * (gap[0] + gap[1])
    below = acc < c
    w_lo, w_hi = weights[below], weights[~below]
    b_lo = float(np.sum(w_lo * B[below]) / np.sum(w_lo))
    b_hi = float(np.sum(w_hi * B[~below]) / np.sum(w_hi))
    fitted = np.where(below, b_lo, b_hi)
    resid = B - fitted
    wrss = float(np.sum(weights * resid**2))  # summed directly: no cancellation
    s2 = wrss / max(acc.size - 3, 1)
    mean = np.sum(weights * B) / np.sum(weights)
    wrss0 = float(np.sum(weights * (B - mean) ** 2))

    interval = (float("nan"), float("nan"))
    used = 0
    if n_boot > 0:
        rng = np.random.default_rng(seed)
        # Many resamples at once, in blocks of rows that keep the arrays (some twenty of
        # a block's shape) near _BOOT_BLOCK elements whatever the number of runs: the
        # generator's draws come in the same order as one resample at a time.
        rows_per_block = max(1, _BOOT_BLOCK // acc.size)
        cs = []
        for start in range(0, n_boot, rows_per_block):
            idx = rng.integers(0, acc.size, (min(rows_per_block, n_boot - start), acc.size))
            kb, _, ab = _best_splits(acc[idx], B[idx], weights[idx], min_side)
            rows = np.flatnonzero(kb >= 0)
            cs.append(0.5 * (ab[rows, kb[rows] - 1] + ab[rows, kb[rows]]))
        cs = np.concatenate(cs)
        used = len(cs)
        if used:
            q = 0.5 * (1.0 - level)
            lo, hi = np.quantile(cs, [q, 1.0 - q])
            interval = (float(lo), float(hi))
    return StepFit(
        threshold=c,
        gap=gap,
        threshold_interval=interval,
        level=level,
        level_below=b_lo,
        level_above=b_hi,
        se_below=float(np.sqrt(s2 / np.sum(w_lo))),
        se_above=float(np.sqrt(s2 / np.sum(w_hi))),
        n_below=int(below.sum()),
        n_above=int((~below).sum()),
        r2=float(1.0 - wrss / wrss0) if wrss0 > 0 else 1.0,
        wrss=wrss,
        n_boot=used,
        acc=acc,
        B=B,
        weights=weights,
        fitted=fitted,
        residuals=resid,
    )
