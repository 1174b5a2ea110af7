"""The Granger measure under each reading and estimator, on recordings and under the null.

    python -m benchmarks.granger_readings RUN.rrd ... [--lags 10] [--lam 0.99] [--burn-in 30]
    python -m benchmarks.granger_readings --null [--replicates 500] [--lags 10] [--lam 0.99]

On recordings (Table 1's 1000-cycle runs), for each run: ``F`` of the joint (``2l``) and
the directional (``l``) reading by batch least squares (OLS), with the restricted trends
as printed (``restricted_trends="own"``, the default) and with all three trend columns
(``"both"``: the models then differ only by the tested lags), and by the paper's recursive
least squares (RLS, ``A = 0``, ``Q = I`` scaled to the data, forgetting factor ``lam``)
with a-posteriori and a-priori errors after ``burn-in`` rows.

``--null``: the same readings on series without coupling (the trended VAR(1) of
``tests/test_analysis_causality.py``: ``h`` with an ``alpha + beta ln i`` trend, ``z``
with ``chi + gamma i``, independent noises), ``N = 1000``: the share of replicates each
rejects at 1 % (the size of the test) and the median ``F``. Its numbers: docs/results.md,
"Granger causality: the readings and the estimator".
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from analysis.causality import granger

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

#: (label, keyword arguments of analysis.causality.granger); lam and burn_in are added
READINGS = {
    "joint OLS own": dict(reading="joint", method="ols", restricted_trends="own"),
    "joint OLS both": dict(reading="joint", method="ols", restricted_trends="both"),
    "dir. OLS own": dict(reading="directional", method="ols", restricted_trends="own"),
    "dir. OLS both": dict(reading="directional", method="ols", restricted_trends="both"),
    "joint RLS post": dict(reading="joint", method="rls", errors="a_posteriori"),
    "joint RLS prior": dict(reading="joint", method="rls", errors="a_priori"),
}


def readings(h, z, lags: int, lam: float, burn_in: int, first_cycle: int = 1) -> dict:
    out = {}
    for label, kw in READINGS.items():
        extra = dict(lam=lam, burn_in=burn_in) if kw["method"] == "rls" else {}
        res = granger(h, z, lags, first_cycle=first_cycle, **kw, **extra)
        out[label] = (res.F, res.critical, res.reject)
    return out


def simulate_var(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Trended VAR(1) without coupling (the tests' ``simulate_var`` with b = c = 0)."""
    e_h = rng.normal(0.0, 1e-5, n)
    e_z = rng.normal(0.0, 2.0, n)
    h, z = np.empty(n), np.empty(n)
    h_prev, z_prev = 0.0, 500.0
    for k in range(n):
        i = k + 1
        z[k] = 50.0 - 0.02 * i + 0.9 * z_prev + e_z[k]
        h[k] = 1e-4 + 2e-5 * np.log(i) + 0.5 * h_prev + e_h[k]
        h_prev, z_prev = h[k], z[k]
    return h, z


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="*", type=Path, help="recordings (.rrd)")
    p.add_argument("--lags", type=int, default=10)
    p.add_argument("--lam", type=float, default=0.99, help="RLS forgetting factor")
    p.add_argument("--burn-in", type=int, default=30, help="RLS rows left out of the errors")
    p.add_argument("--null", action="store_true", help="the sizes under no coupling")
    p.add_argument("--replicates", type=int, default=500)
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args(argv)
    labels = list(READINGS)
    if args.null:
        rng = np.random.default_rng(args.seed)
        F = {k: [] for k in labels}
        rej = {k: 0 for k in labels}
        for _ in range(args.replicates):
            h, z = simulate_var(1000, rng)
            for k, (f, _, r) in readings(h, z, args.lags, args.lam, args.burn_in).items():
                F[k].append(f)
                rej[k] += bool(r)
        print(f"no coupling, N = 1000, l = {args.lags}, {args.replicates} replicates "
              f"(RLS: lam = {args.lam}, burn-in {args.burn_in}):")
        print("| reading | rejected at 1 % | median F | critical |")
        print("| --- | --- | --- | --- |")
        for k in labels:
            df = 2 * args.lags if k.startswith("joint") else args.lags
            from scipy import stats

            print(f"| {k} | {100 * rej[k] / args.replicates:.1f} % | {np.median(F[k]):.1f} | "
                  f"{stats.chi2.ppf(0.99, df):.2f} |")
        return 0
    from analysis.io import load_run
    from analysis.summary import paired_cycles

    print(f"l = {args.lags}; RLS: lam = {args.lam}, burn-in {args.burn_in}")
    print("| run | " + " | ".join(labels) + " |")
    print("|---|" + "---|" * len(labels))
    for path in args.runs:
        run = load_run(path)
        n, h, z = paired_cycles(run)
        res = readings(h, z, args.lags, args.lam, args.burn_in, first_cycle=int(n[0]))
        cells = [f"{res[k][0]:.1f}{'' if res[k][2] else ' (no)'}" for k in labels]
        print(f"| {run.scene.get('name')} | " + " | ".join(cells) + " |")
    print("(F; '(no)': H0 not rejected at 1 %)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
