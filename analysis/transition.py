"""The transition of the settlement speed ``B`` with the sleeper's acceleration, across runs.

Each run gives one settlement speed ``B`` (the slope of the log law ``h = A + B ln N``,
:func:`analysis.settlement.fit_log_law`, paper section 2.3); the paper plots it against the
peak sleeper acceleration (figure ``ouv_B_Acc``) and finds a sharp rise near 1.4 g for
partially confined beds. This module fits two shapes of that transition across runs:

* a continuous two-segment line (a hinge), :func:`fit_transition`, with a
  profile-likelihood interval of its breakpoint;
* a step between two levels, :func:`fit_step`, the shape of a bed that either holds or
  gives way, with a case-bootstrap interval of its threshold;

and :func:`transition_fits` runs either fit on each confinement group of run summaries
(:func:`analysis.summary.summarize_run` dicts), :func:`group_label` naming the groups.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import optimize, stats

from . import _validate as v

__all__ = [
    "TransitionFit",
    "fit_transition",
    "StepFit",
    "fit_step",
    "CONFINEMENT_LABELS",
    "group_label",
    "transition_fits",
]


# ---------------------------------------------------------------------------------------
# A continuous two-segment line (hinge)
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


# ---------------------------------------------------------------------------------------
# Fits per confinement group of run summaries
# ---------------------------------------------------------------------------------------

#: ``sleeper.width_fraction`` -> name of the confinement in the paper.
CONFINEMENT_LABELS: dict[float, str] = {0.5: "partially confined", 1.0: "fully confined"}


def group_label(value) -> str:
    """Name of a confinement group (a key of :func:`transition_fits`): the paper's name of
    the sleeper width fraction ``value`` when it has one (:data:`CONFINEMENT_LABELS`)."""
    if value is None:
        return "confinement unknown"
    for k, name in CONFINEMENT_LABELS.items():
        if abs(float(value) - k) < 1e-9:
            return f"{name} (width fraction {float(value):g})"
    return f"width fraction {float(value):g}"


def _groups(summaries: Sequence[Mapping[str, Any]], group_key: str | None) -> dict[Any, list]:
    """Summaries by the value of ``group_key`` (rounded to 1e-9; None last), sorted."""
    out: dict[Any, list] = {}
    for s in summaries:
        key = s.get(group_key) if group_key else None
        key = None if key is None else round(float(key), 9)
        out.setdefault(key, []).append(s)
    return dict(sorted(out.items(), key=lambda kv: (kv[0] is None, kv[0] or 0.0)))


def _usable(summaries, acc_key: str) -> list[Mapping[str, Any]]:
    """The summaries with a finite ``B_m`` and a finite acceleration under ``acc_key``."""
    return [s for s in summaries
            if s.get("B_m") is not None and s.get(acc_key) is not None
            and np.isfinite(s["B_m"]) and np.isfinite(s[acc_key])]


def transition_fits(summaries: Sequence[Mapping[str, Any]], acc_key: str = "acc_harmonic_g",
                    group_key: str | None = "width_fraction", min_runs: int = 4,
                    weighted: bool = False, model: str = "hinge",
                    ) -> dict[Any, TransitionFit | StepFit | str]:
    """Fit of ``B`` against acceleration for each confinement group: ``model="hinge"``
    (:func:`fit_transition`) or ``"step"`` (:func:`fit_step`).

    Returns ``{group value: fit}``, or the reason (a string) for a group where the fit
    cannot run (fewer than ``min_runs`` runs, or too few distinct accelerations).
    ``weighted=True`` weighs runs by ``1 / se_B_hac_m^2`` (relative weights); the default
    weighs them equally, as the scatter between runs is usually larger than each run's own
    error.
    """
    fitter = {"hinge": fit_transition, "step": fit_step}.get(model)
    if fitter is None:
        raise ValueError(f"model must be 'hinge' or 'step', got {model!r}")
    out: dict[Any, TransitionFit | StepFit | str] = {}
    for key, group in _groups(_usable(summaries, acc_key), group_key).items():
        if len(group) < min_runs:
            out[key] = f"{len(group)} run(s) with a log-law fit, the {model} needs {min_runs}"
            continue
        acc = np.array([s[acc_key] for s in group], dtype=float)
        B = np.array([s["B_m"] for s in group], dtype=float)
        kwargs = {}
        if weighted:
            se = np.array([s.get("se_B_hac_m") or np.nan for s in group], dtype=float)
            if np.all(np.isfinite(se) & (se > 0)):
                kwargs["se_B"] = se
        try:
            out[key] = fitter(acc, B, **kwargs)
        except ValueError as exc:
            out[key] = str(exc)
    return out
