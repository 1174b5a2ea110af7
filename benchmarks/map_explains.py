"""What the acceleration map's B follows: the sleeper's acceleration, the peak load, or both.

    python -m benchmarks.map_explains SUMMARY.csv

SUMMARY.csv is ``tigrain analyze``'s table of the map's runs (``tigrain analyze DIR ... -o
OUT`` writes ``OUT/summary.csv``; it needs the ``seed`` column). The paper reads the
acceleration as "the best explicative quantity" of ``B``. Per confinement, three step models
of ``B`` are fitted by least squares, each run weighing the same (as ``tigrain analyze``'s
step):

* acceleration: one level of ``B`` below a threshold of ``acc_harmonic_g``, another above
  (``analysis.transition.fit_step``);
* peak load: the same step in ``F0 + dF``;
* both: ``B = b0 + b1 [a >= a*] + b2 [F0 + dF >= L*]``, the two thresholds chosen over every
  pair of observed values.

Each is scored by its ``r2``, by AIC (Gaussian errors; 3, 3 and 5 parameters) and by
prediction across beds: fitted on the runs of all grain seeds but one, the RMS error of
``B`` on the runs of the one left out, over each seed in turn. Its numbers:
docs/results.md, "B against acceleration".
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np

from analysis.transition import CONFINEMENT_LABELS, fit_step


def _thresholds(x: np.ndarray) -> np.ndarray:
    """Midpoints between neighbouring distinct values: the places a step can go."""
    u = np.unique(x)
    return 0.5 * (u[1:] + u[:-1])


class Step:
    """One step in one variable (``fit_step``), as a predictor."""

    n_params = 3

    def __init__(self, x: np.ndarray, B: np.ndarray, unit: str, scale: float = 1.0):
        fit = fit_step(x, B, n_boot=0)
        self.threshold, self.lo, self.hi = fit.threshold, fit.level_below, fit.level_above
        self.label = (f"step at {self.threshold * scale:.3g} {unit}: {1e3 * self.lo:.2f} / "
                      f"{1e3 * self.hi:.2f} mm")

    def predict(self, x: np.ndarray) -> np.ndarray:
        return np.where(x < self.threshold, self.lo, self.hi)


class TwoSteps:
    """``B = b0 + b1 [a >= a*] + b2 [L >= L*]``, least squares over every pair of thresholds
    that leaves each of the four cells' design of full rank."""

    n_params = 5

    def __init__(self, a: np.ndarray, load: np.ndarray, B: np.ndarray):
        best = None
        for ta in _thresholds(a):
            for tl in _thresholds(load):
                X = np.column_stack([np.ones_like(B), a >= ta, load >= tl]).astype(float)
                if np.linalg.matrix_rank(X) < 3:
                    continue
                coef, *_ = np.linalg.lstsq(X, B, rcond=None)
                rss = float(np.sum((B - X @ coef) ** 2))
                if best is None or rss < best[0]:
                    best = (rss, ta, tl, coef)
        if best is None:
            raise ValueError("no pair of thresholds splits the runs both ways")
        _, self.ta, self.tl, self.coef = best
        b0, b1, b2 = 1e3 * self.coef
        self.label = (f"a >= {self.ta:.3g} g adds {b1:.2f} mm, F0 + dF >= {self.tl / 1e3:.3g} kN "
                      f"adds {b2:.2f} mm to {b0:.2f} mm")

    def predict(self, a: np.ndarray, load: np.ndarray) -> np.ndarray:
        return self.coef[0] + self.coef[1] * (a >= self.ta) + self.coef[2] * (load >= self.tl)


def _fit(model: str, a, load, B):
    if model == "acceleration":
        m = Step(a, B, "g")
        return m, lambda a_, l_: m.predict(a_)
    if model == "peak load":
        m = Step(load, B, "kN", 1e-3)
        return m, lambda a_, l_: m.predict(l_)
    m = TwoSteps(a, load, B)
    return m, m.predict


MODELS = ("acceleration", "peak load", "both")


def scores(rows: list[dict]) -> list[dict]:
    """Per confinement and model: the fit, r2, AIC and the leave-one-seed-out RMS error."""
    out = []
    for wf in sorted({r["width_fraction"] for r in rows}):
        group = [r for r in rows if r["width_fraction"] == wf]
        a = np.array([r["acc"] for r in group])
        load = np.array([r["load"] for r in group])
        B = np.array([r["B"] for r in group])
        seeds = np.array([r["seed"] for r in group])
        tss = float(np.sum((B - B.mean()) ** 2))
        for model in MODELS:
            m, predict = _fit(model, a, load, B)
            rss = float(np.sum((B - predict(a, load)) ** 2))
            aic = len(B) * math.log(rss / len(B)) + 2 * m.n_params
            errors = []
            for s in np.unique(seeds):
                train, test = seeds != s, seeds == s
                _, p = _fit(model, a[train], load[train], B[train])
                errors.append(B[test] - p(a[test], load[test]))
            cv = float(np.sqrt(np.mean(np.concatenate(errors) ** 2)))
            out.append({"configuration": CONFINEMENT_LABELS.get(wf, f"width {wf:g}"),
                        "model": model, "fit": m.label, "r2": 1 - rss / tss, "aic": aic,
                        "cv_rms_mm": 1e3 * cv, "runs": len(B),
                        "seeds": len(np.unique(seeds))})
    return out


def read(path: Path) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        missing = {"B_m", "acc_harmonic_g", "seed", "dF_N", "F0_N", "width_fraction"} - set(
            reader.fieldnames or [])
        if missing:
            raise SystemExit(f"{path} lacks the column(s) {', '.join(sorted(missing))}: "
                             "write it again with this tigrain analyze")
        rows = []
        for r in reader:
            if r["B_m"] and r["acc_harmonic_g"]:
                rows.append({"B": float(r["B_m"]), "acc": float(r["acc_harmonic_g"]),
                             "load": float(r["F0_N"]) + float(r["dF_N"]),
                             "seed": int(r["seed"]), "width_fraction": float(r["width_fraction"])})
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("summary", type=Path, help="tigrain analyze's summary.csv of the map")
    args = p.parse_args(argv)
    table = scores(read(args.summary))
    print("| configuration | model of B | fit | r2 | AIC | RMS error on a bed left out, mm |")
    print("| --- | --- | --- | --- | --- | --- |")
    for t in table:
        print(f"| {t['configuration']} ({t['runs']} runs, {t['seeds']} beds) | {t['model']} | "
              f"{t['fit']} | {t['r2']:.2f} | {t['aic']:.1f} | {t['cv_rms_mm']:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
