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

This module only draws. What the figures show is computed elsewhere, and those names are
re-exported here for older callers: :func:`transition_fits`, :func:`group_label` and
:data:`CONFINEMENT_LABELS` from :mod:`analysis.transition`; :func:`grain_maps`,
:func:`field_maps` and :func:`residual_displacement` from :mod:`analysis.fields`;
:func:`model_estimates` from :mod:`analysis.causality`; :func:`cycle_series` and
:func:`paired_cycles` from :mod:`analysis.summary`.

Units on the plots: settlement and ``B`` in mm, accelerations in g, positions in mm.
Runs are anything with the reader's interface (``analysis.io.load_run(path)``); missing
entities give empty panels with a note instead of an exception where that makes sense.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from .causality import GrangerResult
from .causality import model_estimates  # re-exported: defined in analysis.causality
from .fields import _recorded_field, _static_values, openings_map
from .fields import field_maps, grain_maps, residual_displacement  # re-exported: defined in analysis.fields
from .io import Field
from .settlement import LawFit, fit_log_law
from .summary import cycle_series, paired_cycles  # re-exported: defined in analysis.summary
from .transition import StepFit, TransitionFit, _groups, _usable
from .transition import CONFINEMENT_LABELS, group_label, transition_fits  # re-exported: defined in analysis.transition
from tigrain.io.schema import CYCLE_PATHS, SAMPLE_PATHS

__all__ = [
    "run_label",
    "plot_settlement",
    "plot_permanent_contacts",
    "plot_response",
    "plot_model_estimates",
    "plot_B_acceleration",
    "plot_field_maps",
    "plot_openings",
    "plot_residual_displacement",
    "save",
    # re-exported: defined in analysis.transition
    "CONFINEMENT_LABELS",
    "group_label",
    "transition_fits",
    # re-exported: defined in analysis.fields
    "grain_maps",
    "field_maps",
    "residual_displacement",
    # re-exported: defined in analysis.causality
    "model_estimates",
    # re-exported: defined in analysis.summary
    "cycle_series",
    "paired_cycles",
]

MM = 1e3  # m -> mm


# ---------------------------------------------------------------------------------------------
# Small helpers
# ---------------------------------------------------------------------------------------------


#: Colour-bar labels of the maps, in words with their unit.
FIELD_LABELS = {
    "coordination": "coordination: contacts per grain",
    "solid_fraction": "solid fraction: grains' area / cell area",
}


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
        n, h = cycle_series(run, CYCLE_PATHS["settlement"])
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
            text = (f"A = {fit.A * MM:.4g} \u00b1 {fit.se_A_hac * MM:.2g} mm, "
                    f"B = {fit.B * MM:.4g} \u00b1 {fit.se_B_hac * MM:.2g} mm (HAC), "
                    f"r\u00b2 = {fit.r2:.3f}")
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
    if not any(cycle_series(r, CYCLE_PATHS["settlement"])[0].size for r in runs):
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
    for ax, series, cycles, scale, ylabel, name in (
        (ax_h, SAMPLE_PATHS["settlement"], CYCLE_PATHS["settlement"], MM, "settlement h (mm)",
         "h"),
        (ax_z, SAMPLE_PATHS["permanent"], CYCLE_PATHS["permanent_contacts"], 1.0,
         "permanent contacts z", "z"),
    ):
        t, x = _time_series(run, series)
        keep = t >= 0
        if max_cycles is not None:
            keep &= t * f <= max_cycles
        ax.plot(t[keep] * f, x[keep] * scale, lw=0.6, color="0.6",
                label=f"{name}(t), every sample")
        n, xn = cycle_series(run, cycles)
        if max_cycles is not None:
            xn, n = xn[n <= max_cycles], n[n <= max_cycles]
        ax.plot(n - 0.5, xn * scale, "o-", ms=3, lw=1, color="C3",
                label=f"{name}(n), the average over cycle n")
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
        t, h = _time_series(run, SAMPLE_PATHS["settlement"])
        keep = (t >= 0) & (t * f <= max_cycles)
        ax_h.plot(t[keep] * f, h[keep] * MM, lw=0.8, color=color, label=label)
        t, c = _time_series(run, SAMPLE_PATHS["contacts"])
        keep = (t >= 0) & (t * f <= max_cycles)
        ax_c.plot(t[keep] * f, c[keep], lw=0.6, color=color, label=f"{label}: all")
        t, z = _time_series(run, SAMPLE_PATHS["permanent"])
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


#: Axis labels of the summary's accelerations (:func:`analysis.summary.summarize_run`).
ACC_LABELS = {
    "acc_harmonic_g": "sleeper acceleration amplitude at the load frequency (median over cycles), g",
    "acc_median_g": "peak sleeper acceleration (median over cycles of the peak |a|), g",
    "acc_max_g": "peak sleeper acceleration (maximum over cycles), g",
}


def plot_B_acceleration(summaries: Sequence[Mapping[str, Any]], acc_key: str = "acc_harmonic_g",
                        group_key: str | None = "width_fraction",
                        fits: Mapping[Any, TransitionFit | str] | None = None,
                        transition: bool = True, min_runs: int = 4,
                        reference_g: float | None = 1.4,
                        steps: Mapping[Any, StepFit | str] | None = None) -> Figure:
    """Paper figure ``ouv_B_Acc``: settlement speed ``B`` (mm) against acceleration (g).

    ``summaries`` are :func:`analysis.summary.summarize_run` dicts (``B_m``, ``se_B_hac_m`` in m,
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
        B = np.array([s["B_m"] for s in group], dtype=float) * MM
        se = np.array([s.get("se_B_hac_m") if s.get("se_B_hac_m") is not None else np.nan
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
        fig.colorbar(im, ax=ax, shrink=0.85, label=FIELD_LABELS.get(kind, field.unit or kind))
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
    between the sleeper's edge and the wall. The map is :func:`analysis.fields.openings_map`
    (``cell`` in m; default 1.5 equivalent grain diameters).
    """
    field, count = openings_map(run, cell=cell)
    fig = _figure(6.5, 5)
    ax = fig.subplots()
    if field is None:
        _note(ax, "no contact openings recorded")
    else:
        x0, x1, y0, y1 = (float(e) * MM for e in field.extent)
        im = ax.imshow(field.values, origin="lower", extent=(x0, x1, y0, y1),
                       cmap="magma", interpolation="nearest", aspect="equal")
        fig.colorbar(im, ax=ax, shrink=0.85, label=field.unit)
    _draw_container(ax, run)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(f"contact openings ({count}): {run_label(run)}", fontsize=9)
    return fig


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
