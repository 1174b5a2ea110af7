"""Settlement laws ``h(n)`` of one run (paper, section 2.3).

The paper describes the per-cycle settlement under the sleeper with the logarithmic law

    h(N) = A + B ln N                                   (paper, section 2.3)

where ``B`` is the settlement speed (m per e-fold of cycles). This module fits that law to
one run's ``h(n)`` with classical and autocorrelation-robust (Newey-West) standard errors,
and competing laws for comparison by AIC. The transition of ``B`` with the sleeper's
acceleration across runs (the hinge and step fits) is :mod:`analysis.transition`; its
:func:`fit_transition`, :func:`fit_step`, :class:`TransitionFit` and :class:`StepFit` are
re-exported here.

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
from scipy import optimize

from . import _validate as v
from .transition import StepFit, TransitionFit, fit_step, fit_transition  # re-exported: defined in analysis.transition

__all__ = [
    "SHENTON_EXPONENT",
    "LawFit",
    "default_hac_lags",
    "newey_west_cov",
    "fit_log_law",
    "fit_power_law",
    "fit_shenton",
    "compare_laws",
    # re-exported: defined in analysis.transition
    "TransitionFit",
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
