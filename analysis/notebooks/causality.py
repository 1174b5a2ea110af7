# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Causality of permanent-contact loss on settlement (Granger)
#
# Reproduces the paper's section 3: figure `filtre` (settlement and permanent contacts,
# raw and averaged over each loading cycle), figure `causality` (the series and their
# estimates by the unrestricted model `autoreg_1` and the restricted model `autoreg_2`) and
# Table 1 (`tab_caus`: the causality measure for f in {20, 30, 40} Hz and dF in
# {0.5, 1, 1.5} kN, N = 1000 cycles, l = N/100), from whatever runs exist (claim 5).
#
# Both readings of the measure are reported, and each output names its reading:
# **joint** (the paper's measure, both equations, `chi2(2l)`, H0: no causality either way)
# and **directional** (`z -> h` only, `chi2(l)`, the paper's stated `H0: b = 0`).
#
# Inputs (environment): `TIGRAIN_RUNS` (folder or files, separated by `:`; default
# `runs/`), `TIGRAIN_FIGURES` (default `figures/` next to the first run), `TIGRAIN_SMOKE=1`
# (quick pass: at most 4 runs, OLS only), `TIGRAIN_LAGS` (default `max(1, N // 100)`).

# %%
import os
from pathlib import Path

from analysis import figures
from analysis.notebook import figures_dir, recording_paths, smoke
from analysis.causality import granger, min_length
from analysis.io import load_run
from analysis.summary import default_lags, paired_cycles, summarize_run
from analysis.table import PAPER_TABLE_1, format_table, table_rows

SMOKE = smoke()
RUNS = os.environ.get("TIGRAIN_RUNS", "runs")
LAGS = int(os.environ["TIGRAIN_LAGS"]) if os.environ.get("TIGRAIN_LAGS") else None



paths = recording_paths(RUNS)
if not paths:
    raise FileNotFoundError(f"no recordings in TIGRAIN_RUNS={RUNS!r}; make some with `tigrain run` or `tigrain sweep`")
if SMOKE:
    paths = paths[:4]
FIGURES = figures_dir(paths)
runs = [load_run(p) for p in paths]
print(f"{len(runs)} run(s); figures to {FIGURES}")

# %% [markdown]
# ## Figure `filtre`: the cycle averages
#
# `h(n) = <h(t)>` and `z(n) = <z(t)>` over each period. Shown for the longest run.

# %%
longest = max(runs, key=lambda r: paired_cycles(r)[0].size)
fig_filtre = figures.plot_permanent_contacts(longest, max_cycles=None if not SMOKE else 25)
figures.save(fig_filtre, FIGURES / "filtre.png")
fig_filtre

# %% [markdown]
# ## Figure `causality`: estimates of models 1 and 2
#
# The estimates come from the Granger results themselves (data minus the residuals the
# measure compares). OLS is the reference for the chi-square test; the paper estimates
# the models by recursive least squares, whose a-priori errors follow the model through
# time but bias the measure (see `docs/analysis.md`), so RLS is drawn as well outside the
# smoke pass.

# %%
n, h, z = paired_cycles(longest)
lags = LAGS or default_lags(n.size)
if n.size >= min_length(lags):
    ols = granger(h, z, lags, reading="joint", first_cycle=int(n[0]))
    print(ols.summary())
    print(granger(h, z, lags, reading="directional", first_cycle=int(n[0])).summary())
    fig_causality = figures.plot_model_estimates(h, z, lags, result=ols, first_cycle=int(n[0]))
    figures.save(fig_causality, FIGURES / "causality.png")
    if not SMOKE:
        burn = min(5 * (2 * lags + 3), max(0, n.size - min_length(lags)))
        rls_result = granger(h, z, lags, method="rls", burn_in=burn, first_cycle=int(n[0]))
        print(rls_result.summary())
        fig_rls = figures.plot_model_estimates(h, z, lags, result=rls_result, first_cycle=int(n[0]))
        figures.save(fig_rls, FIGURES / "causality_rls.png")
else:
    fig_causality = None
    print(f"{figures.run_label(longest)}: {n.size} cycles, too few for l = {lags} "
          f"(need {min_length(lags)}): no model estimates")
fig_causality

# %% [markdown]
# ## Table 1
#
# Our joint `F` is the paper's `chi^2`; the paper's runs have N = 1000 cycles and l = 10,
# so values from shorter runs are not comparable in size, only in decision.

# %%
summaries = [summarize_run(r, lags=LAGS) for r in runs]
for s in summaries:
    if s["granger_error"]:
        print(f"{s['path']}: no causality reading ({s['granger_error']})")
print(format_table(summaries))

rows = table_rows(summaries)
covered = {(r["frequency_hz"], r["dF_kN"]) for r in rows if r["paper_chi2"] is not None}
missing = [key for key in PAPER_TABLE_1
           if not any(abs(key[0] - f) < 1e-6 and abs(key[1] - d) < 1e-6 for f, d in covered)]
print(f"paper cases covered: {len(PAPER_TABLE_1) - len(missing)} of {len(PAPER_TABLE_1)}")
print("missing paper cases (f Hz, dF kN): " + (", ".join(f"({f:g}, {d:g})" for f, d in missing) or "none"))
rejected = [r for r in rows if r["joint_reject"]]
print(f"non-causality rejected (joint reading) in {len(rejected)} of {sum(r['joint_F'] is not None for r in rows)} runs "
      f"with a reading; the paper rejects it in all 9 cases")
