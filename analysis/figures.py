"""Figures of the paper's section 3, drawn from recordings (matplotlib, no display needed).

Every ``plot_*`` function builds and returns its own :class:`matplotlib.figure.Figure`
(created without ``pyplot``, so nothing is kept in a global figure list and no GUI backend
is touched); save it with ``fig.savefig(path)`` or :func:`save`. The same functions draw the
figures of ``tigrain analyze`` and of the notebooks in ``analysis/notebooks/``.

| function | paper figure | what it shows |
| --- | --- | --- |
| :func:`plot_settlement` | section 2.3 | ``h(n)`` per cycle with the log-law fit ``A + B ln n`` |
| :func:`plot_permanent_contacts` | ``filtre`` | ``h(t)``, ``z(t)`` and their cycle averages ``h(n)``, ``z(n)`` |
| :func:`plot_response` | ``Acc`` | settlement and contact count against cycles, several runs |
| :func:`plot_model_estimates` | ``causality`` | ``h``, ``z`` and the estimates of ``autoreg_1``, ``autoreg_2`` |
| :func:`plot_B_acceleration` | ``ouv_B_Acc`` | ``B`` against peak acceleration, hinge fit per confinement |
| :func:`plot_field_maps` | ``sample_contact_density`` | coordination and solid-fraction maps |
| :func:`plot_openings` | ``sample_contact_density`` (a) | where contacts opened |
| :func:`plot_residual_displacement` | ``BC`` (b) | residual vertical displacement of each grain |

Units on the plots: settlement and ``B`` in mm, accelerations in g, positions in mm.
Runs are anything with the reader's interface (``analysis.io.load_run(path)``); missing
entities give empty panels with a note instead of an exception where that makes sense.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from .causality import GrangerResult, design_matrices
from tigrain.io.fields import MapGrid, default_cell
from .io import Field
from .settlement import LawFit, StepFit, TransitionFit, fit_log_law, fit_step, fit_transition
from .summary import cycle_series

__all__ = [
    "CONFINEMENT_LABELS",
    "run_label",
    "cycle_series",
    "paired_cycles",
    "plot_settlement",
    "plot_permanent_contacts",
    "plot_response",
    "model_estimates",
    "plot_model_estimates",
    "group_label",
    "transition_fits",
    "plot_B_acceleration",
    "grain_maps",
    "residual_displacement",
    "field_maps",
    "plot_field_maps",
    "plot_openings",
    "plot_residual_displacement",
    "save",
]

MM = 1e3  # m -> mm

#: ``sleeper.width_fraction`` -> name of the confinement in the paper.
CONFINEMENT_LABELS: dict[float, str] = {0.5: "partially confined", 1.0: "fully confined"}

#: Field names looked up in ``run.fields()`` before a map is computed from the grain frames.
FIELD_NAMES: dict[str, tuple[str, ...]] = {
    "coordination": ("coordination", "coordination_number"),
    "solid_fraction": ("solid_fraction", "density", "packing_fraction"),
    "residual_displacement": ("residual_displacement", "residual_dy", "displacement_y"),
}


# ---------------------------------------------------------------------------------------------
# Small helpers
# ---------------------------------------------------------------------------------------------


def _figure(width: float, height: float) -> Figure:
    return Figure(figsize=(width, height), layout="constrained")


def save(fig: Figure, path: str | os.PathLike[str], dpi: int = 120) -> str:
    """Write ``fig`` to ``path`` (format from the suffix) and return the path as a string."""
    fig.savefig(path, dpi=dpi)
    return os.fspath(path)


def _scene(run) -> dict[str, Any]:
    return dict(getattr(run, "scene", {}) or {})


def _frequency(run) -> float | None:
    f = _scene(run).get("load.frequency")
    return float(f) if f else None


def run_label(run) -> str:
    """Short legend label: scene name, ``f``, ``dF`` and the confinement when known."""
    s = _scene(run)
    parts = []
    if s.get("load.frequency") is not None:
        parts.append(f"{float(s['load.frequency']):g} Hz")
    if s.get("load.dF") is not None:
        parts.append(f"dF {float(s['load.dF']):g} N")
    wf = s.get("sleeper.width_fraction")
    if wf is not None:
        parts.append(f"w {float(wf):g}")
    name = s.get("name") or os.path.splitext(os.path.basename(str(getattr(run, "path", ""))))[0]
    return f"{name} ({', '.join(parts)})" if parts else str(name)


def _time_series(run, path: str) -> tuple[np.ndarray, np.ndarray]:
    try:
        t, x = run.series(path)
    except KeyError:
        return np.zeros(0), np.zeros(0)
    return np.asarray(t, dtype=np.float64), np.asarray(x, dtype=np.float64)


def paired_cycles(run) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(n, h, z)``: settlement (m) and permanent contacts on the cycles both hold."""
    n_h, h = cycle_series(run, "/cycles/settlement")
    n_z, z = cycle_series(run, "/cycles/permanent_contacts")
    common, ih, iz = np.intersect1d(n_h, n_z, return_indices=True)
    return common, h[ih], z[iz]


def _as_runs(runs) -> list:
    if isinstance(runs, (list, tuple)):
        return list(runs)
    return [runs]


def _note(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=9,
            color="0.4", wrap=True)


# ---------------------------------------------------------------------------------------------
# Settlement and contacts per cycle
# ---------------------------------------------------------------------------------------------


def plot_settlement(runs, n_min: float = 1, fits: Sequence[LawFit | None] | None = None,
                    labels: Sequence[str] | None = None) -> Figure:
    """Cycle-averaged settlement ``h(n)`` with the log law ``h = A + B ln n``.

    Left: against the cycle number; right: against ``ln n``, where the law is a straight
    line. ``runs`` is one run or a list; ``fits`` (one per run, optional) replaces the fit
    over ``n >= n_min`` done here. A run whose fit fails is drawn without a line, the
    reason in its legend entry.
    """
    runs = _as_runs(runs)
    fig = _figure(10, 4)
    ax_n, ax_ln = fig.subplots(1, 2)
    for k, run in enumerate(runs):
        n, h = cycle_series(run, "/cycles/settlement")
        label = labels[k] if labels is not None else run_label(run)
        color = f"C{k % 10}"
        fit = fits[k] if fits is not None else None
        reason = None
        if fit is None:
            try:
                fit = fit_log_law(n, h, n_min=n_min)
            except ValueError as exc:
                reason = str(exc)
        for ax, x in ((ax_n, n), (ax_ln, np.log(np.maximum(n, 1)))):
            ax.plot(x, h * MM, "o", ms=3, color=color,
                    label=label if reason is None else f"{label}: no fit ({reason})")
        if fit is not None:
            nn = np.linspace(max(float(fit.n.min()), 1.0), float(fit.n.max()), 200)
            text = (f"A = {fit.A * MM:.4g} mm, B = {fit.B * MM:.4g} \u00b1 "
                    f"{fit.se_B_hac * MM:.2g} mm (HAC), r\u00b2 = {fit.r2:.3f}")
            for ax, x in ((ax_n, nn), (ax_ln, np.log(nn))):
                ax.plot(x, fit.predict(nn) * MM, "--", color=color, lw=1.2,
                        label=text if ax is ax_n else None)
    ax_n.set_xlabel("cycle n")
    ax_ln.set_xlabel("ln n")
    for ax in (ax_n, ax_ln):
        ax.set_ylabel("settlement h (mm)")
        ax.grid(alpha=0.3)
    ax_n.legend(fontsize=7, loc="best")
    ax_n.set_title("settlement per cycle, log law h = A + B ln n", fontsize=10)
    ax_ln.set_title(f"fit window n \u2265 {n_min:g}", fontsize=10)
    if not any(cycle_series(r, "/cycles/settlement")[0].size for r in runs):
        _note(ax_n, "no per-cycle settlement in the recording")
    return fig


def plot_permanent_contacts(run, max_cycles: float | None = None) -> Figure:
    """Paper figure ``filtre``: settlement and permanent contacts, raw and cycle-averaged.

    Top: ``h(t)`` (thin) and ``h(n) = <h(t)>`` over each cycle (markers, at the cycle's
    centre); bottom: the permanent contacts ``z(t)`` and ``z(n)``. The time axis is in
    cycles ``t f`` from the load start; ``max_cycles`` limits it.
    """
    f = _frequency(run) or 1.0
    fig = _figure(9, 5.5)
    ax_h, ax_z = fig.subplots(2, 1, sharex=True)
    for ax, series, cycles, scale, ylabel in (
        (ax_h, "/sleeper/settlement", "/cycles/settlement", MM, "settlement h (mm)"),
        (ax_z, "/contacts/permanent", "/cycles/permanent_contacts", 1.0, "permanent contacts z"),
    ):
        t, x = _time_series(run, series)
        keep = t >= 0
        if max_cycles is not None:
            keep &= t * f <= max_cycles
        ax.plot(t[keep] * f, x[keep] * scale, lw=0.6, color="0.6", label=f"{series} (raw)")
        n, xn = cycle_series(run, cycles)
        if max_cycles is not None:
            xn, n = xn[n <= max_cycles], n[n <= max_cycles]
        ax.plot(n - 0.5, xn * scale, "o-", ms=3, lw=1, color="C3", label=f"{cycles} (cycle average)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
        if not t.size and not n.size:
            _note(ax, f"{series} and {cycles} not in the recording")
    ax_z.set_xlabel("cycles (t f)" if _frequency(run) else "time (s)")
    ax_h.set_title(f"settlement and permanent contacts per cycle: {run_label(run)}", fontsize=10)
    return fig


def plot_response(runs, max_cycles: float = 25, labels: Sequence[str] | None = None) -> Figure:
    """Paper figure ``Acc``: settlement ``h(t)`` and contact counts against cycles, several runs.

    Top: settlement; bottom: active grain-grain contacts (solid, they follow the load) and
    permanent contacts (dashed). The paper limits it to about 25 cycles for clarity.
    """
    runs = _as_runs(runs)
    fig = _figure(9, 6)
    ax_h, ax_c = fig.subplots(2, 1, sharex=True)
    for k, run in enumerate(runs):
        f = _frequency(run) or 1.0
        color = f"C{k % 10}"
        label = labels[k] if labels is not None else run_label(run)
        t, h = _time_series(run, "/sleeper/settlement")
        keep = (t >= 0) & (t * f <= max_cycles)
        ax_h.plot(t[keep] * f, h[keep] * MM, lw=0.8, color=color, label=label)
        t, c = _time_series(run, "/contacts/count")
        keep = (t >= 0) & (t * f <= max_cycles)
        ax_c.plot(t[keep] * f, c[keep], lw=0.6, color=color, label=f"{label}: all")
        t, z = _time_series(run, "/contacts/permanent")
        keep = (t >= 0) & (t * f <= max_cycles)
        ax_c.plot(t[keep] * f, z[keep], "--", lw=0.8, color=color, label=f"{label}: permanent")
    ax_h.set_ylabel("settlement h (mm)")
    ax_c.set_ylabel("contacts")
    ax_c.set_xlabel("cycles (t f)")
    for ax in (ax_h, ax_c):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    ax_h.set_title("response: settlement and number of contacts against cycles", fontsize=10)
    return fig


# ---------------------------------------------------------------------------------------------
# Causality models (figure ``causality``)
# ---------------------------------------------------------------------------------------------


def _lstsq_fitted(X: np.ndarray, y: np.ndarray) -> np.ndarray:
    scale = np.sqrt(np.sum(X**2, axis=0))
    scale[scale == 0] = 1.0
    coef, *_ = np.linalg.lstsq(X / scale, y, rcond=None)
    return (X / scale) @ coef


def model_estimates(h, z, lags: int, result: GrangerResult | None = None,
                    first_cycle: int = 1) -> dict[str, np.ndarray]:
    """One-step estimates of ``h`` and ``z`` by the unrestricted and restricted models.

    With a :class:`~analysis.causality.GrangerResult` (of these ``h``, ``z``), the estimates
    are its own: data minus the residuals it compared (so OLS fits, or RLS a-priori /
    a-posteriori estimates, whatever the test used). Without one, both models are fitted by
    least squares on :func:`analysis.causality.design_matrices` (trends ``1, ln i, i`` in
    every equation).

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


def plot_model_estimates(h, z, lags: int, result: GrangerResult | None = None,
                         first_cycle: int = 1, title: str | None = None) -> Figure:
    """Paper figure ``causality``: data ("in") and the estimates of models 1 and 2.

    Left column: ``h`` (mm) and ``z`` with the estimates of ``autoreg_1`` (subscript 1) and
    ``autoreg_2`` (subscript 2), see :func:`model_estimates`; right column: the residuals
    ``eps = in - 1`` and ``e = in - 2``, whose variances the causality measure compares.
    """
    est = model_estimates(h, z, lags, result=result, first_cycle=first_cycle)
    n = est["cycles"]
    fig = _figure(11, 6)
    axes = fig.subplots(2, 2, sharex=True)
    for row, (s, scale, unit) in enumerate((("h", MM, " (mm)"), ("z", 1.0, ""))):
        ax, ax_r = axes[row]
        ax.plot(n, est[f"{s}_in"] * scale, "-", color="k", lw=1.4, label=f"{s}_in (simulation)")
        ax.plot(n, est[f"{s}_1"] * scale, "--", color="C0", lw=1.1, label=f"{s}_1 (model 1, autoreg_1)")
        ax.plot(n, est[f"{s}_2"] * scale, ":", color="C3", lw=1.3, label=f"{s}_2 (model 2, autoreg_2)")
        ax.set_ylabel(f"{s}{unit}")
        ax.legend(fontsize=7, loc="best")
        r1 = (est[f"{s}_in"] - est[f"{s}_1"]) * scale
        r2 = (est[f"{s}_in"] - est[f"{s}_2"]) * scale
        ax_r.plot(n, r1, "-", color="C0", lw=0.9, label=f"eps_{s} = {s}_in - {s}_1 (rms {np.sqrt(np.mean(r1**2)):.3g})")
        ax_r.plot(n, r2, "-", color="C3", lw=0.9, alpha=0.8, label=f"e_{s} = {s}_in - {s}_2 (rms {np.sqrt(np.mean(r2**2)):.3g})")
        ax_r.axhline(0, color="0.5", lw=0.6)
        ax_r.set_ylabel(f"residual {s}{unit}")
        ax_r.legend(fontsize=7, loc="best")
        for a in (ax, ax_r):
            a.grid(alpha=0.3)
    axes[1, 0].set_xlabel("cycle i")
    axes[1, 1].set_xlabel("cycle i")
    if title is None:
        title = f"models autoreg_1 (1) and autoreg_2 (2), l = {lags}"
        if result is not None:
            title += (f"; {result.reading} reading: F = {result.F:.4g}, "
                      f"chi2_{result.df}({1 - result.alpha:g}) = {result.critical:.4g}, "
                      f"{'reject' if result.reject else 'do not reject'} H0 [{result.method}"
                      + (f", {result.errors} errors, burn-in {result.burn_in}" if result.method == "rls" else "")
                      + "]")
    fig.suptitle(title, fontsize=10)
    return fig


# ---------------------------------------------------------------------------------------------
# Settlement speed against acceleration (figure ``ouv_B_Acc``)
# ---------------------------------------------------------------------------------------------


def group_label(value) -> str:
    if value is None:
        return "confinement unknown"
    for k, name in CONFINEMENT_LABELS.items():
        if abs(float(value) - k) < 1e-9:
            return f"{name} (width fraction {float(value):g})"
    return f"width fraction {float(value):g}"


def _groups(summaries: Sequence[Mapping[str, Any]], group_key: str | None) -> dict[Any, list]:
    out: dict[Any, list] = {}
    for s in summaries:
        key = s.get(group_key) if group_key else None
        key = None if key is None else round(float(key), 9)
        out.setdefault(key, []).append(s)
    return dict(sorted(out.items(), key=lambda kv: (kv[0] is None, kv[0] or 0.0)))


def _usable(summaries, acc_key: str) -> list[Mapping[str, Any]]:
    return [s for s in summaries
            if s.get("B") is not None and s.get(acc_key) is not None
            and np.isfinite(s["B"]) and np.isfinite(s[acc_key])]


#: Axis labels of the summary's accelerations (:func:`analysis.summary.summarize_run`).
ACC_LABELS = {
    "acc_harmonic_g": "sleeper acceleration amplitude at the load frequency (median over cycles), g",
    "acc_median_g": "peak sleeper acceleration (median over cycles of the peak |a|), g",
    "acc_max_g": "peak sleeper acceleration (maximum over cycles), g",
}


def transition_fits(summaries: Sequence[Mapping[str, Any]], acc_key: str = "acc_harmonic_g",
                    group_key: str | None = "width_fraction", min_runs: int = 4,
                    weighted: bool = False, model: str = "hinge",
                    ) -> dict[Any, TransitionFit | StepFit | str]:
    """Fit of ``B`` against acceleration for each confinement group: ``model="hinge"``
    (:func:`analysis.settlement.fit_transition`) or ``"step"``
    (:func:`analysis.settlement.fit_step`).

    Returns ``{group value: fit}``, or the reason (a string) for a group where the fit
    cannot run (fewer than ``min_runs`` runs, or too few distinct accelerations).
    ``weighted=True`` weighs runs by ``1 / se_B_hac^2`` (relative weights); the default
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
        B = np.array([s["B"] for s in group], dtype=float)
        kwargs = {}
        if weighted:
            se = np.array([s.get("se_B_hac") or np.nan for s in group], dtype=float)
            if np.all(np.isfinite(se) & (se > 0)):
                kwargs["se_B"] = se
        try:
            out[key] = fitter(acc, B, **kwargs)
        except ValueError as exc:
            out[key] = str(exc)
    return out


def plot_B_acceleration(summaries: Sequence[Mapping[str, Any]], acc_key: str = "acc_harmonic_g",
                        group_key: str | None = "width_fraction",
                        fits: Mapping[Any, TransitionFit | str] | None = None,
                        transition: bool = True, min_runs: int = 4,
                        reference_g: float | None = 1.4,
                        steps: Mapping[Any, StepFit | str] | None = None) -> Figure:
    """Paper figure ``ouv_B_Acc``: settlement speed ``B`` (mm) against acceleration (g).

    ``summaries`` are :func:`analysis.summary.summarize_run` dicts (``B``, ``se_B_hac`` in m,
    the acceleration under ``acc_key``: ``acc_harmonic_g`` by default, the median over
    cycles of the load-frequency amplitude of the sleeper's acceleration). Runs are grouped by ``group_key`` (the sleeper width fraction:
    0.5 partially, 1.0 fully confined); error bars are the Newey-West errors of ``B``. With
    ``transition`` and at least ``min_runs`` runs in a group, its hinge fit
    (:func:`transition_fits`, or ``fits``) is drawn with the breakpoint and its interval;
    ``steps`` (``transition_fits(..., model="step")``) adds each group's step fit, dotted,
    with its threshold's bootstrap interval. ``reference_g`` marks the paper's transition (1.4 g); None leaves it out.
    """
    usable = _usable(summaries, acc_key)
    if fits is None and transition:
        fits = transition_fits(usable, acc_key=acc_key, group_key=group_key, min_runs=min_runs)
    fits = fits or {}
    fig = _figure(7.5, 5)
    ax = fig.subplots()
    markers = "osD^v<>"
    for k, (key, group) in enumerate(_groups(usable, group_key).items()):
        color = f"C{k % 10}"
        acc = np.array([s[acc_key] for s in group], dtype=float)
        B = np.array([s["B"] for s in group], dtype=float) * MM
        se = np.array([s.get("se_B_hac") if s.get("se_B_hac") is not None else np.nan
                       for s in group], dtype=float) * MM
        fit = fits.get(key)
        label = f"{group_label(key)}: {len(group)} run(s)"
        if isinstance(fit, str) and transition:
            label += f"; no hinge fit ({fit})"
        ax.errorbar(acc, B, yerr=np.where(np.isfinite(se), se, 0.0), fmt=markers[k % len(markers)],
                    color=color, ms=5, capsize=2, label=label)
        if isinstance(fit, TransitionFit):
            aa = np.linspace(acc.min(), acc.max(), 200)
            lo, hi = fit.breakpoint_interval
            ax.plot(aa, fit.predict(aa) * MM, "-", color=color, lw=1.2,
                    label=(f"hinge: a_c = {fit.breakpoint:.3g} g ({100 * fit.level:.0f} %: "
                           f"{lo:.3g}-{hi:.3g}{', at bound' if fit.interval_at_bound else ''}); "
                           f"slopes {fit.slope_below * MM:.3g} / {fit.slope_above * MM:.3g} mm/g"))
            ax.axvline(fit.breakpoint, color=color, lw=0.8, ls="--")
            ax.axvspan(lo, hi, color=color, alpha=0.08)
        step = (steps or {}).get(key)
        if isinstance(step, StepFit):
            aa = np.sort(np.concatenate((np.linspace(acc.min(), acc.max(), 200),
                                         [step.threshold, np.nextafter(step.threshold, -np.inf)])))
            lo, hi = step.threshold_interval
            interval = (f"; {100 * step.level:.0f} %: {lo:.3g}-{hi:.3g}"
                        if np.isfinite(lo) else "")
            ax.plot(aa, step.predict(aa) * MM, ":", color=color, lw=1.6,
                    label=(f"step: at {step.threshold:.3g} g (gap {step.gap[0]:.3g}-"
                           f"{step.gap[1]:.3g}{interval}); B {step.level_below * MM:.3g} / "
                           f"{step.level_above * MM:.3g} mm"))
    if reference_g is not None and usable:
        ax.axvline(reference_g, color="0.5", lw=0.8, ls=":", label=f"paper: transition near {reference_g:g} g")
    ax.set_xlabel(ACC_LABELS.get(acc_key, f"{acc_key} (g)"))
    ax.set_ylabel("settlement speed B (mm per e-fold of cycles)")
    ax.grid(alpha=0.3)
    ax.set_title("settlement speed against acceleration", fontsize=10)
    if usable:
        ax.legend(fontsize=7, loc="best")
    else:
        _note(ax, "no run with both a log-law fit and an acceleration")
    return fig


# ---------------------------------------------------------------------------------------------
# Maps from the grain frames (figures ``sample_contact_density`` and ``BC``)
# ---------------------------------------------------------------------------------------------


def _polygon_area(v: np.ndarray) -> float:
    x, y = v[:, 0], v[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _loading_frames(t: np.ndarray, max_frames: int | None) -> np.ndarray:
    idx = np.flatnonzero(t >= 0)
    if idx.size == 0:
        idx = np.arange(t.size)
    if max_frames is not None and idx.size > max_frames:
        idx = idx[np.unique(np.linspace(0, idx.size - 1, max_frames).round().astype(int))]
    return idx


def _outlines(verts: np.ndarray, nverts: np.ndarray, pos: np.ndarray, ang: np.ndarray) -> list[np.ndarray]:
    c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
    vx, vy = verts[..., 0], verts[..., 1]
    x = pos[:, 0:1] + c * vx - s * vy
    y = pos[:, 1:2] + s * vx + c * vy
    return [np.stack([x[i, : nverts[i]], y[i, : nverts[i]]], axis=-1) for i in range(len(nverts))]


def _counts_from_segments(segments: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Grain-grain contacts per grain from centroid-to-centroid segments (float32 ends)."""
    count = np.zeros(len(pos), dtype=np.int64)
    if len(segments) == 0:
        return count
    ends = segments.reshape(-1, 2)
    d2 = ((ends[:, None, :] - pos[None, :, :]) ** 2).sum(-1)
    np.add.at(count, np.argmin(d2, axis=1), 1)
    return count


def grain_maps(run, cell: float | None = None, max_frames: int | None = None,
               samples_per_cell: int = 8) -> dict[str, Field]:
    """Coordination and solid-fraction maps, averaged over the frames of the loading phase.

    Used when the recording has no ``/fields``. The container ``[0, width] x [0, top]`` (top:
    highest grain vertex over the frames used) is cut into square cells of side ``cell``
    (default 1.5 equivalent grain diameters, from the polygon areas), whole cells across
    the width. In each cell and frame:

    * ``coordination``: mean contacts per grain over the grains whose centroid is in the
      cell (the per-grain ``contact_count`` of ``/grains/pose``, which counts grain and
      boundary contacts; else grain-grain contacts from the ``/world/contacts`` segments);
      NaN where no grain is;
    * ``solid_fraction``: the fraction of ``samples_per_cell^2`` regularly spaced points of
      the cell that lie inside a grain.

    Both are then averaged over the frames at ``t >= 0`` (all frames if none),
    ``max_frames`` of them evenly spaced when given. Returns ``{"coordination": Field,
    "solid_fraction": Field}`` (:class:`analysis.io.Field`, static, row 0 at the bottom).
    """
    t, pos, ang = run.grain_frames()
    if len(t) == 0:
        raise ValueError("the recording has no grain frames (/grains/pose)")
    verts, nverts = run.grain_shapes()
    width = float(run.geometry()["container_width"])
    idx = _loading_frames(np.asarray(t), max_frames)
    areas = np.array([_polygon_area(verts[i, : nverts[i]]) for i in range(len(nverts))])
    if cell is None:
        cell = default_cell(areas)
    outlines_by_frame = [_outlines(verts, nverts, pos[k], ang[k]) for k in idx]
    top = max(float(o[:, 1].max()) for frame in outlines_by_frame for o in frame)
    grid = MapGrid(width, top, cell, samples_per_cell)

    counts = None
    try:
        tc, cc = run.grain_contact_counts()
        if len(tc) == len(t):
            counts = np.asarray(cc)
    except KeyError:
        counts = None
    segments = None
    if counts is None:
        try:
            ts, segments = run.contact_frames()
            if len(ts) != len(t):
                segments = None
        except KeyError:
            segments = None

    for k, frame in zip(idx, outlines_by_frame):
        p = pos[k]
        if counts is not None:
            ck = counts[k]
        elif segments is not None:
            ck = _counts_from_segments(np.asarray(segments[k]), p)
        else:
            ck = None
        grid.add(frame, p, ck)
    coord, extent = grid.coordination(), grid.extent
    solid = grid.solid_fraction()
    return {
        "coordination": Field("coordination", coord, extent, None, "contacts per grain"),
        "solid_fraction": Field("solid_fraction", solid, extent, None, "1"),
    }


def _recorded_field(run, kind: str) -> Field | None:
    try:
        fields = run.fields()
    except (KeyError, ValueError):
        return None
    for name in FIELD_NAMES[kind]:
        if name in fields:
            return fields[name]
    return None


def _static_values(field: Field) -> np.ndarray:
    """A field's map: itself if static, else the mean over its times ``t >= 0``."""
    v = np.asarray(field.values, dtype=np.float64)
    if v.ndim == 3:
        t = np.asarray(field.t) if field.t is not None else np.zeros(len(v))
        keep = t >= 0 if np.any(t >= 0) else np.ones(len(v), dtype=bool)
        v = np.nanmean(v[keep], axis=0)
    return v


def _draw_container(ax, run, frame: int = -1) -> None:
    try:
        g = run.geometry()
    except KeyError:
        return
    W = g["container_width"] * MM
    ax.axvline(W, color="k", lw=1.5)
    ax.axhline(0, color="k", lw=1.5)
    ax.axvline(0, color="C0", lw=1.0, ls="--")
    if "sleeper_width" in g:
        try:
            _, ys = run.sleeper_frames()
            y = float(ys[frame]) * MM
        except (KeyError, IndexError):
            return
        ax.add_patch(Rectangle((0, y), g["sleeper_width"] * MM, g["sleeper_height"] * MM,
                               facecolor="0.75", edgecolor="k", lw=1))


def field_maps(run, **grain_maps_kw) -> tuple[dict[str, Field], str]:
    """``({"coordination": Field, "solid_fraction": Field}, source)``: the maps to draw.

    The recording's ``/fields`` when it has them (a field logged at several times is
    averaged over ``t >= 0``), else :func:`grain_maps` (keyword arguments go there).
    Every returned field is static (``values`` of shape (ny, nx)); ``source`` says where
    the maps came from.
    """
    maps: dict[str, Field] = {}
    for kind in ("coordination", "solid_fraction"):
        rec = _recorded_field(run, kind)
        if rec is not None:
            maps[kind] = Field(kind, _static_values(rec), np.asarray(rec.extent), None, rec.unit)
    if len(maps) == 2:
        return maps, "recorded fields"
    computed = grain_maps(run, **grain_maps_kw)
    for kind in ("coordination", "solid_fraction"):
        maps.setdefault(kind, computed[kind])
    return maps, "computed from the grain frames (mean over the loading phase)"


def plot_field_maps(run, maps: Mapping[str, Field] | None = None, source: str | None = None,
                    **grain_maps_kw) -> Figure:
    """Paper figure ``sample_contact_density``: coordination (a) and solid fraction (b) maps.

    ``maps`` as returned by :func:`field_maps` (computed here when None; keyword arguments
    go to :func:`grain_maps`). The sleeper (grey, at its last position), the side wall
    (black) and the symmetry plane (dashed) are drawn over the maps.
    """
    if maps is None:
        maps, source = field_maps(run, **grain_maps_kw)
    fig = _figure(11, 4.8)
    axes = fig.subplots(1, 2)
    for ax, kind, title, cmap in ((axes[0], "coordination", "(a) coordination number", "viridis"),
                                  (axes[1], "solid_fraction", "(b) solid fraction", "cividis")):
        field = maps[kind]
        values = _static_values(field)
        x0, x1, y0, y1 = (float(e) * MM for e in field.extent)
        im = ax.imshow(values, origin="lower", extent=(x0, x1, y0, y1), cmap=cmap,
                       interpolation="nearest", aspect="equal")
        fig.colorbar(im, ax=ax, shrink=0.85, label=field.unit or kind)
        _draw_container(ax, run)
        ax.set_xlim(min(x0, 0) - 1, x1 + 1)
        ax.set_ylim(min(y0, 0) - 1, max(y1, ax.get_ylim()[1]))
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
    fig.suptitle(f"{run_label(run)}" + (f": {source}" if source else ""), fontsize=9)
    return fig


def plot_openings(run, cell: float | None = None) -> Figure:
    """Where contacts opened during the loading: openings per cell and per cycle.

    The paper (figure ``sample_contact_density`` and section 2.3) finds them concentrated
    between the sleeper's edge and the wall. Cells as in :func:`grain_maps` (``cell`` in
    m; default 1.5 equivalent grain diameters).
    """
    t, p, _ = run.openings()
    fig = _figure(6.5, 5)
    ax = fig.subplots()
    width = float(run.geometry()["container_width"])
    if cell is None:
        verts, nverts = run.grain_shapes()
        area = np.mean([_polygon_area(verts[i, : nverts[i]]) for i in range(len(nverts))])
        cell = 1.5 * 2.0 * math.sqrt(area / math.pi)
    nx = max(1, int(round(width / cell)))
    cell = width / nx
    keep = t >= 0
    p = p[keep]
    if p.size == 0:
        _note(ax, "no contact openings recorded")
    else:
        f = _frequency(run)
        cycles = (t[keep].max() * f) if f else None
        ny = max(1, int(math.ceil(p[:, 1].max() / cell)))
        H, _, _ = np.histogram2d(p[:, 1], p[:, 0], bins=(ny, nx), range=((0, ny * cell), (0, nx * cell)))
        unit = "openings per cell"
        if cycles:
            H = H / max(cycles, 1e-12)
            unit += " per cycle"
        im = ax.imshow(H, origin="lower", extent=(0, nx * cell * MM, 0, ny * cell * MM),
                       cmap="magma", interpolation="nearest", aspect="equal")
        fig.colorbar(im, ax=ax, shrink=0.85, label=unit)
    _draw_container(ax, run)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(f"contact openings ({int(keep.sum())}): {run_label(run)}", fontsize=9)
    return fig


def residual_displacement(run) -> tuple[list[np.ndarray], np.ndarray, tuple[float, float]]:
    """Residual vertical displacement of each grain over the loading phase.

    ``(outlines, dy, (t0, t1))``: the grain outlines (m) of the last frame, ``dy = y(last) -
    y(first)`` per grain in m (up positive), where the first frame is the first at ``t >= 0``
    (the load start; the first frame of all if none), and the two times.
    """
    t, pos, ang = run.grain_frames()
    if len(t) == 0:
        raise ValueError("the recording has no grain frames (/grains/pose)")
    t = np.asarray(t)
    k0 = int(np.argmax(t >= 0)) if np.any(t >= 0) else 0
    verts, nverts = run.grain_shapes()
    outlines = _outlines(verts, nverts, pos[-1], ang[-1])
    return outlines, pos[-1, :, 1] - pos[k0, :, 1], (float(t[k0]), float(t[-1]))


def plot_residual_displacement(run) -> Figure:
    """Paper figure ``BC`` (b): residual vertical displacement of the grains (mm, up positive).

    The recording's ``/fields/residual_displacement`` map when present; else each grain's
    outline at the last frame, coloured by its displacement since the load start
    (:func:`residual_displacement`).
    """
    fig = _figure(6.5, 5.5)
    ax = fig.subplots()
    field = _recorded_field(run, "residual_displacement")
    if field is not None:
        x0, x1, y0, y1 = (float(e) * MM for e in field.extent)
        values = np.asarray(field.values)[-1] if np.ndim(field.values) == 3 else field.values
        im = ax.imshow(np.asarray(values) * (MM if field.unit == "m" else 1.0), origin="lower",
                       extent=(x0, x1, y0, y1), cmap="viridis", aspect="equal")
        fig.colorbar(im, ax=ax, shrink=0.85, label="residual vertical displacement (mm)"
                     if field.unit == "m" else f"residual displacement ({field.unit})")
        subtitle = "recorded field"
    else:
        outlines, dy, (t0, t1) = residual_displacement(run)
        coll = PolyCollection([o * MM for o in outlines], array=dy * MM, cmap="viridis",
                              edgecolors="k", linewidths=0.3)
        ax.add_collection(coll)
        fig.colorbar(coll, ax=ax, shrink=0.85, label="residual vertical displacement (mm), up +")
        allv = np.concatenate(outlines) * MM
        ax.set_xlim(min(0.0, allv[:, 0].min()) - 1, allv[:, 0].max() + 1)
        ax.set_ylim(-1, allv[:, 1].max() + 1)
        f = _frequency(run)
        span = f"t = {t0:.3g} .. {t1:.3g} s" + (f" ({(t1 - t0) * f:.3g} cycles)" if f else "")
        subtitle = f"grain displacement over {span}; min {dy.min() * MM:.3g}, max {dy.max() * MM:.3g} mm"
    _draw_container(ax, run)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(f"{run_label(run)}\n{subtitle}", fontsize=9)
    return fig
