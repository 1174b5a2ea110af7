"""``tigrain analyze RUNS...``: settlement law, acceleration, contact loss and causality.

For every recording (``.rrd`` files, or folders of them) it prints the log-law fit
``h = A + B ln n`` (classical and Newey-West errors), the peak sleeper acceleration, the
permanent contact loss and both Granger readings (joint, ``chi2(2l)``, the paper's measure;
directional ``z -> h``, ``chi2(l)``); for several runs, the paper's Table 1 with our values
beside the paper's. It writes ``summary.csv`` (one row per run), ``table1.csv`` (several
runs) and PNG figures to the output folder (default: ``analysis/`` next to the first run).

Only the Taichi-free ``analysis`` package is used: no simulation is started.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
from pathlib import Path
from typing import Any

from apps.cli import UserError
from tigrain.io.schema import CYCLE_PATHS

HELP = "fit settlement laws and causality on recordings"

#: ``--acc`` choice -> summary key of the acceleration used for the B-against-acceleration figure.
ACC_KEYS = {
    "harmonic": "acc_harmonic_g",
    "median": "acc_median_g",
    "max": "acc_max_g",
}

READING_TEXT = {
    "joint": "joint, the paper's measure (H0: b = 0 and c = 0, no causality either way; chi2(2l))",
    "directional": "directional z -> h (H0: b = 0, z does not cause h; chi2(l))",
}


def _number(kind, allowed: str, ok):
    """An argparse type: parse ``kind`` and accept it when ``ok(value)``."""
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {allowed}, got {text!r}") from None
        if not ok(value):
            raise argparse.ArgumentTypeError(f"expected {allowed}, got {value}")
        return value
    return parse


_positive_int = _number(int, "a whole number >= 1", lambda v: v >= 1)
_positive_float = _number(float, "a number > 0", lambda v: math.isfinite(v) and v > 0)
_probability = _number(float, "a number in (0, 1)", lambda v: 0.0 < v < 1.0)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("runs", nargs="+", metavar="RUNS",
                   help="recordings (.rrd) or folders of them")
    p.add_argument("-o", "--out", metavar="DIR",
                   help="output folder (default: analysis/ next to the first run)")
    p.add_argument("--lags", type=_positive_int, metavar="L",
                   help="Granger autoregression order l (default max(1, N // 100))")
    p.add_argument("--n-min", type=_positive_float, default=1.0, metavar="N",
                   help="first cycle of the log-law fit window (default 1)")
    p.add_argument("--alpha", type=_probability, default=0.01, metavar="A",
                   help="risk level of the Granger tests (default 0.01)")
    p.add_argument("--acc", choices=sorted(ACC_KEYS), default="harmonic",
                   help="acceleration of the B figure and fits: the median over cycles of "
                        "the load-frequency amplitude (harmonic, default: what an "
                        "accelerometer on the sleeper reports), or the median or max over "
                        "cycles of the raw peak |a| (set by landings)")
    p.add_argument("--no-figures", action="store_true", help="write the CSV files only")


# ---------------------------------------------------------------------------------------------
# Inputs
# ---------------------------------------------------------------------------------------------


def expand_runs(items: list[str]) -> list[Path]:
    """Recording paths from files and folders (each folder's ``*.rrd``, sorted), in order."""
    from analysis.io import recordings_in

    paths: list[Path] = []
    for item in items:
        p = Path(item)
        if p.is_dir():
            found = recordings_in(p)
            if not found:
                raise UserError(f"folder '{item}' holds no recordings (*.rrd)")
            paths.extend(found)
        elif p.exists():
            paths.append(p)
        else:
            raise UserError(f"'{item}': no such file or folder")
    unique: dict[str, Path] = {}
    for p in paths:
        unique.setdefault(os.path.normcase(os.path.abspath(p)), p)
    return list(unique.values())


def _load(path: Path):
    from analysis.io import RecordingReadError, load_run

    try:
        return load_run(path)
    except FileNotFoundError:
        raise UserError(f"'{path}': no such file") from None
    except RecordingReadError as exc:  # its message names the file and what is wrong
        raise UserError(str(exc)) from None
    except (ValueError, RuntimeError, OSError) as exc:
        raise UserError(f"'{path}' is not a readable tigrain recording: {exc}") from None


# ---------------------------------------------------------------------------------------------
# Readings
# ---------------------------------------------------------------------------------------------


def summarize(run, lags: int | None, n_min: float, alpha: float) -> tuple[dict[str, Any], Any]:
    """The run's summary (``analysis.summary.summarize_run`` plus extras) and its log-law fit.

    Extras: ``name``; ``se_A_m``, ``se_A_hac_m`` (m), ``hac_lags``,
    ``fit_first_cycle``, ``fit_last_cycle`` of the log-law fit (None without a fit).
    """
    from analysis.settlement import fit_log_law
    from analysis.summary import cycle_series, summarize_run

    s = summarize_run(run, lags=lags, n_min=n_min, alpha=alpha)
    s = {"name": run.scene.get("name") or run.path.stem, **s}
    if s["n_cycles"] == 0:
        s["law_error"] = s["granger_error"] = "no loading cycle recorded (/cycles/settlement missing or empty)"
    fit = None
    s.update(se_A_m=None, se_A_hac_m=None, hac_lags=None, fit_first_cycle=None,
             fit_last_cycle=None)
    if s.get("law_error") is None:
        n, h = cycle_series(run, CYCLE_PATHS["settlement"])
        try:
            fit = fit_log_law(n, h, n_min=n_min)
        except ValueError:
            fit = None
        if fit is not None:
            s.update(se_A_m=fit.se_A, se_A_hac_m=fit.se_A_hac, hac_lags=fit.hac_lags,
                     fit_first_cycle=int(fit.n.min()), fit_last_cycle=int(fit.n.max()))
    return s, fit


def _g(x, spec: str = ".4g", scale: float = 1.0, unit: str = "") -> str:
    if x is None:
        return "-"
    return f"{x * scale:{spec}}{unit}"


def format_run(s: dict[str, Any], run) -> str:
    """The printed block of one run."""
    scene_bits = [f"f = {_g(s['frequency_hz'], 'g')} Hz", f"dF = {_g(s['dF_N'], 'g')} N",
                  f"F0 = {_g(s['F0_N'], 'g')} N", f"width fraction {_g(s['width_fraction'], 'g')}",
                  f"{_g(s['grains_count'], 'g')} grains"]
    status = s.get("stop_reason") or "no stop reason (killed?)"
    if getattr(run, "truncated", False):
        status += ", file cut off (read up to its last complete message)"
    lines = [f"== {run.path}",
             f"   {s['name']}: {', '.join(scene_bits)}; {s['n_cycles']} cycles recorded "
             f"({_g(s['cycles_planned'], 'g')} planned), {status}"]
    if getattr(run, "provenance", None):
        from tigrain.io.provenance import describe

        lines.append(f"   code          {describe(run.provenance)}")

    if s.get("law_error"):
        lines.append(f"   log law       not fitted: {s['law_error']}")
    else:
        lines.append(f"   log law       h = A + B ln n over cycles {s['fit_first_cycle']}..{s['fit_last_cycle']} "
                     f"({s['n_used']} points, n >= {s['n_min']:g}); Newey-West lag {s['hac_lags']}")
        for name, value, se, se_hac in (("A", "A_m", "se_A_m", "se_A_hac_m"),
                                        ("B", "B_m", "se_B_m", "se_B_hac_m")):
            lines.append(f"                 {name} = {_g(s[value], '.4g', 1e3)} mm   se "
                         f"{_g(s[se], '.2g', 1e3)} mm (classical), "
                         f"{_g(s[se_hac], '.2g', 1e3)} mm (HAC)")
        lines.append(f"                 r2 = {_g(s['r2'], '.3f')}")

    lines.append(f"   acceleration  load-frequency amplitude: median {_g(s['acc_harmonic_g'], '.3g', unit=' g')}; "
                 f"peak |a| per cycle: median {_g(s['acc_median_g'], '.3g', unit=' g')} "
                 f"(max {_g(s['acc_max_g'], '.3g', unit=' g')})")
    loss = s.get("contact_loss_percent")
    lines.append(f"   contact loss  {_g(loss, '.3g', unit=' %')} of the permanent contacts "
                 f"(first -> last cycle{'; negative: a gain' if loss is not None and loss < 0 else ''})")

    if s.get("granger_error"):
        lines.append(f"   causality     not computed (l = {s['lags']}): {s['granger_error']}")
    else:
        lines.append(f"   causality     Granger, l = {s['lags']}, alpha = {s['alpha']:g}, "
                     f"{s['granger_nobs']} compared cycles")
        for reading in ("joint", "directional"):
            F, df, crit, rej = (s[f"{reading}_{k}"] for k in ("F", "df", "critical", "reject"))
            decision = "reject H0" if rej else "do not reject H0"
            lines.append(f"     {READING_TEXT[reading]}:")
            lines.append(f"       F = {_g(F, '.4g')}, df = {df}, critical chi2_{df}({1 - s['alpha']:g}) = "
                         f"{_g(crit, '.4g')}, p = {_g(s[f'{reading}_p_value'], '.3g')} -> {decision}")
    return "\n".join(lines)


def _paper_coverage(summaries: list[dict[str, Any]]) -> str:
    from analysis.table import PAPER_TABLE_1, table_rows

    matched = {(r["frequency_hz"], r["dF_kN"]) for r in table_rows(summaries) if r["paper_chi2"] is not None}
    have = [k for k in PAPER_TABLE_1 if any(abs(k[0] - f) < 1e-6 and abs(k[1] - d) < 1e-6 for f, d in matched)]
    missing = [k for k in PAPER_TABLE_1 if k not in have]

    def names(keys):
        return ", ".join(f"{f:g} Hz/{d:g} kN" for f, d in keys) or "none"

    return (f"paper cases covered: {len(have)} of {len(PAPER_TABLE_1)} ({names(have)}); "
            f"missing: {names(missing)}")


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    keys: dict[str, None] = {}
    for r in rows:
        for k in r:
            keys.setdefault(k, None)
    with open(path, "w", encoding="utf-8", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(keys), lineterminator="\n")
        writer.writeheader()
        for r in rows:
            writer.writerow({k: "" if r.get(k) is None else r.get(k) for k in keys})


def _stems(paths: list[Path]) -> list[str]:
    stems = [p.stem for p in paths]
    seen: dict[str, int] = {}
    for s in stems:
        seen[s] = seen.get(s, 0) + 1
    return [f"{s}_{k + 1}" if seen[s] > 1 else s for k, s in enumerate(stems)]


def _format_transition(key, fit, acc_label: str) -> str:
    from analysis.transition import StepFit, TransitionFit, group_label

    if isinstance(fit, StepFit):
        lo, hi = fit.threshold_interval
        return (f"   {group_label(key)}: step at {fit.threshold:.3g} g (between runs at "
                f"{fit.gap[0]:.3g} and {fit.gap[1]:.3g} g; bootstrap {100 * fit.level:.0f} % "
                f"interval {lo:.3g} .. {hi:.3g}); B = {fit.level_below * 1e3:.3g} +- "
                f"{fit.se_below * 1e3:.2g} mm below ({fit.n_below} runs), "
                f"{fit.level_above * 1e3:.3g} +- {fit.se_above * 1e3:.2g} mm above "
                f"({fit.n_above} runs); r2 {fit.r2:.2f} [{acc_label}]")
    if not isinstance(fit, TransitionFit):
        return f"   {group_label(key)}: no fit ({fit})"
    lo, hi = fit.breakpoint_interval
    bound = " (interval reaches the search range: only a bound)" if fit.interval_at_bound else ""
    return (f"   {group_label(key)}: breakpoint {fit.breakpoint:.3g} g "
            f"({100 * fit.level:.0f} % interval {lo:.3g} .. {hi:.3g}{bound}, se {fit.breakpoint_se:.2g}); "
            f"dB/da = {fit.slope_below * 1e3:.3g} +- {fit.se_slope_below * 1e3:.2g} mm/g below, "
            f"{fit.slope_above * 1e3:.3g} +- {fit.se_slope_above * 1e3:.2g} mm/g above [{acc_label}]")


def _transition_rows(hinge: dict, steps: dict, acc_key: str) -> list[dict[str, Any]]:
    """One row a confinement group and model; a group whose fit could not run keeps its row
    with the reason. Columns carry their unit: ``_m`` (B, m), ``_m_per_g`` (slopes dB/da),
    ``_m2`` (the residual sum of squares, equal weights), ``_g`` (accelerations, g)."""
    from analysis.transition import StepFit, TransitionFit

    rows = []
    for model, fits in (("hinge", hinge), ("step", steps)):
        for key, fit in fits.items():
            row: dict[str, Any] = {"width_fraction": key, "model": model, "acc_key": acc_key}
            if isinstance(fit, TransitionFit):
                row.update(acc_c_g=fit.breakpoint, interval_lo_g=fit.breakpoint_interval[0],
                           interval_hi_g=fit.breakpoint_interval[1], level=fit.level,
                           interval_at_bound=fit.interval_at_bound, n_runs=fit.acc.size,
                           slope_below_m_per_g=fit.slope_below,
                           se_slope_below_m_per_g=fit.se_slope_below,
                           slope_above_m_per_g=fit.slope_above,
                           se_slope_above_m_per_g=fit.se_slope_above,
                           value_at_c_m=fit.value, wrss_m2=fit.wrss)
            elif isinstance(fit, StepFit):
                row.update(acc_c_g=fit.threshold, interval_lo_g=fit.threshold_interval[0],
                           interval_hi_g=fit.threshold_interval[1], level=fit.level,
                           gap_lo_g=fit.gap[0], gap_hi_g=fit.gap[1], n_runs=fit.acc.size,
                           level_below_m=fit.level_below, se_below_m=fit.se_below,
                           n_below=fit.n_below, level_above_m=fit.level_above,
                           se_above_m=fit.se_above, n_above=fit.n_above, r2=fit.r2,
                           wrss_m2=fit.wrss)
            else:
                row["error"] = fit
            rows.append(row)
    return rows


def main(args: argparse.Namespace) -> int:
    paths = expand_runs(args.runs)
    runs = [_load(p) for p in paths]
    out = Path(args.out) if args.out else paths[0].parent / "analysis"
    if out.exists() and not out.is_dir():
        raise UserError(f"output '{out}' exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create the output folder '{out}': {exc}") from None

    from analysis.table import format_table, table_csv

    summaries, fits = [], []
    for run in runs:
        s, fit = summarize(run, args.lags, args.n_min, args.alpha)
        summaries.append(s)
        fits.append(fit)
        print(format_run(s, run))
        print()

    written = [out / "summary.csv"]
    _write_csv(written[0], summaries)
    if len(runs) > 1:
        print("Table 1 (paper: f, dF, chi2 = its joint measure, l = N/100, N = 1000); ours: F joint "
              "(df 2l) and directional z -> h (df l) against their critical values, B +- HAC error, "
              "max peak acceleration, permanent contact loss")
        print(format_table(summaries), end="")
        print(_paper_coverage(summaries))
        table_csv(summaries, out / "table1.csv")
        written.append(out / "table1.csv")

    acc_key = ACC_KEYS[args.acc]
    if len(runs) >= 4:
        from analysis.transition import transition_fits

        hinge = transition_fits(summaries, acc_key=acc_key)
        steps = transition_fits(summaries, acc_key=acc_key, model="step")
        print(f"\nTransition of B with acceleration (hinge fit, {acc_key}):")
        for key, fit in hinge.items():
            print(_format_transition(key, fit, acc_key))
        if not hinge:
            print("   no run has both a log-law fit and an acceleration")
        print(f"Step of B with acceleration (two levels, {acc_key}):")
        for key, fit in steps.items():
            print(_format_transition(key, fit, acc_key))
        if hinge or steps:
            written.append(out / "transition.csv")
            _write_csv(written[-1], _transition_rows(hinge, steps, acc_key))
    else:
        hinge = steps = None

    if not args.no_figures:
        from analysis import figures

        for run, s, fit, stem in zip(runs, summaries, fits, _stems(paths)):
            fig = figures.plot_settlement(run, n_min=args.n_min, fits=[fit])
            written.append(Path(figures.save(fig, out / f"{stem}_settlement.png")))
            fig = figures.plot_permanent_contacts(run)
            written.append(Path(figures.save(fig, out / f"{stem}_contacts.png")))
        if len(runs) > 1:
            fig = figures.plot_B_acceleration(summaries, acc_key=acc_key, fits=hinge,
                                              transition=hinge is not None, steps=steps)
            written.append(Path(figures.save(fig, out / "B_acceleration.png")))

    print(f"\nwritten to {out}: {', '.join(p.name for p in written)}")
    return 0
